"""The whole run: training data and NeRF (cached), the matrix, Mitsuba's speed series, the
sweeps, then ``metrics.csv``, ``metrics.json`` and ``report.html`` under the output folder.

Everything finished is persisted as it completes (cells, sweeps, the speed series, each
view's geometry), stamped with a run key: a hash of the configuration, the scene, the NeRF
checkpoint's digest and the code. A killed run started again with the same configuration
skips what is done and ends with the same metrics.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from core.scene import load_scene
from validation import warmup
from validation.backend import Backend, RealBackend
from validation.cache import key_hash
from validation.config import MatrixConfig
from validation.store import JsonStore


def run_key(cfg: MatrixConfig, scene_dict: dict, nerf_digest: str | None, backend: Backend
            ) -> str:
    return key_hash({"config": cfg.to_dict(), "scene": scene_dict, "nerf": nerf_digest,
                     "code": backend.source_digest(("core", "reference", "relight",
                                                    "validation"))})


def run(cfg: MatrixConfig, out: str | Path, backend: Backend | None = None,
        progress: bool = True, log=print) -> dict[str, Any]:
    """Run everything ``cfg`` asks for into ``out``; returns the results document."""
    from validation.images import save_cell_images
    from validation.matrix import run_matrix_cells
    from validation.outputs import write_outputs
    from validation.speed import mitsuba_series
    from validation.sweeps import run_sweeps
    from validation.training import get_nerf, is_cached

    backend = backend or RealBackend(progress=progress)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_run = time.perf_counter()
    stages: dict[str, float] = {}
    base = load_scene(cfg.scene_path())

    t0 = time.perf_counter()
    ref = backend.reference(base)
    stages["reference_setup_s"] = time.perf_counter() - t0

    trained = model = None
    if "nerf" in cfg.geometries:
        t0 = time.perf_counter()
        child = (warmup.start(cfg.methods) if isinstance(backend, RealBackend)
                 and not is_cached(cfg, base, backend) else None)
        trained = get_nerf(cfg, base, backend, log=log)
        if child is not None and (why := warmup.wait(child)):
            log(f"relight warm-up failed ({why}); the matrix compiles the kernels itself")
        model = backend.load_nerf(trained.checkpoint)
        stages["nerf_cache_s"] = time.perf_counter() - t0
        stages["dataset_build_s"] = trained.dataset_s
        stages["nerf_train_s"] = trained.train_s
    key = run_key(cfg, base.to_dict(), trained.digest if trained else None, backend)

    def images(cell, truth, relit, maps):
        save_cell_images(out / "images" / "cells" / cell.name, truth, relit,
                         maps.get("nerf_rgb"))

    t0 = time.perf_counter()
    docs = run_matrix_cells(cfg, base, backend, ref, model, out, key, images, progress)
    stages["matrix_s"] = time.perf_counter() - t0

    misc = JsonStore(out / "work", key)
    t0 = time.perf_counter()
    speed = mitsuba_series(cfg, base, backend, ref, misc) if cfg.speed.spp else []
    stages["speed_s"] = time.perf_counter() - t0

    sweeps = None
    if cfg.sweeps.enabled:
        def nerf_for_budget(b: float):
            return backend.load_nerf(get_nerf(cfg, base, backend, budget_s=b,
                                              log=log).checkpoint)

        t0 = time.perf_counter()
        sweeps = run_sweeps(cfg, base, backend, ref, JsonStore(out / "sweeps", key),
                            nerf_for_budget if "nerf" in cfg.geometries else None, progress)
        stages["sweeps_s"] = time.perf_counter() - t0

    stages["total_s"] = time.perf_counter() - t_run
    results = {"config": cfg.to_dict(), "config_source": cfg.source, "run_key": key,
               "scene": base.to_dict(), "cells": docs, "speed": speed, "sweeps": sweeps,
               "training": None if trained is None else {
                   "stats": trained.stats, "checkpoint_digest": trained.digest,
                   "dataset_s": trained.dataset_s, "train_s": trained.train_s},
               "stages": stages}
    write_outputs(results, cfg, out, progress=progress)
    return results
