"""Mitsuba's own speed against accuracy: the reference at 1, 4, 16, 64 samples per pixel.

Each spp = s x s is the stratified, unjittered, box-filtered render at supersample s,
compared (composite, all pixels, display values) with the matrix's truth at supersample k
of the same cell. Each is rendered twice; the second (warm: kernels compiled) is timed.
"""

from __future__ import annotations

import math
import time
from typing import Any

from core.scene import Scene
from validation.backend import Backend
from validation.config import MatrixConfig
from validation.matrix import Cell, matrix_cameras
from validation.metrics import measure
from validation.store import JsonStore


def mitsuba_series(cfg: MatrixConfig, base: Scene, backend: Backend, ref: Any,
                   store: JsonStore) -> list[dict[str, Any]]:
    """[{"spp", "ms", "psnr", "ssim"}] for the first light and colour of view ``speed.view``."""
    saved = store.load("speed")
    if saved is not None:
        return saved["series"]
    cam = matrix_cameras(cfg)[cfg.speed.view]
    cell = Cell(cfg.lights[0], cfg.colours[0], cam)
    scene = cell.scene(base)
    truth = backend.reference_render(ref, scene, cam, cfg.supersample)
    series = []
    for spp in cfg.speed.spp:
        s = math.isqrt(spp)
        backend.reference_render(ref, scene, cam, s)  # warm-up: compile for this size
        t0 = time.perf_counter()
        img = backend.reference_render(ref, scene, cam, s)
        ms = 1e3 * (time.perf_counter() - t0)
        m = {(x.component, x.region): x for x in measure(truth, img, truth["mask"],
                                                         ("composite",))}
        series.append({"spp": spp, "ms": ms, "psnr": m[("composite", "all")].psnr,
                       "ssim": m[("composite", "all")].ssim})
    store.save("speed", {"cell": cell.name, "truth_spp": cfg.supersample ** 2,
                         "series": series})
    return series
