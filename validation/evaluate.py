"""One cell -> its truth, every case's relit image and their measurements (matrix and sweeps).

`Context` holds what a process needs to evaluate cells: the backend, the reference renderer,
the loaded NeRFs and the per-view `Geometry`. `evaluate(cell, ctx)` renders the truth once,
relights every case of the cell and measures it against that truth; the rows it returns are
long format for the matrix (one per component x region, `MATRIX_COLUMNS`) and one per
method for a sweep.

Timing columns (all seconds, for that image): ``seconds`` the relight call,
``reference_seconds`` the truth render, ``geometry_seconds`` the view's geometry (NeRF render
or oracle depth; once per view, shared by its lights), ``visibility_seconds`` the shadow
rays through the field for this light (``prior none``), ``metrics_seconds`` the measurement.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from validation.backend import Backend
from validation.cases import Case, Cell
from validation.config import NERF_SOURCES, fitted_source
from validation.geometry import Geometry, noisy
from validation.metrics import COMPONENTS, measure
from validation.objects import materials, regions

TIMING_COLUMNS = ("seconds", "reference_seconds", "geometry_seconds", "visibility_seconds",
                  "metrics_seconds")
MATRIX_COLUMNS = ("light", "colour", "view", "method", "geometry", "prior", "component",
                  "region", "psnr", "ssim", "seconds", "max_abs_err", "mse", "nonfinite",
                  "out_of_domain", "reference_seconds", "geometry_seconds",
                  "visibility_seconds", "metrics_seconds")


@dataclass
class Context:
    backend: Backend
    ref: Any
    geometry: Geometry
    train_light: tuple[float, float, float]
    train_albedo: tuple[tuple[float, float, float], ...]  # every object's, in id order
    # the shadow rays of the last (view, light): {(source, view, k, light): (transmittance,
    # seconds)}; the cells of one view and light (its colours) share them
    visibility: dict[tuple, tuple[np.ndarray | None, float]] = field(default_factory=dict)


def _visibility(case: Case, cell: Cell, ctx: Context, geo: dict[str, np.ndarray],
                cpu: dict[str, float]) -> tuple[np.ndarray | None, float, bool]:
    """(transmittance (h*k, w*k) or None, seconds it took, computed now) of ``case``'s
    source towards ``cell``'s light. It depends on the source's geometry of the view and
    the light position only (not the colour), so it is computed once per (view, light,
    source) and kept while the cells of that view and light run."""
    cam = cell.camera
    view = (cam.name, cam.w, cam.h, cam.c2w.tobytes(), cell.k,
            tuple(float(x) for x in cell.scene.light.position))
    key = (_source(case), *view)
    got = ctx.visibility.get(key)
    if got is not None:
        return got[0], got[1], False
    if any(k[1:] != view for k in ctx.visibility):
        ctx.visibility.clear()  # another view or light
    t0, c0 = time.perf_counter(), time.process_time()
    vis = ctx.backend.visibility(ctx.geometry.models[key[0]], cell.scene, geo, cam, cell.k)
    sec = time.perf_counter() - t0
    cpu["visibility"] += time.process_time() - c0
    ctx.visibility[key] = (vis, sec)
    return vis, sec, True


def _source(case: Case) -> str:
    """The geometry maps ``case`` reads: ``recovered:<source>`` reads <source>'s."""
    return f"budget={case.nerf_budget_s:g}" if case.nerf_budget_s is not None else \
        fitted_source(case.geometry) or case.geometry


def geometry_input(case: Case, ctx: Context) -> tuple[dict[str, np.ndarray] | None, float]:
    """The relight call's geometry for ``case`` and the view's geometry seconds."""
    if case.geometry == "analytic" or (fitted_source(case.geometry) and
                                       case.prior == "shapes"):
        return None, 0.0  # the scene's own shapes (the recovered ones for recovered:*)
    maps = ctx.geometry.maps(case.camera, case.k, _source(case))
    sec = float(maps["seconds"])
    if case.geometry == "oracle":
        return {"depth": noisy(maps["depth"], case.depth_noise)}, sec
    # prior shapes decides from the median depth which shape was hit (nerf.render), as
    # relight.geometry.Nerf.maps does; a backend whose maps have no median (the tests' stand-in
    # backends) gives its depth
    depth = maps["median_depth" if case.prior == "shapes" and "median_depth" in maps else
                 "depth"]
    geo = {"depth": depth, "opacity": maps["opacity"]}
    for n in ("normal", "labels"):
        if n in maps:
            geo[n] = maps[n]
    return geo, sec


