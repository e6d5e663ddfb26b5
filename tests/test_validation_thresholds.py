"""Image-error floors per method x geometry x component, from a tiny real matrix (slow).

The tiny matrix (`TINY`): 40x40 pixels, supersample 2, one view, two lights (the report's
(0, 2.5, 1.5) and (0, 0, 5)) x two sphere colours, a NeRF trained on 24 views at 40x40
under the first light for 25 s (wall clock, so not bit-reproducible: the margins absorb
that). Floors are the measured pooled PSNR
(all pixels, capped at 100 dB) minus a margin, MEASURED below being the values of the run on
2026-12-13 (2-core machine, mitsuba 3.9.1 llvm_ad_rgb): margin 3 dB for the exact/analytic
and exact/oracle paths (their error is float precision and shadow-edge sub-samples), 5 dB
for the NeRF and the approximate methods. On failure the cell images (truth, relit, error heat
map) are in the folder named in the assertion message.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from validation.config import config_from_dict
from validation.metrics import pooled_psnr

ROOT = Path(__file__).resolve().parent.parent

TINY = {
    "matrix": {"resolution": 40, "supersample": 2, "views": 1, "grid_cells": 4},
    "lights": [{"name": "report", "position": [0.0, 2.5, 1.5]},
               {"name": "zenith", "position": [0.0, 0.0, 5.0]}],
    "colours": [{"name": "yellow", "albedo": [0.8, 0.7, 0.05]},
                {"name": "blue", "albedo": [0.1, 0.25, 0.8]}],
    "training": {"views": 24, "resolution": 40, "seed": 0, "budget_s": 25,
                 "nerf": {"res": 64, "coarse_levels": 1, "upsample_at": [0.3]}},
    "speed": {"spp": [1, 4]},
    "sweeps": {"enabled": False},
}

COMPONENTS = ("ambient", "diffuse", "specular", "composite", "shadow")
# Pooled PSNR (dB, all pixels) per component, in the order of COMPONENTS, measured on the tiny
# matrix (twice, identical). Analytic and oracle geometry give the same images here.
_EXACT = (162.08, 150.84, 141.82, 143.97, math.inf)
_APPROX = (162.08, 26.61, 70.26, 33.07, 14.99)
_STYLIZED = (24.39, 7.17, 24.36, 8.41, 14.23)
MEASURED: dict[tuple[str, str, str], float] = {
    (m, g, c): v
    for m, vals in (("exact", _EXACT), ("approx", _APPROX), ("stylized", _STYLIZED))
    for g in ("analytic", "oracle") for c, v in zip(COMPONENTS, vals, strict=True)}
MARGIN = {"exact/analytic": 3.0, "exact/oracle": 3.0}
DEFAULT_MARGIN = 5.0
CAP = 100.0  # floors above float precision's ~100 dB would pin rounding, not accuracy
# One shadow sub-sample on the other side of a shadow edge (float32 Mitsuba against float64
# closed form) costs 10 log10(1600 / 0.25^2) = 44 dB at 40x40, k = 2: the exact shadow floor.
SHADOW_EXACT_FLOOR = 40.0


def floor(method: str, geometry: str, component: str) -> float:
    if method == "exact" and component == "shadow":
        return SHADOW_EXACT_FLOOR
    measured = MEASURED[(method, geometry, component)]
    return min(measured, CAP) - MARGIN.get(f"{method}/{geometry}", DEFAULT_MARGIN)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from validation.pipeline import run

    tmp = tmp_path_factory.mktemp("tiny")
    data = {**TINY, "matrix": {**TINY["matrix"], "cache_dir": str(ROOT / ".cache" / "tests")}}
    cfg = config_from_dict(data, source="tests/test_validation_thresholds.py")
    out = tmp / "out"
    run(cfg, out, progress=False, log=lambda m: None)
    with open(out / "metrics.csv") as f:
        rows = list(csv.DictReader(f))
    return out, rows


def pooled(rows, method, geometry, component, region="all") -> float:
    return pooled_psnr([float(r["mse"]) for r in rows if r["method"] == method and
                        r["geometry"] == geometry and r["component"] == component and
                        r["region"] == region])


@pytest.mark.slow
def test_psnr_floors(tiny_run):
    out, rows = tiny_run
    failures = []
    for m, g, c in MEASURED:
        got, lo = pooled(rows, m, g, c), floor(m, g, c)
        if not got >= lo:
            failures.append(f"{m}/{g}/{c}: {got:.2f} dB < floor {lo:.2f}")
    assert not failures, (f"PSNR below the floor: {'; '.join(failures)}; truth, relit and "
                          f"error images in {out / 'images' / 'cells'}")


@pytest.mark.slow
def test_headline_targets(tiny_run):
    """The brief's targets: exact/analytic composite >= 60 dB; exact/nerf >= 35 dB with
    SSIM >= 0.98 (here on the tiny matrix: 40x40, a NeRF of 25 s)."""
    out, rows = tiny_run
    where = f"images in {out / 'images' / 'cells'}"
    assert pooled(rows, "exact", "analytic", "composite") >= 60.0, where
    assert pooled(rows, "exact", "oracle", "composite") >= 45.0, where
    nerf = [r for r in rows if (r["method"], r["geometry"], r["component"], r["region"]) ==
            ("exact", "nerf", "composite", "all")]
    ssim = sum(float(r["ssim"]) for r in nerf) / len(nerf)
    assert pooled(rows, "exact", "nerf", "composite") >= 35.0, where
    assert ssim >= 0.98, f"exact/nerf composite SSIM {ssim:.4f} < 0.98; {where}"


@pytest.mark.slow
def test_every_combination_is_finite(tiny_run):
    _, rows = tiny_run
    assert {(r["method"], r["geometry"]) for r in rows} == {
        (m, g) for m in ("exact", "approx", "stylized")
        for g in ("analytic", "oracle", "nerf")}
    assert all(int(r["nonfinite"]) == 0 for r in rows)
    assert all(not math.isnan(float(r["psnr"])) for r in rows if r["region"] == "all")


@pytest.mark.slow
def test_real_report_has_every_image(tiny_run):
    import re

    out, _ = tiny_run
    for name in ("metrics.csv", "metrics.json", "report.html"):
        assert (out / name).is_file()
    srcs = re.findall(r'<img[^>]*src="([^"]+)"', (out / "report.html").read_text())
    assert srcs and all((out / s).is_file() for s in srcs), \
        [s for s in srcs if not (out / s).is_file()][:5]
