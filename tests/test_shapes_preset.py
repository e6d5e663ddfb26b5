"""The matrix on scenes of several objects (``validation/presets/shapes.toml``): scenes list,
colours that name their object, variants left out with a reason, ``object_<id>`` regions,
the per-object table and the several-scene index. Fake backend: no Mitsuba, no NeRF."""

from __future__ import annotations

import csv
import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from fake_pipeline import FakeBackend, fake_config

from core.conditions import recolour, resolve
from core.scene import load_scene
from nerf.config import NerfConfig
from validation import cases as scope
from validation import pipeline as multi
from validation.cases import materials
from validation.config import ConfigError, config_from_dict, load_preset
from validation.pipeline import preflight, run
from validation.regions import regions

ROOT = Path(__file__).resolve().parent.parent
TWO = ROOT / "scenes" / "two_spheres.toml"
TORUS = ROOT / "scenes" / "torus.toml"


class ObjectsBackend(FakeBackend):
    """The fake's images with a band of object id 3 (the second sphere or the torus)."""

    def _paint(self, scene, camera):
        out = super()._paint(scene, camera)
        mask = out["mask"].copy()
        mask[-2:, :] = 3.0
        out["mask"] = mask
        return out

    def relight(self, scene, camera, k, method, geometry, prior="shapes"):
        """The truth, but with prior none the composite is off on object 3 alone."""
        out = super().relight(scene, camera, k, method, geometry, prior)
        if prior == "none":
            out["composite"] = out["composite"] + 0.05 * (out["mask"] == 3)[..., None]
        return out


def test_shapes_preset_lists_both_scenes_and_keeps_old_keys():
    cfg = load_preset("shapes")
    assert [Path(s).name for s in cfg.scenes] == ["two_spheres.toml", "torus.toml"]
    assert [c.object for c in cfg.colours] == [None, 3]
    subs = multi.scene_configs(cfg)
    assert [n for n, _ in subs] == ["two_spheres", "torus"]
    assert all(not c.scenes and c.scene.endswith(f"{n}.toml") for n, c in subs)
    priors = tomllib.loads((ROOT / "nerf" / "priors.toml").read_text())
    assert dict(cfg.training.nerf) == {}  # the default recipe, named by nothing, not copied
    assert all(getattr(NerfConfig(), k) == v for k, v in priors.items())  # it has the priors
    assert cfg.training.views == 80
    quick = load_preset("quick").to_dict()  # one-scene configs keep their keys (run keys)
    assert "scenes" not in quick and all("object" not in c for c in quick["colours"])


@pytest.mark.parametrize("matrix, colour, field", [
    ({"scene": "a.toml", "scenes": ["b.toml"]}, {}, "matrix.scenes"),
    ({"scenes": []}, {}, "matrix.scenes"),
    ({"scenes": ["x/a.toml", "y/a.toml"]}, {}, "matrix.scenes[1]"),
    ({}, {"object": 0}, "colours[0].object"),
    ({}, {"object": True}, "colours[0].object"),
    ({}, {"object": [3]}, "colours[0].object"),
])
def test_bad_scenes_and_objects_name_the_field(matrix, colour, field):
    data = {"matrix": matrix, "colours": [{"name": "c", "albedo": [0.1, 0.2, 0.3], **colour}]}
    with pytest.raises(ConfigError, match="^" + re.escape(field) + ": "):
        config_from_dict(data)


def test_recolour_changes_only_the_named_object():
    two, torus = load_scene(TWO), load_scene(TORUS)
    red = (0.85, 0.1, 0.1)
    for scene, name in ((two, "sphere[1]"), (torus, "mesh[0]")):
        assert resolve(scene, 3).name == name and resolve(scene, name).id == 3
        before, after = materials(scene), materials(recolour(scene, 3, red))
        assert after[2] == red
        assert after[:2] == before[:2] and after[3:] == before[3:]
    assert materials(recolour(torus, None, red))[0] == red  # default: the first sphere
    assert materials(recolour(torus, "plane", red))[1] == red
    with pytest.raises(ValueError, match=r"^colours\[1\]\.object: the scene has no object 4"):
        resolve(torus, 4, "colours[1].object")


def test_scope_agrees_with_relights_own_refusals():
    """Every variant the rule keeps, relight takes; every one it leaves out, relight refuses."""
    from relight import methods

    cfg = load_preset("shapes")
    for path in (TWO, TORUS, ROOT / "scenes" / "default.toml"):
        scene = load_scene(path)
        kept, skipped = scope.scene_variants(cfg, scene)
        for m, g, p in kept:
            methods.get(m).check_scene(scene, p, g != "analytic")  # no refusal
        for s in skipped:
            with pytest.raises(ValueError, match=r"^(scene|prior):"):
                methods.get(s["method"]).check_scene(scene, s["prior"],
                                                     s["geometry"] != "analytic")
            assert s["reason"]
        if scene.is_single_sphere:
            assert not skipped
        else:
            assert kept == [("exact", "analytic", "shapes"), ("exact", "nerf", "none"),
                            ("exact", "nerf+depth", "none")]


