"""Stability sweeps: where each method stays finite and accurate, and where it fails.

The sweeps' cells (`validation.cases.Cell`): one scene and camera each at small resolution,
relit by every method from analytic geometry -- or from the oracle depth plus Gaussian noise
for the depth-noise sweep, or from NeRFs of several training budgets. They are evaluated by
the matrix's own evaluator (`validation.evaluate`). Sweeps:

- ``light``: light elevation (about the sphere centre, from the zenith to below the sphere's
  top) x distance (from just outside the sphere to far away) x azimuth;
- ``shininess``, ``depth_noise``, ``camera_elevation`` (down to grazing), ``resolution``,
  ``nerf_budget`` (full preset only) and ``degenerate`` (`degenerate_cases`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from core.cameras import DEFAULT_RADIUS, Camera, look_at
from core.scene import Scene, SceneError
from validation.cases import Cell, sweep_cell
from validation.config import MatrixConfig

SWEEP_CAMERA = (30.0, -60.0)  # elevation, azimuth (degrees): sees the sphere and its shadow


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


def light_cases(cfg: MatrixConfig, base: Scene, start: int = 0) -> tuple[list[Cell], int]:
    """The elevation x distance x azimuth grid; returns (valid cells, count of invalid ones:
    light inside the sphere or not above the plane). Cells are numbered from ``start``."""
    s = cfg.sweeps
    cam = sweep_camera(s.resolution)
    cells, invalid = [], 0
    for az in s.azimuth_deg:
        for el in s.elevation_deg:
            for d in s.distance:
                d_abs = d * base.sphere.radius  # distances are in sphere radii
                try:
                    scene = base.replace(light_position=light_position(base, el, d_abs, az))
                except SceneError:
                    invalid += 1
                    continue
                cells.append(sweep_cell(start + len(cells), "light",
                                        f"el={el:g} d={d:g}r az={az:g}",
                                        {"elevation_deg": el, "distance_r": d,
                                         "azimuth_deg": az}, scene, cam, s.supersample,
                                        cfg.methods))
    return cells, invalid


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


def other_cases(cfg: MatrixConfig, base: Scene, start: int = 0) -> Iterator[Cell]:
    """Shininess, depth noise, camera elevation, resolution and degenerate cells."""
    s = cfg.sweeps
    cam = sweep_camera(s.resolution)
    k, ms = s.supersample, cfg.methods
    i = start
    for n in s.shininess:
        yield sweep_cell(i, "shininess", f"N={n:g}", {"shininess": n},
                         base.replace(sphere_shininess=n), cam, k, ms)
        i += 1
    for sigma in s.depth_noise:
        yield sweep_cell(i, "depth_noise", f"sigma={sigma:g}", {"depth_noise": sigma}, base,
                         cam, k, ms, geometry="oracle", depth_noise=sigma)
        i += 1
    for el in s.camera_elevation_deg:
        yield sweep_cell(i, "camera_elevation", f"cam_el={el:g}",
                         {"camera_elevation_deg": el}, base,
                         sweep_camera(s.resolution, el, SWEEP_CAMERA[1], f"el{el:g}"), k, ms)
        i += 1
    for res in s.resolutions:
        yield sweep_cell(i, "resolution", f"res={int(res)}", {"resolution": res}, base,
                         sweep_camera(int(res), name=f"res{int(res)}"), k, ms)
        i += 1
    for j, (name, scene, camera) in enumerate(degenerate_cases(base, s.resolution)):
        yield sweep_cell(i, "degenerate", name, {"index": float(j)}, scene, camera, k, ms)
        i += 1


def budget_cases(cfg: MatrixConfig, base: Scene, start: int = 0) -> list[Cell]:
    """One cell per NeRF training budget, under the training light (geometry ``nerf``)."""
    s = cfg.sweeps
    scene = base if cfg.training.light is None else base.replace(
        light_position=cfg.training.light)
    return [sweep_cell(start + i, "nerf_budget", f"budget={b:g}s", {"nerf_budget_s": b},
                       scene, sweep_camera(s.resolution), s.supersample, cfg.methods,
                       geometry="nerf", nerf_budget_s=b)
            for i, b in enumerate(s.nerf_budgets_s)]


def sweep_cells(cfg: MatrixConfig, base: Scene, with_budgets: bool) -> tuple[list[Cell], int]:
    """Every sweep cell (numbered in order) and the count of invalid light positions."""
    cells, invalid = light_cases(cfg, base)
    cells += list(other_cases(cfg, base, len(cells)))
    if with_budgets:
        cells += budget_cases(cfg, base, len(cells))
    return cells, invalid
