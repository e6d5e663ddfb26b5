"""The real pipeline on a tiny matrix (slow): SIGKILL and restart, then image-error floors.

The tiny matrix (tests/tiny_matrix.py): 32x32 pixels, supersample 2, one view, two lights (the
report's (0, 2.5, 1.5) and (0, 0, 5)) x three sphere colours, a small NeRF (grid 48) trained on
16 views at 32x32 under the first light for a 4 s wall-clock budget, relit with prior
``shapes`` and, from its own normals, labels and shadow rays, ``none`` (so the restarts and
the Dask run below are compared on prior ``none`` too). This field is too small to show a
thread-count dependence of the normal grids; `tests/test_nerf_normals.py` tests that.

SIGKILL (the runs are made once per test run, ``tiny_runs``; the browser's matrix report is
the uninterrupted one's): one run of ``validation/run_matrix.py`` is killed while its NeRF
trains (a fresh cache: every entry left verifies, the partial build is no entry), started
again and killed after its first finished cell, then started again to the end: it skips the
saved cells and ends with exactly the metrics (PSNR, SSIM, max-abs error) of an
uninterrupted run. Both use the NeRF the first restart trained (the cache), so they agree bit
for bit however many steps the wall-clock budget allowed.

Floors: the uninterrupted run's pooled PSNR (all pixels) per method x geometry x component
must reach the measured value (`MEASURED`, one run on the 2-core machine,
mitsuba 3.9.1 llvm_ad_rgb; capped at 100 dB, float precision) minus a margin: 3 dB for
exact from analytic and oracle geometry (float precision and shadow-edge sub-samples), 5 dB
for the rest. On failure the cell images (truth, relit, error heat map) are in the folder
named in the assertion message.
"""

from __future__ import annotations

import csv
import math
import os
import re
import signal
import time
from pathlib import Path

import pytest
from tiny_matrix import start

from validation.metrics import pooled_psnr

COMPONENTS = ("ambient", "diffuse", "specular", "composite", "shadow")
# Pooled PSNR (dB, all pixels) per component, in the order of COMPONENTS, measured on the tiny
# matrix. Analytic and oracle geometry give the same images here.
_EXACT = (162.13, 150.92, 144.06, 146.1, math.inf)
_APPROX = (162.13, 27.04, 70.54, 33.46, 15.25)
_STYLIZED = (24.42, 7.19, 24.83, 8.42, 14.5)
# NeRF geometry has no floor here: this NeRF trains for 4 s and relights a black image (a
# floor from that run could not fail); the NeRF path's floors need a NeRF that trains.
MEASURED: dict[tuple[str, str, str], float] = {
    (m, g, c): v
    for m, vals in (("exact", _EXACT), ("approx", _APPROX), ("stylized", _STYLIZED))
    for g in ("analytic", "oracle") for c, v in zip(COMPONENTS, vals, strict=True)}
MARGIN = {"exact/analytic": 3.0, "exact/oracle": 3.0}
DEFAULT_MARGIN = 5.0
CAP = 100.0  # floors above float precision's ~100 dB would pin rounding, not accuracy
# One shadow sub-sample on the other side of a shadow edge (float32 Mitsuba against float64
# closed form) costs 10 log10(1024 / 0.25^2) = 42 dB at 32x32, k = 2: the exact shadow floor.
SHADOW_EXACT_FLOOR = 40.0


def floor(method: str, geometry: str, component: str) -> float:
    if method == "exact" and geometry != "nerf" and component == "shadow":
        return SHADOW_EXACT_FLOOR
    measured = MEASURED[(method, geometry, component)]
    return min(measured, CAP) - MARGIN.get(f"{method}/{geometry}", DEFAULT_MARGIN)


def _rows(out: Path) -> list[dict[str, str]]:
    with open(out / "metrics.csv") as f:
        return list(csv.DictReader(f))


def _metrics(out: Path) -> list[tuple]:
    return sorted((r["light"], r["colour"], r["view"], r["method"], r["geometry"], r["prior"],
                   r["component"], r["region"], r["psnr"], r["ssim"], r["max_abs_err"])
                  for r in _rows(out))


@pytest.fixture(scope="module")
def runs(tiny_runs):
    """The killed-and-restarted run's folder, the uninterrupted one's, and what was seen
    between (tests/tiny_matrix.py, run once per test run)."""
    return Path(tiny_runs["killed"]), Path(tiny_runs["uninterrupted"]), tiny_runs


# -- SIGKILL ------------------------------------------------------------------------------------
@pytest.mark.slow
def test_sigkill_leaves_no_corrupt_cache_entry(runs):
    _, _, seen = runs
    assert seen["killed_in_training"] is True, \
        f"the run ended before it could be killed in training: {seen['killed_in_training']}"
    assert seen["bad_after_training_kill"] == []
    assert seen["nerf_entries_after_training_kill"] == []  # the partial build is no entry
    assert seen["bad_after_cell_kill"] == [] and seen["bad_at_end"] == []
    assert seen["partials_left"] == [], "a killed build's partial folder was kept"


