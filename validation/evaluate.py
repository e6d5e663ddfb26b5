"""One cell -> its truth, every case's relit image and their measurements (matrix, sweeps
and Mitsuba's own speed series).

`Context` holds what a process needs to evaluate cells: the backend, the reference renderer,
the loaded NeRFs and the per-view `Geometry`. `evaluate(cell, ctx)` renders the truth once,
relights every case of the cell and measures it against that truth; the rows it returns are
long format for the matrix (one per component x region, `MATRIX_COLUMNS`) and one per
method for a sweep.

Timing columns (all seconds, for that image): ``seconds`` the relight call (for a colour
composed from its view and light's two relights, `validation.colour_basis`, one of those
calls: what relighting that image costs; the cell's ``relight_s`` stage is what it spent),
``reference_seconds`` the truth render, ``geometry_seconds`` the view's geometry (NeRF render
or oracle depth; once per view, shared by its lights), ``visibility_seconds`` the shadow
rays through the field for this light (``prior none``), ``metrics_seconds`` the measurement.

Geometry (`Geometry`): each view's maps at the sub-samples, computed once per (view, source)
and shared. Sources: ``oracle`` (Mitsuba's depth: a render k times larger), ``nerf`` and
``nerf+depth`` (the NeRF's depth, opacity, normal, labels and its own colour) and the
truth's geometry (Mitsuba depth and normals, for the geometry errors). Each is saved as one
npz under the run's work folder, built under a per-file lock (`validation.store.locked`), so
workers that need the same view build it once and the others read it; the last view's maps
stay in memory.

Geometry errors of a source against the truth, over the foreground (truth hit and source
opacity > 0.5): mean normal angle (degrees), mean |depth error| (world units) and mean
relative depth error.

Mitsuba's own speed against accuracy (`mitsuba_series`): the reference at 1, 4, 16, 64
samples per pixel. Each spp = s x s is the stratified, unjittered, box-filtered render at
supersample s of the first cell of view ``speed.view``, compared (composite, all pixels,
display values) with the same view rendered at ``speed.truth_spp`` (>= 256) samples a pixel:
its own converged truth. Where resolution^2 x truth_spp exceeds ``speed.max_samples``
(memory), the series and its truth are rendered at the largest halving of the matrix's
resolution that fits, and say so. Each is rendered twice; the second (warm: kernels
compiled) is timed."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core.cameras import Camera
from core.vectors import norm3
from validation.backend import Backend
from validation.cases import Case, Cell, materials
from validation.colour_basis import Basis, basis_scenes, carries
from validation.config import NERF_SOURCES, MatrixConfig, fitted_source
from validation.metrics import COMPONENTS, measure
from validation.regions import regions
from validation.store import JsonStore, load_npz, locked, save_npz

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
    # the last (view, light)'s colour bases (`validation.colour_basis`): {(case, view, k,
    # light): Basis}; its colours' cells compose their images from them
    bases: dict[tuple, Basis] = field(default_factory=dict)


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


def _relight(case: Case, cell: Cell, ctx: Context, geo: dict[str, np.ndarray] | None,
             cpu: dict[str, float]) -> tuple[dict[str, np.ndarray], float, float]:
    """(``case``'s relit image, the seconds of the relight call it stands for, the seconds it
    took here). A matrix cell's case whose method is linear in the albedo is composed from
    its view and light's `Basis` (two relights, made by the first of its colours to need
    it); any other is relit directly, and both seconds are that call's."""
    b = ctx.backend
    obj, albedo = cell.colour if cell.colour is not None else (None, None)
    if albedo is None or not b.albedo_linear(case.method) or \
            not carries(case.scene, obj, albedo):
        t0, c0 = time.perf_counter(), time.process_time()
        relit = b.relight(case.scene, cell.camera, cell.k, case.method, geo, case.prior)
        sec = time.perf_counter() - t0
        cpu["relight"] += time.process_time() - c0
        return relit, sec, sec
    cam = cell.camera
    view = (cam.name, cam.w, cam.h, cam.c2w.tobytes(), cell.k,
            tuple(float(x) for x in cell.scene.light.position))
    key = (case.method, case.geometry, case.prior, case.depth_noise, case.nerf_budget_s,
           obj, *view)
    t0, c0 = time.perf_counter(), time.process_time()
    basis = ctx.bases.get(key)
    if basis is None:
        if any(k[6:] != view for k in ctx.bases):
            ctx.bases.clear()  # another view or light
        zero, one = basis_scenes(case.scene, obj)
        z = b.relight(zero, cam, cell.k, case.method, geo, case.prior)
        t1 = time.perf_counter()
        o = b.relight(one, cam, cell.k, case.method, geo, case.prior)
        basis = ctx.bases[key] = Basis.of(z, o, time.perf_counter() - t1)
    relit = basis.compose(albedo)
    cpu["relight"] += time.process_time() - c0
    return relit, basis.seconds, time.perf_counter() - t0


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
        # case.scene: the cell's, or for recovered:* the fitted scene edited alike
        relit, sec, spent = _relight(case, cell, ctx, geo, cpu)
        tag = f"{case.method}/{case.geometry}/{case.prior}"
        stages["relight_s"][tag] = spent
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


# -- per-view geometry -----------------------------------------------------------------------
FOREGROUND_OPACITY = 0.5


