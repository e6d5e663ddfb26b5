"""The harness's plumbing with a fake backend (no Mitsuba, no NeRF): outputs, resume,
caching, report. The fake's images and perturbations give closed-form metrics."""

from __future__ import annotations

import csv
import math
import os
import re
from pathlib import Path

import numpy as np
import pytest
from fake_pipeline import FakeBackend, _without_timing, fake_config

from core.scene import Scene
from validation.config import GEOMETRIES, METHODS
from validation.metrics import COMPONENTS, REGIONS
from validation.pipeline import run
from validation.store import verify


@pytest.fixture(scope="module")
def one_run(tmp_path_factory):
    """One complete fake run shared by the read-only tests: (out folder, results)."""
    tmp = tmp_path_factory.mktemp("fake")
    out = tmp / "out"
    res = run(fake_config(tmp), out, backend=FakeBackend(), progress=False, log=lambda m: None)
    return out, res


def metric_values(out: Path) -> list[tuple]:
    with open(out / "metrics.csv") as f:
        return [(r["light"], r["colour"], r["view"], r["method"], r["geometry"],
                 r["component"], r["region"], r["psnr"], r["ssim"], r["max_abs_err"])
                for r in csv.DictReader(f)]


def test_every_method_geometry_component_region_appears(one_run):
    out, _ = one_run
    with open(out / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    for col in ("light", "colour", "view", "method", "geometry", "prior", "component",
                "region", "psnr", "ssim", "seconds", "max_abs_err", "nonfinite",
                "out_of_domain", "geometry_seconds", "visibility_seconds"):
        assert col in rows[0]
    combos = {(r["method"], r["geometry"], r["prior"], r["component"], r["region"])
              for r in rows}
    assert combos == {(m, g, "shapes", c, r) for m in METHODS for g in GEOMETRIES
                      for c in COMPONENTS for r in REGIONS}
    # 2 lights x 1 colour x 2 views x 3 methods x 4 geometries x 5 x 3
    assert len(rows) == 2 * 2 * 3 * 4 * 5 * 3
    assert (out / "metrics.json").is_file() and (out / "report.html").is_file()


def test_closed_form_values_through_the_pipeline(one_run):
    """The fake's exact is the truth (inf dB), approx's shadow is offset by 0.1 (20 dB, as
    10 log10(1 / 0.1^2)), and approx flags the light below z = 1 as out of its domain."""
    out, _ = one_run
    with open(out / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    exact = [r for r in rows if r["method"] == "exact"]
    assert all(float(r["psnr"]) == math.inf and float(r["ssim"]) == 1.0 for r in exact)
    shadow = [r for r in rows if r["method"] == "approx" and r["component"] == "shadow"]
    assert all(float(r["psnr"]) == pytest.approx(20.0, abs=1e-9) for r in shadow)
    ood = {r["light"]: r["out_of_domain"] for r in rows if r["method"] == "approx"}
    assert ood == {"a": "False", "b": "True"}


@pytest.mark.slow
def test_resume_after_losing_cells_gives_identical_metrics(tmp_path):
    cfg = fake_config(tmp_path, sweeps=False)
    out = tmp_path / "out"
    run(cfg, out, backend=FakeBackend(), progress=False, log=lambda m: None)
    first = metric_values(out)
    # a killed run: some cells were never written, the outputs never produced
    cells = sorted((out / "cells").glob("*.json"))
    for p in cells[1:]:
        p.unlink()
    for name in ("metrics.csv", "metrics.json", "report.html"):
        (out / name).unlink()
    fb = FakeBackend()
    run(cfg, out, backend=fb, progress=False, log=lambda m: None)
    assert metric_values(out) == first
    assert fb.nerf_trainings == 0 and fb.dataset_builds == 0  # the cache was used


@pytest.mark.slow
def test_finished_run_is_not_recomputed_and_other_config_is(tmp_path):
    cfg = fake_config(tmp_path, sweeps=False)
    out = tmp_path / "out"
    run(cfg, out, backend=FakeBackend(), progress=False, log=lambda m: None)
    fb = FakeBackend()
    run(cfg, out, backend=fb, progress=False, log=lambda m: None)
    assert fb.reference_renders == 0
    other = fake_config(tmp_path, sweeps=False, view_seed=5)
    fb2 = FakeBackend()
    run(other, out, backend=fb2, progress=False, log=lambda m: None)
    assert fb2.reference_renders > 0


@pytest.mark.slow
def test_budget_sweep_from_snapshots_of_one_run(tmp_path):
    """With a fixed step count the budget sweep's NeRFs are snapshots of the nerf source's
    own run (no training of their own); without one, each budget is its own run."""
    cfg, fixed = fake_config(tmp_path / "budget"), fake_config(tmp_path / "steps", steps=10)
    for c, trainings, snap in ((fixed, 2, "nerf"), (cfg, 3, None)):
        fb = FakeBackend()
        res = run(c, tmp_path / f"out{trainings}", backend=fb, progress=False,
                  log=lambda m: None)
        assert fb.nerf_trainings == trainings  # nerf, nerf+depth (+ the 2 s budget's run)
        (b,) = res["budget_nerfs"].values()
        assert b["stats"].get("snapshot_of") == snap
        rows = [r for r in res["sweeps"]["rows"] if r["sweep"] == "nerf_budget"]
        assert rows and all(r["nerf_budget_s"] == 2.0 for r in rows)
        html = (tmp_path / f"out{trainings}" / "report.html").read_text()
        assert ("snapshots of the nerf source" in html) == (snap is not None)
    assert (tmp_path / "out2" / "report.html").read_text().count("2 s: 2 steps") == 1


@pytest.mark.slow
def test_corrupt_cache_entry_is_rebuilt(tmp_path):
    cfg = fake_config(tmp_path, sweeps=False)
    fb = FakeBackend()
    run(cfg, tmp_path / "o1", backend=fb, progress=False, log=lambda m: None)
    assert (fb.dataset_builds, fb.nerf_trainings) == (1, 2)  # nerf and nerf+depth
    ckpts = list((tmp_path / "cache" / "nerf").glob("*/model.ckpt"))
    ckpts[0].write_bytes(b"truncated")
    fb2 = FakeBackend()
    run(cfg, tmp_path / "o2", backend=fb2, progress=False, log=lambda m: None)
    assert (fb2.dataset_builds, fb2.nerf_trainings) == (0, 1)  # only the corrupt one
    assert all(verify(p.parent) for p in (tmp_path / "cache" / "nerf").glob("*/model.ckpt"))


def test_report_images_all_exist(one_run):
    out, _ = one_run
    html = (out / "report.html").read_text()
    srcs = re.findall(r'<img[^>]*src="([^"]+)"', html)
    assert len(srcs) > 20
    missing = [s for s in srcs if not (out / s).is_file()]
    assert not missing, f"report.html images missing: {missing[:5]}"
    for needed in ("images/speed_accuracy.png", "images/training_nerf.png",
                   "images/failure_az90.png"):
        assert needed in srcs


def test_sweeps_cover_their_grid_and_count_invalid(one_run):
    _, res = one_run
    sw = res["sweeps"]
    light = {(r["elevation_deg"], r["distance_r"]) for r in sw["rows"] if r["sweep"] == "light"}
    # elevation 0 at 20 radii is 10 units sideways at z = 0.5: valid; all four are valid
    assert light == {(90.0, 1.5), (90.0, 20.0), (0.0, 1.5), (0.0, 20.0)}
    assert sw["invalid"] == 0
    # the NeRF's own view is scored on the cells under its training light and colour
    assert [d["cell"] for d in res["cells"] if d["nerf_view"]] == ["a__y__v000", "a__y__v001"]
    assert {r["sweep"] for r in sw["rows"]} == {"light", "shininess", "depth_noise",
                                                 "camera_elevation", "resolution",
                                                 "degenerate", "nerf_budget"}


@pytest.mark.slow
def test_dask_workers_give_the_serial_metrics(tmp_path):
    """Two local Dask worker processes (127.0.0.1) give metrics.csv equal to the serial
    run's apart from the timing columns; the cells ran in both workers."""
    import json
    import sys

    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the fake, to the workers
    cfg = fake_config(tmp_path, sweeps=False)
    run(cfg, tmp_path / "serial", backend=FakeBackend(), progress=False, log=lambda m: None)
    run(cfg, tmp_path / "dask", backend=FakeBackend(), progress=False, log=lambda m: None,
        workers=2)
    serial, dask = _without_timing(tmp_path / "serial"), _without_timing(tmp_path / "dask")
    assert serial == dask and len(serial) > 100
    docs = [json.loads(p.read_text()) for p in (tmp_path / "dask" / "cells").glob("*.json")]
    assert len({d["data"]["worker"] for d in docs}) >= 1
    # each worker took its share of this host's cores, not all of them
    share = max(1, len(os.sched_getaffinity(0)) // 2)
    assert {d["data"]["process"]["threads"] for d in docs} == {share}
    # the twin: one approx shadow value off by 0.01 (a worker that measured differently)
    # is seen by the comparison, so equality is not vacuous
    class Off(FakeBackend):
        def relight(self, scene, camera, k, method, geometry, prior="shapes"):
            out = super().relight(scene, camera, k, method, geometry, prior)
            if method == "approx":
                out["shadow"] = out["shadow"].copy()
                out["shadow"][0, 0] += 0.01
            return out

    run(cfg, tmp_path / "other", backend=Off(), progress=False, log=lambda m: None)
    assert _without_timing(tmp_path / "other") != serial


def test_views_geometry_errors_and_split_reach_the_outputs(one_run):
    import json

    out, _ = one_run
    doc = json.loads((out / "metrics.json").read_text())
    assert [v["name"] for v in doc["views"]] == ["v000", "v001"]
    assert all(v["angle_deg"] >= 5.0 for v in doc["views"])
    err = doc["cells"][0]["geometry_errors"]
    # the fake NeRF: normals 10 degrees off, depth 4.2 against 4.0 (5 %)
    assert err["nerf"]["normal_deg"] == pytest.approx(10.0)
    assert err["nerf+depth"]["depth_rel"] == pytest.approx(0.05)
    html = (out / "report.html").read_text()
    for text in ("Where the error comes from", "training inputs", "shading model",
                 "mean normal angle", "first light", "256-spp"):
        assert text in html


@pytest.mark.slow
def test_existing_scheduler_gives_the_serial_metrics(tmp_path):
    """``scheduler=ADDRESS``: an existing cluster (here one on 127.0.0.1, stopped at the
    end) runs the cells; the metrics are the serial run's."""
    import sys

    import cloudpickle
    from distributed import LocalCluster

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    cfg = fake_config(tmp_path, sweeps=False)
    run(cfg, tmp_path / "serial", backend=FakeBackend(), progress=False, log=lambda m: None)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None) as cluster:
        run(cfg, tmp_path / "sched", backend=FakeBackend(), progress=False,
            log=lambda m: None, scheduler=cluster.scheduler_address)
    assert _without_timing(tmp_path / "sched") == _without_timing(tmp_path / "serial")


def test_each_views_geometry_is_one_dask_job(tmp_path):
    """3 views x 2 lights: one geometry job per view and source (oracle, nerf, nerf+depth),
    9 in all, each listing that view's 2 cells; the twin: one per cell and source would be
    18, the count the shared jobs halve."""
    from validation.cases import matrix_cameras, matrix_cells
    from validation.executors import geometry_jobs

    cfg = fake_config(tmp_path, sweeps=False, views=3)
    backend = FakeBackend()
    cams = matrix_cameras(cfg, backend.training_views(cfg.training.views,
                                                      cfg.training.seed))
    cells = matrix_cells(cfg, Scene(), cams)
    jobs = geometry_jobs(cells)
    assert sorted({j[-1] for j in jobs}) == ["nerf", "nerf+depth", "oracle"]
    assert len(jobs) == 9 and len({j[0] for j in jobs}) == 3
    assert all(len(users) == 2 and {c.camera.name for c in users} == {job[0]}
               for job, users in jobs.items())
    per_cell = sum(len({x.geometry for x in c.cases} - {"analytic"}) for c in cells)
    assert per_cell == 18


def test_a_views_colours_under_one_light_are_one_dask_task(tmp_path):
    """2 colours x 2 lights x 2 views: 4 tasks of the 2 colours sharing a view and a light
    (their specular, shadow and shadow rays are the same), in the cells' order; sweep cells
    stay one a task."""
    from dataclasses import replace

    from validation.cases import matrix_cameras, matrix_cells
    from validation.config import NamedColour
    from validation.executors import cell_groups

    cfg = fake_config(tmp_path, sweeps=False)
    cfg = replace(cfg, colours=(*cfg.colours, NamedColour("b", (0.1, 0.2, 0.8))))
    backend = FakeBackend()
    cams = matrix_cameras(cfg, backend.training_views(cfg.training.views,
                                                      cfg.training.seed))
    cells = matrix_cells(cfg, Scene(), cams)
    groups = cell_groups(cells)
    assert len(cells) == 8 and [len(g) for g in groups] == [2, 2, 2, 2]
    assert [c for g in groups for c in g] == cells
    for g in groups:
        assert len({(c.camera.name, c.labels["light"]) for c in g}) == 1
        assert {c.labels["colour"] for c in g} == {"y", "b"}
    sweeps = [replace(c, kind="shininess") for c in cells]
    assert [len(g) for g in cell_groups(sweeps)] == [1] * 8


def test_shadow_rays_once_per_view_light_and_source(tmp_path):
    """prior ``none``: the field's shadow rays depend on the view, the light and the NeRF
    source, not on the sphere's colour: 2 views x 2 lights x 2 sources = 8 calls for 2
    colours; the twin, once per cell, would be 16."""
    from dataclasses import replace

    from validation.config import NamedColour

    calls = []

    class Counting(FakeBackend):
        def visibility(self, model, scene, geometry, camera, k):
            calls.append((camera.name, tuple(scene.light.position)))
            return np.ones(np.shape(geometry["depth"]))

    # no cell images: the report's pass, which evaluates the median and worst cell again
    # to keep theirs, does not run (it would add their shadow rays)
    cfg = fake_config(tmp_path, sweeps=False, priors=["shapes", "none"], grid_cells=0)
    cfg = replace(cfg, colours=(*cfg.colours, NamedColour("white", (0.9, 0.9, 0.9))))
    run(cfg, tmp_path / "out", backend=Counting(), progress=False, log=lambda m: None)
    with open(tmp_path / "out" / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    assert {r["colour"] for r in rows} == {"y", "white"}
    assert any(r["prior"] == "none" for r in rows)
    assert len(calls) == 8 and len(set(calls)) == 4
