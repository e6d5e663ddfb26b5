"""The matrix: lights x colours x views, every method x geometry, measured against Mitsuba.

One `ReferenceRenderer` serves every cell (``set_scene`` per light and colour, so its kernels
compile once). Each view's geometry -- the oracle depth (a Mitsuba render k times larger) and
the NeRF's depth, opacity and colour -- is computed once and reused for every light and
colour. A cell is one (light, colour, view): the reference render, the relit images of every
method x geometry and their measurements, saved as ``DIR/cells/<cell>.json`` once complete
(and the report's images for it before that), so a killed run skips finished cells.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from core.cameras import Camera, box_downsample, hemisphere_views
from core.scene import Scene
from validation.backend import Backend
from validation.config import MatrixConfig, NamedColour, NamedLight
from validation.metrics import COMPONENTS, measure
from validation.store import JsonStore, load_npz, save_npz

VIEW_SEED_OFFSET = 10_000  # matrix views never coincide with training views (seeded alike)


@dataclass(frozen=True)
class Cell:
    light: NamedLight
    colour: NamedColour
    view: Camera

    @property
    def name(self) -> str:
        return f"{self.light.name}__{self.colour.name}__{self.view.name}"

    def scene(self, base: Scene) -> Scene:
        return base.replace(light_position=self.light.position,
                            sphere_albedo=self.colour.albedo)


def matrix_cameras(cfg: MatrixConfig) -> list[Camera]:
    """The matrix's held-out views: (resolution x resolution) on the upper hemisphere."""
    mats = hemisphere_views(cfg.views, seed=VIEW_SEED_OFFSET + cfg.view_seed)
    return [Camera(m, cfg.resolution, cfg.resolution, name=f"v{i:03d}")
            for i, m in enumerate(mats)]


def matrix_cells(cfg: MatrixConfig, cameras: list[Camera]) -> list[Cell]:
    """View-major order (each view's geometry is loaded once)."""
    return [Cell(l, c, v) for v in cameras for l in cfg.lights for c in cfg.colours]


def grid_cells(cfg: MatrixConfig, cells: list[Cell]) -> set[str]:
    """Names of the cells whose images go into the report: spread over lights, colours, views."""
    L, C, V = len(cfg.lights), len(cfg.colours), cfg.views
    chosen = []
    for i in range(min(cfg.grid_cells, len(cells))):
        name = f"{cfg.lights[i % L].name}__{cfg.colours[(i // L) % C].name}__v{i % V:03d}"
        if name not in chosen:
            chosen.append(name)
    return set(chosen)


class ViewGeometry:
    """Per-view sub-sample geometry for the oracle and NeRF paths, cached under DIR/work."""

    def __init__(self, cfg: MatrixConfig, backend: Backend, ref: Any, model: Any,
                 folder: Path, run_key: str) -> None:
        self.cfg, self.backend, self.ref, self.model = cfg, backend, ref, model
        self.folder, self.run_key = folder, run_key
        self._view: str | None = None
        self._maps: dict[str, np.ndarray] = {}

    def get(self, camera: Camera) -> dict[str, np.ndarray]:
        """{"oracle_depth", "nerf_depth", "nerf_opacity": (h*k, w*k), "nerf_rgb": (h, w, 3),
        "oracle_s", "nerf_s": () seconds} for the geometries the matrix uses."""
        if camera.name == self._view:
            return self._maps
        path = self.folder / f"{camera.name}.npz"
        maps = load_npz(path, self.run_key)
        if maps is None:
            k = self.cfg.supersample
            maps = {}
            if "oracle" in self.cfg.geometries:
                t0 = time.perf_counter()
                maps["oracle_depth"] = np.asarray(
                    self.backend.oracle_depth(self.ref, camera, k), dtype=np.float32)
                maps["oracle_s"] = np.array(time.perf_counter() - t0)
            if "nerf" in self.cfg.geometries:
                t0 = time.perf_counter()
                out = self.backend.render_nerf(self.model, camera, k)
                maps["nerf_s"] = np.array(time.perf_counter() - t0)
                for n in ("depth", "opacity"):
                    maps[f"nerf_{n}"] = np.asarray(out[n], dtype=np.float32)
                # the NeRF's own colour, kept at pixel resolution (images, novel-view PSNR)
                maps["nerf_rgb"] = box_downsample(np.asarray(out["rgb"], np.float64),
                                                  k).astype(np.float32)
            save_npz(path, self.run_key, **maps)
        self._view, self._maps = camera.name, maps
        return maps