def geometry_errors(truth_depth: np.ndarray, truth_normal: np.ndarray | None,
                    depth: np.ndarray, opacity: np.ndarray | None,
                    normal: np.ndarray | None) -> dict[str, float]:
    """{"normal_deg", "depth_abs", "depth_rel", "foreground"}; maps (H, W) and (H, W, 3)."""
    fg = truth_depth > 0
    if opacity is not None:
        fg &= opacity > FOREGROUND_OPACITY
    n = int(fg.sum())
    out = {"foreground": float(n) / fg.size, "normal_deg": math.nan,
           "depth_abs": math.nan, "depth_rel": math.nan}
    if n == 0:
        return out
    err = np.abs(depth[fg].astype(np.float64) - truth_depth[fg])
    out["depth_abs"] = float(err.mean())
    out["depth_rel"] = float((err / truth_depth[fg]).mean())
    if normal is not None and truth_normal is not None:
        a = normal[fg].astype(np.float64)
        b = truth_normal[fg].astype(np.float64)
        a /= np.maximum(norm3(a), 1e-12)[:, None]
        b /= np.maximum(norm3(b), 1e-12)[:, None]
        cos = np.clip((a * b).sum(-1), -1.0, 1.0)
        out["normal_deg"] = float(np.degrees(np.arccos(cos)).mean())
    return out


class Geometry:
    """``Geometry(backend, ref, models, folder, run_key).maps(camera, k, source)``.

    ``models``: {source: loaded NeRF} for ``nerf``, ``nerf+depth`` and ``budget=<s>``.
    """

    def __init__(self, backend: Backend, ref: Any, models: dict[str, Any], folder: Path,
                 run_key: str) -> None:
        self.backend, self.ref, self.models = backend, ref, models
        self.folder, self.run_key = Path(folder), run_key
        self._mem: dict[tuple, dict[str, np.ndarray]] = {}

    def _key(self, camera: Camera, k: int, source: str) -> tuple:
        return (camera.name, camera.w, camera.h, k, source)

    def maps(self, camera: Camera, k: int, source: str) -> dict[str, np.ndarray]:
        """The source's maps: ``depth`` (h*k, w*k) and, for a NeRF, ``opacity``, ``normal``
        (h*k, w*k, 3), ``labels`` if any, ``rgb`` (h, w, 3) pixels, ``seconds`` () and its
        geometry errors ``err_*`` (); ``truth``: ``depth`` and ``normal``."""
        key = self._key(camera, k, source)
        if key in self._mem:
            return self._mem[key]
        if self._mem and next(iter(self._mem))[:4] != key[:4]:
            self._mem.clear()  # another view: drop the last one's maps
        tag = source.replace("+", "_").replace("=", "")
        path = self.folder / f"{camera.name}_{camera.w}x{camera.h}_k{k}_{tag}.npz"
        maps = load_npz(path, self.run_key)
        if maps is None:
            with locked(self.folder / ".locks" / f".{path.stem}.lock"):
                maps = load_npz(path, self.run_key)
                if maps is None:
                    maps = self._compute(camera, k, source)
                    save_npz(path, self.run_key, **maps)
        self._mem[key] = maps
        return maps

    def _compute(self, camera: Camera, k: int, source: str) -> dict[str, np.ndarray]:
        t0, c0 = time.perf_counter(), time.process_time()
        if source == "truth":
            return {"depth": np.asarray(self.backend.oracle_depth(self.ref, camera, k),
                                        np.float32),
                    "normal": np.asarray(self.backend.oracle_normal(self.ref, camera, k),
                                         np.float32)}
        if source == "oracle":
            d = np.asarray(self.backend.oracle_depth(self.ref, camera, k), np.float32)
            return {"depth": d, "seconds": np.array(time.perf_counter() - t0),
                    "cpu_seconds": np.array(time.process_time() - c0)}
        out = self.backend.render_nerf(self.models[source], camera, k)
        sec, cpu = time.perf_counter() - t0, time.process_time() - c0
        maps = {n: np.asarray(out[n], np.float32) for n in ("depth", "median_depth", "opacity")
                if n in out}
        if "normal" in out:
            maps["normal"] = np.asarray(out["normal"], np.float32)
        if "labels" in out:
            maps["labels"] = np.asarray(out["labels"], np.uint8)
        # the NeRF's own colour at pixel centres, one ray a pixel (images, novel-view PSNR)
        maps["rgb"] = np.asarray(out["rgb"], np.float32)
        maps["seconds"] = np.array(sec)
        maps["cpu_seconds"] = np.array(cpu)
        truth = self.maps(camera, k, "truth")
        errs = geometry_errors(truth["depth"], truth["normal"], maps["depth"],
                               maps["opacity"], maps.get("normal"))
        maps.update({f"err_{n}": np.array(v) for n, v in errs.items()})
        return maps


def noisy(depth: np.ndarray, sigma: float) -> np.ndarray:
    """Depth plus N(0, sigma^2) (seeded, 1234) where something was hit, (H, W) float64;
    ``depth`` itself, unconverted, for sigma 0 (the backend converts a view's map once for
    all its cells, which a fresh float64 copy per case would defeat)."""
    if not sigma:
        return depth
    depth = np.asarray(depth, np.float64)
    rng = np.random.default_rng(1234)
    return np.where(depth > 0, np.maximum(depth + rng.normal(0.0, sigma, depth.shape), 1e-6),
                    0.0)


# -- Mitsuba's speed series -----------------------------------------------------------------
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
