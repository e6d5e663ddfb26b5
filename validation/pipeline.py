"""The whole run: training data and NeRFs (cached), the scenes fitted from them (cached,
``[fit]``), the cases, the matrix, Mitsuba's speed series, the sweeps, then
``metrics.csv``, ``metrics.json`` and ``report.html``.

    config (`validation.config`) -> cases (`validation.cases`) -> sources: the NeRFs and
    their fits, each source in a process of its own (`validation.sources`) -> evaluate
    (truth, relit, measurements: `validation.evaluate`) run by the executors (serial or
    Dask: `validation.executors`) -> outputs (`validation.outputs`)

Everything finished is persisted as it completes (cells, sweeps, the speed series, each
view's geometry), stamped with a run key: a hash of the configuration, the scene, the NeRF
checkpoints' and the fits' digests and the code. A killed run started again with the same
configuration skips what is done and ends with the same metrics. Every stage is timed
(``stages`` in metrics.json and the report).

A configuration of several scenes (``[matrix] scenes = [...]``, the ``shapes`` preset) runs
one matrix per scene (`run_scenes`): each scene as its own one-scene configuration
(`MatrixConfig.for_scene`) into ``OUT/<scene file stem>/``, resumable like any run; then
``OUT/metrics.csv`` holds every scene's rows with a first column ``scene`` and
``OUT/report.html`` is an index (`validation.outputs.report.index_html`), both written after
every scene has finished.
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from core.atomic import atomic_write_text
from core.scene import load_scene
from core.views import view_angles
from validation import cases as make_cases
from validation.backend import Backend, RealBackend
from validation.cases import materials, matrix_cameras
from validation.config import NERF_SOURCES, RECOVERED, MatrixConfig
from validation.executors import Spec, dask_client, run_cells, start_warm_up, wait_warm_up
from validation.regions import describe
from validation.sources import budget_nerfs, build_sources, is_cached, run_fits
from validation.store import JsonStore, key_hash

COLUMNS_FIRST = ("scene",)  # the rows of several scenes: the scene file's stem first


def run_key(cfg: MatrixConfig, scene_dict: dict, nerf_digests: dict[str, str],
            backend: Backend) -> str:
    return key_hash({"config": cfg.to_dict(), "scene": scene_dict, "nerf": nerf_digests,
                     "code": backend.source_digest(("core", "reference", "relight",
                                                    "validation"))})


def preflight(cfg: MatrixConfig, backend: Backend | None = None) -> None:
    """Refuse, before anything is written, what the run would fail on later: too few
    views far enough from the training views, a prior this relight does not have."""
    backend = backend or RealBackend(progress=False)
    make_cases.check(cfg, load_scene(cfg.scene_path()))  # variants, colours' objects, sweeps
    matrix_cameras(cfg, backend.training_views(cfg.training.views, cfg.training.seed))
    if any(p != "shapes" for p in cfg.priors) and isinstance(backend, RealBackend):
        import inspect

        import relight

        if "prior" not in inspect.signature(relight.relight).parameters:
            raise ValueError("matrix.priors: this relight snaps depth onto the shapes only; "
                             "use priors = [\"shapes\"]")


def run(cfg: MatrixConfig, out: str | Path, backend: Backend | None = None,
        progress: bool = True, log=print, workers: int = 0,
        scheduler: str | None = None) -> dict[str, Any]:
    """Run everything ``cfg`` asks for into ``out``; returns the results document.
    ``workers``/``scheduler``: run the cells on Dask (see `validation.executors`). The
    cluster is started first, and its workers import and load their compiled kernels
    (`validation.executors.start_warm_up`) while this process sets up the reference, the
    NeRFs and the cases; it is stopped after the sweeps, or on an error. The serial run
    compiles them in child processes while the NeRFs train (`start_warm_up`)."""
    stack = contextlib.ExitStack()
    try:
        return _run(stack, cfg, out, backend, progress, log, workers, scheduler)
    finally:
        stack.close()


def _run(stack: contextlib.ExitStack, cfg: MatrixConfig, out: str | Path,
         backend: Backend | None, progress: bool, log, workers: int,
         scheduler: str | None) -> dict[str, Any]:
    from validation.evaluate import mitsuba_series
    from validation.outputs import write_outputs
    from validation.outputs.gallery import picks

    backend = backend or RealBackend(progress=progress)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_run = time.perf_counter()
    stages: dict[str, float] = {}
    base = load_scene(cfg.scene_path())
    capture = make_cases.training_scene(cfg, base)  # what the NeRFs are trained on
    t0 = time.perf_counter()
    client = stack.enter_context(dask_client(workers, scheduler))
    if client is not None:
        # held until the cells are done (a future nobody holds may be cancelled)
        warming = start_warm_up(backend, cfg.methods, client)  # runs while we go on
        stages["cluster_start_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    ref = backend.reference(base)
    stages["reference_setup_s"] = time.perf_counter() - t0

    sources = [g for g in cfg.geometries if g in NERF_SOURCES]
    trained: dict[str, Any] = {}
    fitted: dict[str, Any] = {}
    if sources:  # each source trains and is fitted in a process of its own, concurrently
        t0 = time.perf_counter()
        warm = isinstance(backend, RealBackend) and not all(
            is_cached(cfg, capture, backend, s) for s in sources)
        children = (start_warm_up(backend, cfg.methods, None, cfg.largest_resolution())
                    if warm else [])
        trained, fitted, built = build_sources(cfg, capture, backend, sources, log)
        stages.update(built)
        if warm and (why := wait_warm_up(children)):
            log(f"relight warm-up failed ({why}); the matrix compiles the kernels itself")
        stages["nerf_cache_s"] = time.perf_counter() - t0  # the NeRFs and their fits

    fits, recovery, fit_stages = run_fits(cfg, capture, backend, trained, out, log, fitted)
    stages.update(fit_stages)

    t0 = time.perf_counter()
    train_views = backend.training_views(cfg.training.views, cfg.training.seed)
    cameras = matrix_cameras(cfg, train_views)
    views = [{"name": c.name, "angle_deg": a}
             for c, a in zip(cameras, view_angles(cameras, train_views), strict=True)]
    budgets = {}
    if cfg.sweeps.enabled and cfg.sweeps.nerf_budgets_s and "nerf" in sources:
        t1 = time.perf_counter()  # snapshots of the nerf source's run where it can give them
        budgets = budget_nerfs(cfg, capture, backend, trained.get("nerf"), log)
        stages["nerf_budgets_s"] = time.perf_counter() - t1
    made = make_cases.build(cfg, base, cameras, {s: f.scene for s, f in fits.items()},
                            bool(budgets))
    cells = made.matrix
    for src, n in made.invalid_recovered.items():
        recovery[src]["invalid_cells"] = n
    stages["cases_s"] = time.perf_counter() - t0 - stages.get("nerf_budgets_s", 0.0)
    key = run_key(cfg, base.to_dict(), {**{s: t.digest for s, t in
                                           {**trained, **budgets}.items()},
                                        **{f"fit:{s}": f.digest for s, f in fits.items()}},
                  backend)
    checkpoints = {s: str(t.checkpoint) for s, t in {**trained, **budgets}.items()}
    train_light = cfg.training.light or base.light.position
    spec = Spec(backend, base, checkpoints, str(out / "work" / "geometry"),
                str(out / "images" / "cells"), key, tuple(train_light),
                materials(base), threads=0)

    with stack:  # the cluster (if any), stopped at the end of the block
        if client is None:  # this process evaluates: reuse what it has loaded
            spec = replace(spec, models={s: backend.load_nerf(Path(p))
                                         for s, p in checkpoints.items()})
        else:
            n = len(client.scheduler_info(n_workers=-1)["workers"])
            log(f"running the cells on {n} Dask workers")
        t0 = time.perf_counter()
        docs = run_cells(cells, spec, out / "cells", client, progress, "matrix")
        stages["matrix_s"] = time.perf_counter() - t0
        if client is not None:  # seconds of work summed over the workers
            stages["workers_warm_up_s"] = sum(f.result()["seconds"] for f in warming
                                              if f.status == "finished")

        t0 = time.perf_counter()
        speed = (mitsuba_series(cfg, made.speed, backend, ref, JsonStore(out / "work", key))
                 if made.speed is not None else None)
        stages["speed_s"] = time.perf_counter() - t0

        sweeps = None
        if cfg.sweeps.enabled:
            t0 = time.perf_counter()
            sdocs = run_cells(made.sweeps, spec, out / "sweeps", client, progress, "sweeps")
            sweeps = {"rows": [r for d in sdocs for r in d["rows"]],
                      "invalid": made.invalid_lights, "seconds": time.perf_counter() - t0}
            stages["sweeps_s"] = sweeps["seconds"]

        # the report opens on the median and the worst cell (`validation.outputs.gallery`),
        # known only now: those the matrix kept no images of are evaluated again to keep
        # them, into a folder of their own (the matrix's documents stay the results);
        # grid_cells = 0 keeps no cell's images
        t0 = time.perf_counter()
        shown = picks(docs) or {}
        # (each alone: its colour relit directly, not from two relights for one image)
        again = [replace(c, grid=True, colour=None) for c in cells if not c.grid and c.name in
                 (shown.get("median"), shown.get("worst"))] if cfg.grid_cells else []
        if again:
            run_cells(again, spec, out / "report_cells", client, progress, "report images")
        first_screen = {**{k: v for k, v in shown.items() if k != "psnr"},
                        "images": [c.name for c in again]}
        stages["report_images_s"] = time.perf_counter() - t0

    stages["total_s"] = time.perf_counter() - t_run
    stages.update(_cell_stages(docs))
    results = {"config": cfg.to_dict(), "config_source": cfg.source, "run_key": key,
               "scene": base.to_dict(), "cells": docs, "views": views, "speed": speed,
               "sweeps": sweeps, "training": [t.summary() for t in trained.values()],
               "budget_nerfs": {name: t.summary() for name, t in budgets.items()},
               "stages": stages, "recovery": recovery,
               "executor": {"workers": workers, "scheduler": scheduler},
               "objects": describe(base), "skipped": make_cases.scene_variants(cfg, base)[1],
               "first_screen": first_screen}
    t0 = time.perf_counter()
    write_outputs(results, cfg, out)
    stages["outputs_s"] = time.perf_counter() - t0
    return results


def _cell_stages(docs: list[dict[str, Any]]) -> dict[str, float]:
    """Sums over the matrix cells of each stage (seconds of work, whichever process)."""
    out = {"cells_reference_s": 0.0, "cells_relight_s": 0.0, "cells_metrics_s": 0.0,
           "cells_visibility_s": 0.0, "cells_geometry_s": 0.0}
    seen = set()
    for d in docs:
        st = d.get("stages", {})
        for k, v in st.get("cpu_s", {}).items():
            out[f"cells_{k}_cpu_s"] = out.get(f"cells_{k}_cpu_s", 0.0) + v
        out["cells_reference_s"] += st.get("reference_s", 0.0)
        out["cells_relight_s"] += sum(st.get("relight_s", {}).values())
        out["cells_metrics_s"] += st.get("metrics_s", 0.0)
        out["cells_visibility_s"] += st.get("visibility_s", 0.0)
        for r in d["rows"]:
            k = (r["view"], r["geometry"].removeprefix(RECOVERED))  # its source's maps
            if k not in seen and r["geometry"] != "analytic":
                seen.add(k)
                out["cells_geometry_s"] += r["geometry_seconds"]
    return out


# -- several scenes ----------------------------------------------------------------------------
def scene_configs(cfg: MatrixConfig) -> list[tuple[str, MatrixConfig]]:
    """[(folder name, one-scene config)] in the order of ``scenes``."""
    return [(Path(s).stem, cfg.for_scene(s)) for s in cfg.scenes]


def run_scenes(cfg: MatrixConfig, out: Path, log=print, **kw: Any) -> dict[str, dict[str, Any]]:
    """Run every scene of ``cfg`` (keywords as `run`) into ``out/<stem>/``, then write
    ``out/metrics.csv`` (every scene's rows, column ``scene`` first) and the index
    ``out/report.html``; returns {folder name: results}."""
    from validation.evaluate import MATRIX_COLUMNS
    from validation.outputs.report import index_html
    from validation.outputs.tables import all_rows, csv_text

    done = {}
    for name, sub in scene_configs(cfg):
        t0 = time.perf_counter()
        log(f"scene {sub.scene} -> {out / name}")
        done[name] = run(sub, out / name, log=log, **kw)
        log(f"scene {name}: {time.perf_counter() - t0:.0f} s")
    rows = [{"scene": name, **r} for name, res in done.items() for r in all_rows(res)]
    atomic_write_text(out / "metrics.csv", csv_text(rows, (*COLUMNS_FIRST, *MATRIX_COLUMNS)))
    atomic_write_text(out / "report.html", index_html(done))
    return done