@pytest.mark.slow
def test_sigkill_restart_gives_the_uninterrupted_metrics(runs):
    out_k, out_u, seen = runs
    assert seen["killed_after_cell"] is True, \
        f"the run ended before it could be killed after a cell: {seen['killed_after_cell']}"
    assert 1 <= seen["cells_saved"] < 6 and not seen["csv_after_kill"]
    assert _metrics(out_k) == _metrics(out_u)


# -- floors -------------------------------------------------------------------------------------
def pooled(rows, method, geometry, component, region="all") -> float:
    return pooled_psnr([float(r["mse"]) for r in rows if r["method"] == method and
                        r["geometry"] == geometry and r["component"] == component and
                        r["region"] == region])


@pytest.mark.slow
def test_psnr_floors(runs):
    _, out, _ = runs
    rows = _rows(out)
    failures = []
    for m, g, c in MEASURED:
        got, lo = pooled(rows, m, g, c), floor(m, g, c)
        if not got >= lo:
            failures.append(f"{m}/{g}/{c}: {got:.2f} dB < floor {lo:.2f}")
    assert not failures, (f"PSNR below the floor: {'; '.join(failures)}; truth, relit and "
                          f"error images in {out / 'images' / 'cells'}")


@pytest.mark.slow
def test_psnr_floors_bite(runs):
    """The twin: stylized's images held to exact's floors fail them."""
    _, out, _ = runs
    rows = _rows(out)
    for g in ("analytic", "oracle"):
        assert pooled(rows, "stylized", g, "composite") < floor("exact", g, "composite")


def _dask_workers(pid: int) -> list[int]:
    """The Dask worker processes under ``pid`` (multiprocessing spawns)."""
    import psutil

    out = []
    for p in psutil.Process(pid).children(recursive=True):
        try:
            cmd = " ".join(p.cmdline())
        except psutil.Error:
            continue
        if "spawn_main" in cmd and "resource_tracker" not in cmd:
            out.append(p.pid)
    return out


@pytest.mark.slow
def test_killed_dask_worker_loses_nothing(runs, tmp_path):
    """``--workers 2``: one worker is SIGKILLed once the first cell is saved; Dask runs its
    cell again elsewhere and the run ends with the serial run's metrics."""
    _, out_u, seen = runs
    out = tmp_path / "dask"
    p = start(Path(seen["cfg"]), out, "--workers", "2")
    killed: list[int] = []

    def first_cell_then_kill() -> bool:
        if len(list((out / "cells").glob("*.json"))) < 1:
            return False
        pids = _dask_workers(p.pid)
        if pids:
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])
            return True
        return False

    t0 = time.monotonic()
    while not first_cell_then_kill():
        assert p.poll() is None, f"the run ended before a worker was killed: {p.stderr.read()}"
        assert time.monotonic() - t0 < 300, "no cell was saved"
        time.sleep(0.02)
    _, err = p.communicate(timeout=600)
    assert p.returncode == 0, err[-2000:]
    assert killed
    assert _metrics(out) == _metrics(out_u)


@pytest.mark.slow
def test_exact_analytic_target(runs):
    """The closed form's target: exact/analytic composite >= 60 dB."""
    _, out, _ = runs
    rows = _rows(out)
    where = f"images in {out / 'images' / 'cells'}"
    assert pooled(rows, "exact", "analytic", "composite") >= 60.0, where
    assert pooled(rows, "exact", "oracle", "composite") >= 60.0, where


@pytest.mark.slow
def test_every_combination_is_present_and_finite(runs):
    _, out, _ = runs
    rows = _rows(out)
    regions = ("all", "sphere", "plane")
    assert {(r["method"], r["geometry"], r["prior"], r["component"], r["region"])
            for r in rows} == {
        (m, g, "shapes", c, reg) for m in ("exact", "approx", "stylized")
        for g in ("analytic", "oracle", "nerf") for c in COMPONENTS
        for reg in regions} | {  # prior none: the NeRF's own normals and labels
        ("exact", "nerf", "none", c, reg) for c in COMPONENTS for reg in regions}
    assert all(int(r["nonfinite"]) == 0 for r in rows)
    assert all(not math.isnan(float(r["psnr"])) for r in rows if r["region"] == "all")


@pytest.mark.slow
def test_real_report_has_every_image(runs):
    _, out, _ = runs
    for name in ("metrics.csv", "metrics.json", "report.html"):
        assert (out / name).is_file()
    srcs = re.findall(r'<img[^>]*src="([^"]+)"', (out / "report.html").read_text())
    assert srcs and all((out / s).is_file() for s in srcs), \
        [s for s in srcs if not (out / s).is_file()][:5]
