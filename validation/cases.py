"""Every case of the run, built once: scene, camera, supersample k, geometry, prior, method.

A `Case` is one relit image to measure. A `Cell` is the cases that share one truth (the same
scene, camera and k): the truth is rendered once per cell for all of them. The light and the
colour (of the first sphere, or of the colour's ``object``) are applied to the base scene
here and nowhere else (`Cell.scene`).

Matrix cells are (light, colour, view), view-major (a view's geometry is loaded once); each
holds every method x geometry x prior the configuration asks for and the scene takes
(`validation.scope`). Sweep cells are one swept scene or camera each (`sweep_cells`, see
`validation.sweeps` for the grids).

The matrix's views are drawn on the upper hemisphere (seeded) and kept only if they are at
least ``min_view_angle_deg`` from every view of the NeRF's dataset (`matrix_cameras`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from core.cameras import Camera
from core.scene import Scene
from core.views import held_out_views
from validation.config import MatrixConfig
from validation.scope import scene_variants


@dataclass(frozen=True)
class Case:
    """One relit image: ``method`` from ``geometry`` under ``prior`` (sub-samples k x k)."""

    scene: Scene  # what the relight is given (the cell's; recovered:*: the fitted scene)
    camera: Camera
    k: int
    geometry: str  # analytic | oracle | nerf | nerf+depth | recovered:<source>
    prior: str  # shapes | centre | none (analytic geometry: shapes)
    method: str  # exact | approx | stylized
    depth_noise: float = 0.0  # oracle depth plus N(0, sigma^2) (the depth-noise sweep)
    nerf_budget_s: float | None = None  # geometry from a NeRF of this budget (budget sweep)


@dataclass(frozen=True)
class Cell:
    """The cases that share one truth. ``labels``: what the rows carry (light, colour, view
    names for the matrix; sweep, label and the swept parameters for a sweep)."""

    name: str
    kind: str  # "matrix" or the sweep's name
    scene: Scene
    camera: Camera
    k: int
    cases: tuple[Case, ...]
    labels: dict[str, Any] = field(default_factory=dict)
    grid: bool = False  # its images go into the report


def matrix_cameras(cfg: MatrixConfig, training: list[np.ndarray] | None = None
                   ) -> list[Camera]:
    """The matrix's held-out views (resolution x resolution, ``v000``...): the first
    ``views`` of a seeded stream at least ``min_view_angle_deg`` from every ``training``
    c2w (`core.views.held_out_views`)."""
    return held_out_views(cfg.views, cfg.resolution, training or [], cfg.min_view_angle_deg,
                          cfg.view_seed, field="matrix.views")


def grid_names(cfg: MatrixConfig) -> set[str]:
    """Names of the cells whose images go into the report: spread over lights, colours,
    views."""
    L, C, V = len(cfg.lights), len(cfg.colours), cfg.views
    return {f"{cfg.lights[i % L].name}__{cfg.colours[(i // L) % C].name}__v{i % V:03d}"
            for i in range(min(cfg.grid_cells, L * C * V))}


def matrix_cells(cfg: MatrixConfig, base: Scene, cameras: list[Camera]) -> list[Cell]:
    """Every (light, colour, view), view-major, each with every variant the scene takes
    (`validation.scope`); a colour recolours its ``object`` (`core.conditions.recolour`)."""
    from core.conditions import recolour

    chosen = grid_names(cfg)
    cells = []
    k = cfg.supersample
    kept = scene_variants(cfg, base)[0]
    for v in cameras:
        for light in cfg.lights:
            for colour in cfg.colours:
                scene = recolour(base.replace(light_position=light.position),
                                 colour.object, colour.albedo)
                name = f"{light.name}__{colour.name}__{v.name}"
                cases = tuple(Case(scene, v, k, g, p, m) for m, g, p in kept)
                cells.append(Cell(name, "matrix", scene, v, k, cases,
                                  {"light": light.name, "colour": colour.name,
                                   "view": v.name}, grid=name in chosen))
    return cells


def sweep_cell(index: int, sweep: str, label: str, params: dict[str, float], scene: Scene,
               camera: Camera, k: int, methods: tuple[str, ...], *, geometry: str = "analytic",
               depth_noise: float = 0.0, nerf_budget_s: float | None = None) -> Cell:
    """One sweep case as a cell: every method from one geometry, prior ``shapes``."""
    cases = tuple(Case(scene, camera, k, geometry, "shapes", m, depth_noise, nerf_budget_s)
                  for m in methods)
    return Cell(f"sweep_{index:04d}", sweep, scene, camera, k, cases,
                {"sweep": sweep, "label": label, **params})
