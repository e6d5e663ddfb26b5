"""Mitsuba's own speed against accuracy: the reference at 1, 4, 16, 64 samples per pixel.

Each spp = s x s is the stratified, unjittered, box-filtered render at supersample s of the
first cell of view ``speed.view``, compared (composite, all pixels, display values) with the
same view rendered at ``speed.truth_spp`` (>= 256) samples a pixel: its own converged truth.
Where resolution^2 x truth_spp exceeds ``speed.max_samples`` (memory), the series and its
truth are rendered at the largest halving of the matrix's resolution that fits, and say so.
Each is rendered twice; the second (warm: kernels compiled) is timed.
"""

from __future__ import annotations

import math
import time
from typing import Any

from core.cameras import Camera
from validation.backend import Backend
from validation.cases import Cell
from validation.config import MatrixConfig
from validation.metrics import measure
from validation.store import JsonStore


def series_resolution(cfg: MatrixConfig) -> int:
    res = cfg.resolution
    while res > 8 and res * res * cfg.speed.truth_spp > cfg.speed.max_samples:
        res //= 2
    return res


def mitsuba_series(cfg: MatrixConfig, cell: Cell, backend: Backend, ref: Any,
                   store: JsonStore) -> dict[str, Any]:
    """{"cell", "resolution", "truth_spp", "series": [{"spp", "ms", "psnr", "ssim"}]}."""
    saved = store.load("speed")
    if saved is not None:
        return saved
    res = series_resolution(cfg)
    cam = Camera(cell.camera.c2w, res, res, cell.camera.camera_angle_x, cell.camera.name)
    truth = backend.reference_render(ref, cell.scene, cam, math.isqrt(cfg.speed.truth_spp))
    series = []
    for spp in cfg.speed.spp:
        s = math.isqrt(spp)
        backend.reference_render(ref, cell.scene, cam, s)  # warm-up: compile for this size
        t0 = time.perf_counter()  # all a user waits for: the geometry pass too
        img = backend.reference_render(ref, cell.scene, cam, s, reuse_geometry=False)
        ms = 1e3 * (time.perf_counter() - t0)
        m = {(x.component, x.region): x for x in measure(truth, img, truth["mask"],
                                                         ("composite",))}
        series.append({"spp": spp, "ms": ms, "psnr": m[("composite", "all")].psnr,
                       "ssim": m[("composite", "all")].ssim})
    doc = {"cell": cell.name, "resolution": res, "truth_spp": cfg.speed.truth_spp,
           "series": series}
    store.save("speed", doc)
    return doc
