"""Stability sweeps: where each method stays finite and accurate, and where it fails.

Every case is one scene and camera at small resolution, rendered by the reference (the
truth; ``set_scene`` per case, so the light grid needs no recompilation) and relit by every
method from analytic geometry -- or from the oracle depth plus Gaussian noise for the
depth-noise sweep, or from NeRFs of several training budgets. Each (case, method) gives PSNR
per component, the count of non-finite pixels and whether the method flagged the scene as
outside its domain. Sweeps:

- ``light``: light elevation (about the sphere centre, from the zenith to below the sphere's
  top) x distance (from just outside the sphere to far away) x azimuth;
- ``shininess``, ``depth_noise``, ``camera_elevation`` (down to grazing), ``resolution``,
  ``nerf_budget`` (full preset only) and ``degenerate`` (`degenerate_cases`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.cameras import DEFAULT_RADIUS, Camera, look_at
from core.scene import Scene, SceneError
from validation.backend import Backend
from validation.config import MatrixConfig
from validation.metrics import COMPONENTS, measure
from validation.store import JsonStore

SWEEP_CAMERA = (30.0, -60.0)  # elevation, azimuth (degrees): sees the sphere and its shadow


@dataclass(frozen=True)
class SweepCase:
    sweep: str
    label: str
    params: dict[str, float]
    scene: Scene
    camera: Camera
    k: int
    depth_noise: float | None = None  # not None: oracle depth plus N(0, sigma^2)
    nerf_budget_s: float | None = None  # not None: geometry from a NeRF of that budget
    extra: dict[str, Any] = field(default_factory=dict)


def orbit(elevation_deg: float, azimuth_deg: float, radius: float = DEFAULT_RADIUS,
          target=(0.0, 0.0, 0.0)) -> np.ndarray:
    """(4, 4) camera-to-world on a sphere of ``radius`` about ``target``, looking at it."""
    el, az = math.radians(elevation_deg), math.radians(azimuth_deg)
    eye = np.asarray(target) + radius * np.array(
        [math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    return look_at(eye, target)


def sweep_camera(res: int, elevation_deg: float = SWEEP_CAMERA[0],
                 azimuth_deg: float = SWEEP_CAMERA[1], name: str = "sweep") -> Camera:
    return Camera(orbit(elevation_deg, azimuth_deg), res, res, name=name)


def light_position(scene: Scene, elevation_deg: float, distance: float, azimuth_deg: float
                   ) -> tuple[float, float, float]:
    """Light at ``distance`` from the sphere centre, at that elevation and azimuth."""
    c = scene.sphere.center
    el, az = math.radians(elevation_deg), math.radians(azimuth_deg)
    return (c[0] + distance * math.cos(el) * math.cos(az),
            c[1] + distance * math.cos(el) * math.sin(az),
            c[2] + distance * math.sin(el))


def light_cases(cfg: MatrixConfig, base: Scene) -> tuple[list[SweepCase], int]:
    """The elevation x distance x azimuth grid; returns (valid cases, count of invalid ones:
    light inside the sphere or not above the plane)."""
    s = cfg.sweeps
    cam = sweep_camera(s.resolution)
    cases, invalid = [], 0
    for az in s.azimuth_deg:
        for el in s.elevation_deg:
            for d in s.distance:
                d_abs = d * base.sphere.radius  # distances are in sphere radii
                try:
                    scene = base.replace(light_position=light_position(base, el, d_abs, az))
                except SceneError:
                    invalid += 1
                    continue
                cases.append(SweepCase("light", f"el={el:g} d={d:g}r az={az:g}",
                                       {"elevation_deg": el, "distance_r": d,
                                        "azimuth_deg": az}, scene, cam, s.supersample))
    return cases, invalid


def degenerate_cases(base: Scene, res: int = 32) -> list[tuple[str, Scene, Camera]]:
    """Degenerate but valid scenes every method must shade to finite images."""
    c, r = base.sphere.center, base.sphere.radius
    top = c[2] + r
    cam = sweep_camera(res)
    cases = [
        ("light straight above the centre", base.replace(light_position=(c[0], c[1], 5.0)),
         cam),
        ("light at the height of the sphere's top",
         base.replace(light_position=(c[0] + 2.0, c[1], top)), cam),
        ("light below the sphere's top", base.replace(light_position=(c[0] + 2.0, c[1],
                                                                      0.5 * top)), cam),
        ("light very far", base.replace(light_position=(1e4, 2e4, 3e4),
                                        light_intensity=(8e8, 8e8, 8e8)), cam),
        ("light just outside the sphere",
         base.replace(light_position=(c[0], c[1] + r * (1 + 1e-6), c[2])), cam),
        ("light just above the sphere's top",
         base.replace(light_position=(c[0], c[1], top + 1e-6)), cam),
        ("tiny sphere", base.replace(sphere_center=(0.0, 0.0, 1e-3), sphere_radius=1e-3),
         cam),
        ("huge Phong exponent", base.replace(sphere_shininess=1e6), cam),
        ("Phong exponent 1", base.replace(sphere_shininess=1.0), cam),
        ("camera looking straight down", base, sweep_camera(res, 90.0, 0.0, "down")),
        ("camera at a grazing angle", base, sweep_camera(res, 0.5, 30.0, "grazing")),
        ("camera level with the plane", base, sweep_camera(res, 0.0, 30.0, "level")),
    ]
    return cases


def other_cases(cfg: MatrixConfig, base: Scene) -> Iterator[SweepCase]:
    s = cfg.sweeps
    cam = sweep_camera(s.resolution)
    for n in s.shininess:
        yield SweepCase("shininess", f"N={n:g}", {"shininess": n},
                        base.replace(sphere_shininess=n), cam, s.supersample)
    for sigma in s.depth_noise:
        yield SweepCase("depth_noise", f"sigma={sigma:g}", {"depth_noise": sigma}, base, cam,
                        s.supersample, depth_noise=sigma)
    for el in s.camera_elevation_deg:
        yield SweepCase("camera_elevation", f"cam_el={el:g}", {"camera_elevation_deg": el},
                        base, sweep_camera(s.resolution, el, SWEEP_CAMERA[1], f"el{el:g}"),
                        s.supersample)
    for res in s.resolutions:
        yield SweepCase("resolution", f"res={int(res)}", {"resolution": res}, base,
                        sweep_camera(int(res)), s.supersample)
    for i, (name, scene, camera) in enumerate(degenerate_cases(base, s.resolution)):
        yield SweepCase("degenerate", name, {"index": float(i)}, scene, camera, s.supersample)


def evaluate(case: SweepCase, backend: Backend, ref: Any, methods: tuple[str, ...],
             geometry: dict[str, np.ndarray] | None = None) -> list[dict[str, Any]]:
    """One row per method for ``case`` (truth: the reference at the case's supersample)."""
    truth = backend.reference_render(ref, case.scene, case.camera, case.k)
    truth = {n: np.asarray(v) for n, v in truth.items()}
    rows = []
    truth_cache: dict = {}
    for method in methods:
        warns = backend.domain_warnings(case.scene, method)
        t0 = time.perf_counter()
        relit = backend.relight(case.scene, case.camera, case.k, method, geometry)
        sec = time.perf_counter() - t0
        meas = {(m.component, m.region): m
                for m in measure(truth, relit, truth["mask"], cache=truth_cache)}
        row: dict[str, Any] = {"sweep": case.sweep, "label": case.label, **case.params,
                               "method": method, "seconds": sec}
        for comp in COMPONENTS:
            row[f"psnr_{comp}"] = meas[(comp, "all")].psnr
        row["psnr_composite_sphere"] = meas[("composite", "sphere")].psnr
        row["psnr_composite_plane"] = meas[("composite", "plane")].psnr
        row["ssim_composite"] = meas[("composite", "all")].ssim
        row["max_abs_err_composite"] = meas[("composite", "all")].max_abs_err
        row["nonfinite"] = sum(int(np.sum(~np.isfinite(np.asarray(relit[c], float))))
                               for c in COMPONENTS)
        row["out_of_domain"] = bool(warns)
        row["warnings"] = "; ".join(warns)
        rows.append(row)
    return rows


def _noisy_depth(backend: Backend, ref: Any, case: SweepCase, cache: dict) -> dict:
    key = (case.camera.name, case.camera.w, case.k)
    if key not in cache:
        cache[key] = np.asarray(backend.oracle_depth(ref, case.camera, case.k), np.float64)
    depth = cache[key]
    rng = np.random.default_rng(1234)
    noise = rng.normal(0.0, case.depth_noise, depth.shape) if case.depth_noise else 0.0
    return {"depth": np.where(depth > 0, np.maximum(depth + noise, 1e-6), 0.0)}


def run_sweeps(cfg: MatrixConfig, base: Scene, backend: Backend, ref: Any,
               store: JsonStore, nerf_for_budget=None, progress: bool = True
               ) -> dict[str, Any]:
    """All sweeps of ``cfg.sweeps`` -> {"rows": [...], "invalid": n, "seconds": s}.

    Each group (the light grid per azimuth, then every other sweep) is saved in ``store``
    once complete and skipped on restart. ``nerf_for_budget(b)`` -> (model, digest) trains
    or loads a NeRF for the budget sweep.
    """
    from tqdm import tqdm

    t_start = time.perf_counter()
    lights, invalid = light_cases(cfg, base)
    groups: dict[str, list[SweepCase]] = {}
    for c in lights:
        groups.setdefault(f"light_az{c.params['azimuth_deg']:g}", []).append(c)
    for c in other_cases(cfg, base):
        groups.setdefault(c.sweep, []).append(c)
    rows: list[dict[str, Any]] = []
    depth_cache: dict = {}
    total = sum(len(v) for v in groups.values()) + len(cfg.sweeps.nerf_budgets_s)
    bar = tqdm(total=total, desc="sweeps", unit="case", disable=not progress, leave=False)
    for name, cases in groups.items():
        doc = store.load(name)
        if doc is None:
            group_rows = []
            for case in cases:
                geo = (_noisy_depth(backend, ref, case, depth_cache)
                       if case.depth_noise is not None else None)
                group_rows += evaluate(case, backend, ref, cfg.methods, geo)
                bar.update(1)
            doc = {"rows": group_rows}
            store.save(name, doc)
        else:
            bar.update(len(cases))
        rows += doc["rows"]
    if cfg.sweeps.nerf_budgets_s and nerf_for_budget is not None:
        rows += _budget_sweep(cfg, base, backend, ref, store, nerf_for_budget, bar)
    bar.close()
    return {"rows": rows, "invalid": invalid, "seconds": time.perf_counter() - t_start}


def _budget_sweep(cfg, base, backend, ref, store, nerf_for_budget, bar) -> list[dict]:
    s = cfg.sweeps
    cam = sweep_camera(s.resolution)
    scene = base if cfg.training.light is None else base.replace(
        light_position=cfg.training.light)
    rows = []
    for b in s.nerf_budgets_s:
        name = f"nerf_budget_{b:g}"
        doc = store.load(name)
        if doc is None:
            model = nerf_for_budget(b)
            maps = backend.render_nerf(model, cam, s.supersample)
            case = SweepCase("nerf_budget", f"budget={b:g}s", {"nerf_budget_s": b}, scene,
                             cam, s.supersample, nerf_budget_s=b)
            doc = {"rows": evaluate(case, backend, ref, cfg.methods,
                                    {"depth": maps["depth"], "opacity": maps["opacity"]})}
            store.save(name, doc)
        rows += doc["rows"]
        bar.update(1)
    return rows