def test_sweeps_and_missing_objects_are_refused_before_the_run(tmp_path):
    with pytest.raises(ValueError, match="^sweeps.enabled: "):
        preflight(fake_config(tmp_path, scene=str(TORUS)), FakeBackend())
    cfg = config_from_dict({"matrix": {"scene": str(TORUS)}, "sweeps": {"enabled": False},
                            "colours": [{"name": "c", "albedo": [0.1, 0.2, 0.3],
                                         "object": "sphere[1]"}]})
    with pytest.raises(ValueError, match=r"^colours\[0\]\.object: the scene has no object"):
        preflight(cfg, FakeBackend())
    only_approx = config_from_dict({"matrix": {"scene": str(TORUS), "methods": ["approx"]},
                                    "sweeps": {"enabled": False}})
    with pytest.raises(ValueError, match="^matrix.methods: .* takes none"):
        preflight(only_approx, FakeBackend())


def test_regions_hold_every_object_of_the_scene():
    mask = np.array([[0, 1, 2], [3, 3, 1]], np.float32)
    r = regions(load_scene(TORUS), mask)
    assert set(r) == {"all", "sphere", "plane", "object_1", "object_2", "object_3"}
    assert r["object_3"].sum() == 2 and (r["object_1"] == r["sphere"]).all()
    assert set(regions(load_scene(ROOT / "scenes" / "default.toml"), mask)) == \
        {"all", "sphere", "plane"}


def _config(tmp_path, **matrix):
    data = {"matrix": {"resolution": 12, "supersample": 2, "views": 2, "grid_cells": 1,
                       "cache_dir": str(tmp_path / "cache"),
                       "methods": ["exact", "approx"], "priors": ["shapes", "centre", "none"],
                       **matrix},
            "lights": [{"name": "a", "position": [0.0, 2.5, 1.5]}],
            "colours": [{"name": "y", "albedo": [0.8, 0.7, 0.05]},
                        {"name": "r3", "albedo": [0.85, 0.1, 0.1], "object": 3}],
            "training": {"views": 3, "resolution": 8, "budget_s": 5},
            "speed": {"spp": [1]}, "sweeps": {"enabled": False}}
    return config_from_dict(data)


@pytest.mark.slow
def test_several_scenes_give_object_rows_a_by_object_table_and_an_index(tmp_path):
    cfg = _config(tmp_path, scenes=[str(TWO), str(TORUS)])
    out = tmp_path / "out"
    done = multi.run_scenes(cfg, out, backend=ObjectsBackend(), progress=False, log=lambda m: None)
    assert list(done) == ["two_spheres", "torus"]
    for name in done:
        with open(out / name / "metrics.csv") as f:
            rows = list(csv.DictReader(f))
        regs = {r["region"] for r in rows}
        failure = {"contact"} | ({"hole"} if name == "torus" else set())
        assert regs == {"all", "sphere", "plane", "object_1", "object_2", "object_3",
                        *failure}
        assert {(r["method"], r["prior"]) for r in rows} == {("exact", "shapes"),
                                                             ("exact", "none")}
        def psnr(region, prior, rows=rows):
            return {float(r["psnr"]) for r in rows if r["region"] == region and
                    r["prior"] == prior and r["component"] == "composite"}
        # the error on object 3 shows in its own region and in all, nowhere else
        assert psnr("object_3", "shapes") == {math.inf}
        assert all(math.isfinite(p) and p < 40 for p in psnr("object_3", "none"))
        assert psnr("object_1", "none") == psnr("object_2", "none") == {math.inf}
        # the fake relights truthfully: object_1 repeats sphere, row for row
        s = [r["psnr"] for r in rows if r["region"] == "sphere"]
        assert s == [r["psnr"] for r in rows if r["region"] == "object_1"]
        page = (out / name / "report.html").read_text()
        assert "Composite by object" in page and "3: " in page
        assert "Left out on this scene" in page and "method approx: defined for one " \
            "sphere" in page
    with open(out / "metrics.csv") as f:
        top = list(csv.DictReader(f))
    assert next(iter(top[0])) == "scene" and {r["scene"] for r in top} == set(done)
    n = sum(1 for name in done for _ in open(out / name / "metrics.csv")) - len(done)
    assert len(top) == n
    index = (out / "report.html").read_text()
    assert "two_spheres/report.html" in index and "torus/report.html" in index
    assert "r3 -&gt; 3" in index


def test_one_sphere_scene_has_no_object_rows(tmp_path):
    out = tmp_path / "out"
    cfg = config_from_dict({**{"matrix": {"resolution": 12, "supersample": 2, "views": 1,
                                          "cache_dir": str(tmp_path / "cache"),
                                          "geometries": ["analytic"]}},
                            "speed": {"spp": [1]}, "sweeps": {"enabled": False}})
    run(cfg, out, backend=FakeBackend(), progress=False, log=lambda m: None)
    with open(out / "metrics.csv") as f:
        assert {r["region"] for r in csv.DictReader(f)} == {"all", "sphere", "plane"}
    assert "Composite by object" not in (out / "report.html").read_text()
