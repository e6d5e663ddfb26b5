"""The scene fit in the matrix (`validation.sources`): ``[fit]`` config errors, the
recovery block and the ``recovered:<source>`` rows, caching, and a broken fit that shows."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import pytest
from fake_pipeline import FakeBackend

from core.scene import load_scene
from validation.config import ConfigError, config_from_dict
from validation.pipeline import run
from validation.sources import TARGETS, Fitted, recovery_block

TRUTH = load_scene(Path(__file__).resolve().parent.parent / "scenes" / "default.toml")


class FitBackend(FakeBackend):
    """The fake with a label head and a fit that returns ``fitted`` (default: the truth)."""

    def __init__(self, fitted=TRUTH, labels: bool = True) -> None:
        super().__init__()
        self.fitted, self.labels, self.fits = fitted, labels, []

    def has_labels(self, model) -> bool:
        return self.labels

    def fit_scene(self, checkpoint, data_dir, intensity, views):
        self.fits.append((Path(checkpoint).parent.name, tuple(intensity), views))
        return {"toml": self.fitted.to_toml(), "notes": ["a note"],
                "stats": {"seconds": 1.5, "cpu_seconds": 1.0, "extent_hi": math.inf}}


def fit_config(tmp_path: Path, **fit):
    data = {"matrix": {"resolution": 12, "supersample": 2, "views": 2, "grid_cells": 1,
                       "cache_dir": str(tmp_path / "cache"), "priors": ["shapes", "none"]},
            "lights": [{"name": "a", "position": [0.0, 2.5, 1.5]},
                       {"name": "b", "position": [2.0, 0.0, 0.8]}],
            "colours": [{"name": "y", "albedo": [0.8, 0.7, 0.05]}],
            "training": {"views": 20, "resolution": 8, "budget_s": 5},
            "speed": {"spp": [1, 4]}, "sweeps": {"enabled": False},
            "fit": {"enabled": True, "views": 6, **fit}}
    return config_from_dict(data)


def _rows(out: Path) -> list[dict[str, str]]:
    with open(out / "metrics.csv") as f:
        return list(csv.DictReader(f))


# -- config -----------------------------------------------------------------------------------
@pytest.mark.parametrize(("fit", "message"), [
    ({"enabled": "yes"}, r"^fit.enabled: expected true or false, got 'yes'$"),
    ({"views": 1}, r"^fit.views: expected an integer in \[2, 1000\], got 1$"),
    ({"views": 6.0}, r"^fit.views: expected an integer, got 6.0$"),
    ({"intensity": [8.0, 0.0, 8.0]}, r"^fit.intensity\[1\]: expected a number > 0, got 0$"),
    ({"intensity": [8.0, 8.0]}, r"^fit.intensity: expected a list of 3 numbers"),
    ({"intensity": [8.0, -1.0, 8.0]}, r"^fit.intensity\[1\]: expected a number >= 0"),
    ({"colour": 1}, r"^fit.colour: unknown key; expected one of enabled, views, intensity$"),
])
def test_bad_fit_config_is_refused_naming_the_field(fit, message):
    with pytest.raises(ConfigError, match=message):
        config_from_dict({"fit": fit})


def test_enabled_fit_needs_a_nerf_and_enough_training_views():
    with pytest.raises(ConfigError, match=r"^fit.enabled: the fit needs a NeRF source"):
        config_from_dict({"matrix": {"geometries": ["analytic", "oracle"]},
                          "fit": {"enabled": True}})
    # 40 views: 32 train, 4 val, 4 test
    with pytest.raises(ConfigError, match=r"^fit.views: expected at most the 32 training "
                                          r"views of training.views = 40, got 33$"):
        config_from_dict({"fit": {"enabled": True, "views": 33}})
    cfg = config_from_dict({"fit": {"enabled": True, "views": 32}})
    assert cfg.fit.views == 32 and cfg.fit.intensity is None
    # disabled (the default): nothing is checked against the rest, old configs load as before
    assert not config_from_dict({"matrix": {"geometries": ["analytic"]},
                                 "fit": {"views": 500}}).fit.enabled
    assert not config_from_dict({}).fit.enabled


def test_presets_enable_the_fit_where_measured():
    from validation.config import load_preset

    quick, medium, full = (load_preset(n) for n in ("quick", "medium", "full"))
    assert quick.fit.enabled and medium.fit.enabled and not full.fit.enabled
    # quick: every one of its 64 training views (12 or 24 of 48 saw too little of the
    # highlight to fit the exponent on its 5000-step NeRF); medium: 12 of its 32
    assert quick.fit.views == 64 and medium.fit.views == 12 and quick.fit.intensity is None


def test_recovered_cases_read_their_sources_geometry():
    """recovered:<source> / none reads <source>'s maps (one geometry job per view and
    source, no new one); recovered / shapes reads none."""
    from core.cameras import Camera, look_at
    from validation.cases import Case, Cell
    from validation.evaluate import _source
    from validation.executors import geometry_jobs

    cam = Camera(look_at((3.0, -2.0, 2.0)), 8, 8, name="v000")
    cases = tuple(Case(TRUTH, cam, 1, g, p, "exact") for g, p in (
        ("nerf", "none"), ("recovered:nerf", "shapes"), ("recovered:nerf", "none")))
    assert [_source(c) for c in cases] == ["nerf", "nerf", "nerf"]
    jobs = geometry_jobs([Cell("c", "matrix", TRUTH, cam, 1, cases)])
    assert [j[-1] for j in jobs] == ["nerf"]


# -- the pipeline -----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def fit_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("fit")
    fb = FitBackend()
    res = run(fit_config(tmp), tmp / "out", backend=fb, progress=False, log=lambda m: None)
    return tmp, fb, res


def test_recovery_block_and_fit_files(fit_run):
    tmp, fb, res = fit_run
    out = tmp / "out"
    # once per NeRF source, the true intensity from the scene file given, fit.views views
    assert sorted(f[1:] for f in fb.fits) == [(tuple(TRUTH.light.intensity), 6)] * 2
    doc = json.loads((out / "metrics.json").read_text())
    rec = doc["recovery"]
    assert set(rec) == {"nerf", "nerf+depth"}
    for src, b in rec.items():
        assert b["intensity_from"] == "the true one, from the scene file"
        assert set(b["errors"]) >= {"centre", "radius", "height", "albedo_sphere_r",
                                    "light", "ambient_rel", "specular_rel", "shininess_rel"}
        assert all(e["value"] == 0.0 and e["met"] in (True, None) for e in b["errors"].values())
        assert b["errors"]["centre"]["target"] == TARGETS["centre"]
        assert load_scene(out / b["file"]) == TRUTH  # the run folder's copy reads back
        assert f"fit_{src}_s" in doc["stages"]
    html = (out / "report.html").read_text()
    for text in ("The scene recovered from the NeRF", "sphere centre (distance)",
                 "capture only", "capture + depth maps", "recovered:nerf", "a note"):
        assert text in html


def test_recovered_rows_are_in_metrics_csv(fit_run):
    tmp, _, _ = fit_run
    rows = _rows(tmp / "out")
    rec = [r for r in rows if r["geometry"].startswith("recovered:")]
    combos = {(r["method"], r["geometry"], r["prior"]) for r in rec}
    assert combos == {("exact", f"recovered:{s}", p) for s in ("nerf", "nerf+depth")
                      for p in ("shapes", "none")}
    # 2 lights x 1 colour x 2 views x 4 cases x 5 components x 3 regions
    assert len(rec) == 2 * 2 * 4 * 5 * 3
    # the fake fit is the truth: the fake relight then paints the truth exactly
    assert all(float(r["psnr"]) == math.inf for r in rec)
    # prior shapes is analytic on the recovered shapes: no geometry cost; none reads the NeRF
    assert {float(r["geometry_seconds"]) for r in rec if r["prior"] == "shapes"} == {0.0}
    assert all(float(r["geometry_seconds"]) > 0 for r in rec if r["prior"] == "none")


def test_fit_is_cached_and_keyed_on_its_settings(fit_run, tmp_path):
    tmp, _, _ = fit_run
    fb = FitBackend()
    run(fit_config(tmp), tmp_path / "again", backend=fb, progress=False, log=lambda m: None)
    assert fb.fits == [] and (tmp_path / "again" / "fit_nerf_depth.toml").is_file()
    fb2 = FitBackend()
    res = run(fit_config(tmp, views=4, intensity=[9.0, 9.0, 9.0]), tmp_path / "other",
              backend=fb2, progress=False, log=lambda m: None)
    assert sorted(f[1:] for f in fb2.fits) == [((9.0, 9.0, 9.0), 4)] * 2
    assert res["recovery"]["nerf"]["intensity_from"] == "fit.intensity"


def test_a_broken_fit_shows(tmp_path):
    """The twin of the runs above: a recovered sphere 0.1 off and a plane albedo 0.1 off
    give a centre error above its target (red in the report) and finite PSNR on the
    recovered rows, where the true fit gave 0 and inf."""
    broken = TRUTH.replace(sphere_center=(0.1, 0.0, 0.5), plane_albedo=(0.7, 0.7, 0.7))
    out = tmp_path / "out"
    res = run(fit_config(tmp_path), out, backend=FitBackend(broken), progress=False,
              log=lambda m: None)
    e = res["recovery"]["nerf"]["errors"]
    assert e["centre"]["value"] == pytest.approx(0.1) and e["centre"]["met"] is False
    assert e["albedo_plane_r"]["value"] == pytest.approx(0.1)
    assert e["albedo_plane_r"]["met"] is False
    rec = [r for r in _rows(out) if r["geometry"] == "recovered:nerf"
           and r["component"] == "composite" and r["region"] == "plane"]
    assert rec and all(float(r["psnr"]) < 60.0 for r in rec)
    assert '<td class="bad">0.1000</td>' in (out / "report.html").read_text()  # in red


def test_no_label_head_skips_the_fit(tmp_path):
    fb = FitBackend(labels=False)
    res = run(fit_config(tmp_path), tmp_path / "out", backend=fb, progress=False,
              log=lambda m: None)
    assert fb.fits == []
    assert res["recovery"]["nerf"]["skipped"] == "its checkpoint has no label head"
    assert not [r for r in _rows(tmp_path / "out") if r["geometry"].startswith("recovered:")]
    assert "not fitted: its checkpoint has no label head" in (
        tmp_path / "out" / "report.html").read_text()


def test_recovery_block_of_a_refused_fit():
    f = Fitted("nerf", None, None, error="light: behind every camera")
    b = recovery_block(f, TRUTH, TRUTH.light.intensity, 6)
    assert b["error"] == "light: behind every camera" and "errors" not in b


def test_real_backend_fit_refuses_a_bad_dataset_in_one_line(tmp_path):
    from validation.backend import RealBackend

    doc = RealBackend(progress=False).fit_scene(tmp_path / "model.ckpt", tmp_path / "none",
                                                (8.0, 8.0, 8.0), 6)
    assert doc == {"error": f"data: folder not found: {tmp_path / 'none'}"}


@pytest.mark.slow
def test_dask_workers_give_the_serial_recovered_rows(tmp_path):
    """The recovered cases (their fitted scenes travel with the cells) on two local Dask
    workers give the serial metrics, timing apart."""
    import sys

    import cloudpickle
    from fake_pipeline import _without_timing

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    cloudpickle.register_pickle_by_value(sys.modules[FakeBackend.__module__])
    broken = TRUTH.replace(plane_albedo=(0.7, 0.7, 0.7))  # finite PSNR: values to compare
    cfg = fit_config(tmp_path)
    run(cfg, tmp_path / "serial", backend=FitBackend(broken), progress=False,
        log=lambda m: None)
    run(cfg, tmp_path / "dask", backend=FitBackend(broken), progress=False,
        log=lambda m: None, workers=2)
    serial = _without_timing(tmp_path / "serial")
    assert serial == _without_timing(tmp_path / "dask")
    assert sum(r["geometry"].startswith("recovered:") for r in serial) == 240