def geometry_input(geometry: str, maps: dict[str, np.ndarray]) -> dict[str, np.ndarray] | None:
    if geometry == "analytic":
        return None
    if geometry == "oracle":
        return {"depth": maps["oracle_depth"]}
    return {"depth": maps["nerf_depth"], "opacity": maps["nerf_opacity"]}


def run_cell(cell: Cell, cfg: MatrixConfig, base: Scene, backend: Backend, ref: Any,
             maps: dict[str, np.ndarray], save_images: Callable[..., None] | None
             ) -> dict[str, Any]:
    """Render, relight and measure one cell. Returns {"rows": [...], "stages": {...}}."""
    scene = cell.scene(base)
    k = cfg.supersample
    t0 = time.perf_counter()
    truth = backend.reference_render(ref, scene, cell.view, k)
    ref_s = time.perf_counter() - t0
    truth = {n: np.asarray(v) for n, v in truth.items()}
    rows: list[dict[str, Any]] = []
    relit_all: dict[tuple[str, str], dict[str, np.ndarray]] = {}
    stages = {"reference_s": ref_s, "relight_s": {}, "metrics_s": 0.0}
    truth_cache: dict = {}  # the truth's display values, shared by every method x geometry
    for method in cfg.methods:
        ood = bool(backend.domain_warnings(scene, method))
        for geometry in cfg.geometries:
            t0 = time.perf_counter()
            relit = backend.relight(scene, cell.view, k, method, geometry_input(geometry, maps))
            sec = time.perf_counter() - t0
            stages["relight_s"][f"{method}/{geometry}"] = sec
            t0 = time.perf_counter()
            meas = measure(truth, relit, truth["mask"], COMPONENTS, truth_cache)
            stages["metrics_s"] += time.perf_counter() - t0
            geo_s = float(maps.get(f"{geometry}_s", 0.0)) if geometry != "analytic" else 0.0
            for m in meas:
                rows.append({
                    "light": cell.light.name, "colour": cell.colour.name,
                    "view": cell.view.name, "method": method, "geometry": geometry,
                    "component": m.component, "region": m.region, "psnr": m.psnr,
                    "ssim": m.ssim, "seconds": sec, "max_abs_err": m.max_abs_err,
                    "mse": m.mse, "nonfinite": m.nonfinite, "out_of_domain": ood,
                    "reference_seconds": ref_s, "geometry_seconds": geo_s,
                })
            relit_all[(method, geometry)] = relit
    if save_images is not None:
        save_images(cell, truth, relit_all, maps)
    doc: dict[str, Any] = {"rows": rows, "stages": stages}
    train_light = cfg.training.light or base.light.position
    if ("nerf_rgb" in maps and tuple(cell.light.position) == tuple(train_light)
            and tuple(cell.colour.albedo) == tuple(base.sphere.albedo)):
        # the NeRF's own novel view, under the light and colour it was trained on
        m = {(x.component, x.region): x for x in measure(
            truth, {"composite": maps["nerf_rgb"]}, truth["mask"], ("composite",))}
        doc["nerf_view"] = {r: {"psnr": m[("composite", r)].psnr,
                                "ssim": m[("composite", r)].ssim,
                                "mse": m[("composite", r)].mse}
                            for r in ("all", "sphere", "plane")}
    return doc


def run_matrix_cells(cfg: MatrixConfig, base: Scene, backend: Backend, ref: Any, model: Any,
                     out: Path, run_key: str, save_images: Callable[..., None] | None = None,
                     progress: bool = True) -> list[dict[str, Any]]:
    """Every cell, skipping those already saved under ``out/cells``; returns their documents
    in matrix order."""
    from tqdm import tqdm

    cameras = matrix_cameras(cfg)
    cells = matrix_cells(cfg, cameras)
    store = JsonStore(out / "cells", run_key)
    geometry = ViewGeometry(cfg, backend, ref, model, out / "work" / "geometry", run_key)
    chosen = grid_cells(cfg, cells)
    docs = []
    bar = tqdm(cells, desc="matrix", unit="cell", disable=not progress, leave=False)
    for cell in bar:
        doc = store.load(cell.name)
        if doc is None:
            bar.set_postfix_str(cell.name)
            maps = geometry.get(cell.view) if cfg.geometries != ("analytic",) else {}
            doc = run_cell(cell, cfg, base, backend, ref, maps,
                           save_images if cell.name in chosen else None)
            doc["cell"] = cell.name
            doc["grid"] = cell.name in chosen
            store.save(cell.name, doc)
        docs.append(doc)
    bar.close()
    return docs