def evaluate(cell: Cell, ctx: Context,
             save_images: Callable[..., None] | None = None) -> dict[str, Any]:
    """{"rows": [...], "stages": {...}, "geometry_errors": {source: {...}}, "nerf_view":
    {source: {region: {...}}}} for one cell."""
    b = ctx.backend
    t0, c0 = time.perf_counter(), time.process_time()
    truth = {n: np.asarray(v) for n, v in
             b.reference_render(ctx.ref, cell.scene, cell.camera, cell.k).items()}
    ref_s = time.perf_counter() - t0
    # CPU seconds of this process (all its threads) per stage: what a loaded machine
    # changes least, for the cost model
    cpu = {"reference": time.process_time() - c0, "relight": 0.0, "metrics": 0.0,
           "visibility": 0.0}
    stages: dict[str, Any] = {"reference_s": ref_s, "relight_s": {}, "metrics_s": 0.0,
                              "visibility_s": 0.0, "cpu_s": cpu}
    # all, sphere, plane, and on a scene of more objects object_<id> per object, contact, hole
    cache: dict = {"regions": regions(cell.scene, truth["mask"], cell.camera,
                                      truth.get("depth"))}
    ood = {m: bool(b.domain_warnings(cell.scene, m)) for m in {c.method for c in cell.cases}}
    warns = {m: "; ".join(b.domain_warnings(cell.scene, m)) for m in ood}
    rows, relit_all, geo_err = [], {}, {}
    # the relit images are kept only where they are saved: 17 cases of 800x800 at float64
    # are 1.1 GB, and memory kept is memory the next case must fault in anew (51 ms a case)
    keep = cell.kind == "matrix" and save_images is not None and cell.grid
    for case in cell.cases:
        geo, geo_s = geometry_input(case, ctx)
        vis_s = 0.0
        if case.prior == "none" and geo is not None:
            vis, vis_s, fresh = _visibility(case, cell, ctx, geo, cpu)
            if vis is not None:
                geo = {**geo, "visibility": vis}
            if fresh:
                stages["visibility_s"] += vis_s
        t0, c0 = time.perf_counter(), time.process_time()
        # case.scene: the cell's, or for recovered:* the fitted scene edited alike
        relit = b.relight(case.scene, cell.camera, cell.k, case.method, geo, case.prior)
        sec = time.perf_counter() - t0
        cpu["relight"] += time.process_time() - c0
        tag = f"{case.method}/{case.geometry}/{case.prior}"
        stages["relight_s"][tag] = sec
        t0, c0 = time.perf_counter(), time.process_time()
        meas = measure(truth, relit, truth["mask"], COMPONENTS, cache)
        m_s = time.perf_counter() - t0
        cpu["metrics"] += time.process_time() - c0
        stages["metrics_s"] += m_s
        timing = {"seconds": sec, "reference_seconds": ref_s, "geometry_seconds": geo_s,
                  "visibility_seconds": vis_s, "metrics_seconds": m_s}
        if cell.kind == "matrix":
            rows += [{**cell.labels, "method": case.method, "geometry": case.geometry,
                      "prior": case.prior, "component": m.component, "region": m.region,
                      "psnr": m.psnr, "ssim": m.ssim, "max_abs_err": m.max_abs_err,
                      "mse": m.mse, "nonfinite": m.nonfinite,
                      "out_of_domain": ood[case.method], **timing} for m in meas]
        else:
            rows.append(_sweep_row(cell, case, meas, relit, ood[case.method],
                                   warns[case.method], timing))
        if keep:
            relit_all[(case.method, case.geometry, case.prior)] = relit
        del relit
        if case.geometry in NERF_SOURCES and case.geometry not in geo_err:
            maps = ctx.geometry.maps(case.camera, case.k, case.geometry)
            geo_err[case.geometry] = {n[4:]: float(v) for n, v in maps.items()
                                      if n.startswith("err_")}
    doc: dict[str, Any] = {"rows": rows, "stages": stages}
    if cell.kind == "matrix":
        doc["geometry_errors"] = geo_err
        doc["nerf_view"] = _nerf_view(cell, ctx, truth)
        if keep:
            nerf_rgb = {s: ctx.geometry.maps(cell.camera, cell.k, s)["rgb"]
                        for s in geo_err}
            save_images(cell, truth, relit_all, nerf_rgb)
    return doc


def _nerf_view(cell: Cell, ctx: Context, truth: dict[str, np.ndarray]) -> dict[str, Any]:
    """The NeRF's own novel view, under the light and colour it was trained on."""
    if (tuple(cell.scene.light.position) != tuple(ctx.train_light)
            or materials(cell.scene) != tuple(map(tuple, ctx.train_albedo))):
        return {}
    out = {}
    for src in sorted({c.geometry for c in cell.cases} & set(NERF_SOURCES)):
        rgb = ctx.geometry.maps(cell.camera, cell.k, src)["rgb"]
        m = {(x.component, x.region): x for x in measure(
            truth, {"composite": rgb}, truth["mask"], ("composite",))}
        out[src] = {r: {"psnr": m[("composite", r)].psnr, "ssim": m[("composite", r)].ssim,
                        "mse": m[("composite", r)].mse} for r in ("all", "sphere", "plane")}
    return out


def _sweep_row(cell: Cell, case: Case, meas, relit, ood: bool, warns: str,
               timing: dict[str, float]) -> dict[str, Any]:
    m = {(x.component, x.region): x for x in meas}
    row: dict[str, Any] = {**cell.labels, "method": case.method, "geometry": case.geometry,
                           "prior": case.prior, "seconds": timing["seconds"]}
    for comp in COMPONENTS:
        row[f"psnr_{comp}"] = m[(comp, "all")].psnr
    row["psnr_composite_sphere"] = m[("composite", "sphere")].psnr
    row["psnr_composite_plane"] = m[("composite", "plane")].psnr
    row["ssim_composite"] = m[("composite", "all")].ssim
    row["max_abs_err_composite"] = m[("composite", "all")].max_abs_err
    row["nonfinite"] = sum(int(np.sum(~np.isfinite(np.asarray(relit[c], float))))
                           for c in COMPONENTS)
    row["out_of_domain"] = ood
    row["warnings"] = warns
    return row
