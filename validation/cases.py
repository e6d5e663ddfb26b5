"""Every case of the run, built here and only here: scene, camera, supersample k, geometry,
prior, method. This is the one module that edits a scene for a case (its light, its colours,
a swept parameter, a fitted scene's edit).

A `Case` is one relit image to measure. A `Cell` is the cases that share one truth (the same
scene, camera and k): the truth is rendered once per cell for all of them. `build` makes
every cell of a run (`Cases`):

- the matrix: (light, colour, view), view-major (a view's geometry is loaded once); each cell
  holds every method x geometry x prior the configuration asks for and the scene takes
  (`scene_variants`), and per fitted NeRF source two ``recovered:<source>`` cases (the
  recovered scene relit: what a user with only the capture gets);
- the stability sweeps: one swept scene or camera each (`sweep_cells`);
- the speed series' cell: the first cell of view ``speed.view``.

What a scene takes: one sphere on the plane takes every variant. Other scenes (more spheres,
meshes) take what `relight` defines for them (DESIGN.md "Methods"): ``exact`` with analytic
geometry, and ``exact`` with prior ``none`` from a NeRF. The rest is left out with the reason
the report states (`why_not`): ``approx`` and ``stylized`` are the one sphere's (view cone,
terminator plane, shadow ellipse); priors ``shapes`` and ``centre`` take the scene file's
single sphere. The stability sweeps move the light about the sphere and snap noisy depth onto
it: a run refuses them on other scenes (`check`). The rule is written here from the contract,
not by calling `relight` (reading a config imports no renderer);
``tests/test_shapes_preset.py`` checks that it agrees with `relight`'s own refusals.

The matrix's views are drawn on the upper hemisphere (seeded) and kept only if they are at
least ``min_view_angle_deg`` from every view of the NeRF's dataset (`matrix_cameras`).

Sweeps: ``light`` (elevation about the sphere centre from the zenith to below the sphere's
top, x distance from just outside the sphere to far away, x azimuth), ``shininess``,
``depth_noise`` (the oracle depth plus Gaussian noise), ``camera_elevation`` (down to
grazing), ``resolution``, ``nerf_budget`` (NeRFs of several training budgets, full preset
only) and ``degenerate`` (`degenerate_cases`); every method, analytic geometry unless said.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from core.cameras import DEFAULT_RADIUS, Camera, look_at
from core.conditions import recolour, resolve
from core.scene import Scene, SceneError
from core.views import held_out_views
from validation.config import NERF_SOURCES, RECOVERED, MatrixConfig

Variant = tuple[str, str, str]  # method, geometry, prior
Albedo = tuple[float, float, float]
RECOVERED_PRIORS = ("shapes", "none")  # the two cases per cell and fitted source
SWEEP_CAMERA = (30.0, -60.0)  # elevation, azimuth (degrees): sees the sphere and its shadow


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
    # a matrix cell's colour: (the object it recolours, its albedo); its view and light's
    # other colours differ from it in that albedo only (`validation.colour_basis`)
    colour: tuple[int | str | None, Albedo] | None = None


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
    (`validation.cases`); a colour recolours its ``object`` (`core.conditions.recolour`)."""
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
                                   "view": v.name}, grid=name in chosen,
                                  colour=(colour.object, tuple(colour.albedo))))
    return cells


def sweep_cell(index: int, sweep: str, label: str, params: dict[str, float], scene: Scene,
               camera: Camera, k: int, methods: tuple[str, ...], *, geometry: str = "analytic",
               depth_noise: float = 0.0, nerf_budget_s: float | None = None) -> Cell:
    """One sweep case as a cell: every method from one geometry, prior ``shapes``."""
    cases = tuple(Case(scene, camera, k, geometry, "shapes", m, depth_noise, nerf_budget_s)
                  for m in methods)
    return Cell(f"sweep_{index:04d}", sweep, scene, camera, k, cases,
                {"sweep": sweep, "label": label, **params})


# -- what a scene takes -------------------------------------------------------------------
WHY_METHOD = ("defined for one sphere on the plane only (its view cone, terminator plane "
              "and shadow ellipse are the sphere's)")
WHY_PRIOR = ("takes the scene file's single sphere (it snaps depth onto the known shapes or "
             "takes normals and shadows from the sphere's centre)")


def variants(cfg: MatrixConfig) -> list[Variant]:
    """(method, geometry, prior) triples of one matrix cell, in report order. A prior other
    than ``shapes`` applies to depth-based geometry and the exact method; ``none`` needs a
    field to march (a NeRF)."""
    out = []
    for m in cfg.methods:
        for g in cfg.geometries:
            for p in cfg.priors:
                if p != "shapes" and (g == "analytic" or m != "exact"):
                    continue
                if p == "none" and g not in NERF_SOURCES:
                    continue
                out.append((m, g, p))
    if not out:
        raise ValueError("matrix.priors: no method x geometry takes these priors")
    return out


def why_not(scene: Scene, method: str, geometry: str, prior: str) -> str | None:
    """None if ``scene`` takes this variant, else the reason it is left out (one phrase)."""
    if scene.is_single_sphere:
        return None
    n = len(scene.objects())
    if method != "exact":
        return f"method {method}: {WHY_METHOD}; this scene has {n} objects"
    if geometry != "analytic" and prior != "none":
        return f"prior {prior}: {WHY_PRIOR}; this scene has {n} objects"
    if geometry != "analytic" and geometry not in NERF_SOURCES:  # prior none: a field only
        return f"geometry {geometry}: prior none needs a field to march (a NeRF)"
    return None


def scene_variants(cfg: MatrixConfig, scene: Scene) -> tuple[list[Variant], list[dict]]:
    """(the variants ``scene`` takes, in report order; [{"method", "geometry", "prior",
    "reason"}] for those left out). ValueError naming ``matrix.methods`` if none is left."""
    kept, skipped = [], []
    for m, g, p in variants(cfg):
        why = why_not(scene, m, g, p)
        if why is None:
            kept.append((m, g, p))
        else:
            skipped.append({"method": m, "geometry": g, "prior": p, "reason": why})
    if not kept:
        raise ValueError(f"matrix.methods: scene {cfg.scene} takes none of these variants "
                         f"({skipped[0]['reason']})")
    return kept, skipped


def check(cfg: MatrixConfig, scene: Scene) -> None:
    """Refuse (ValueError naming the field) what ``scene`` cannot run: no variant left, a
    colour's ``object`` the scene lacks, sweeps on a scene that is not one sphere."""
    scene_variants(cfg, scene)
    for i, c in enumerate(cfg.colours):
        resolve(scene, c.object, f"colours[{i}].object")
    if cfg.sweeps.enabled and not scene.is_single_sphere:
        raise ValueError(f"sweeps.enabled: the stability sweeps move the light about one "
                         f"sphere and snap depth onto it; scene {cfg.scene} has "
                         f"{len(scene.objects())} objects; set enabled = false")


# -- the stability sweeps -------------------------------------------------------------------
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
    scene = training_scene(cfg, base)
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


# -- scenes --------------------------------------------------------------------------------
def materials(scene: Scene) -> tuple[Albedo, ...]:
    """Every object's albedo in id order (what a colour changes)."""
    return tuple(tuple(o.shape.albedo) for o in scene.objects())


def training_scene(cfg: MatrixConfig, scene: Scene) -> Scene:
    """The scene the NeRFs are trained on: ``scene`` under ``training.light``, if given."""
    return scene if cfg.training.light is None else scene.replace(
        light_position=cfg.training.light)


def recovered(source: str) -> str:
    """The geometry name of the scene recovered from ``source``: ``recovered:nerf``."""
    return RECOVERED + source


def add_recovered_cases(cells: list[Cell], fits: dict[str, Scene]
                        ) -> tuple[list[Cell], dict[str, int]]:
    """Each matrix cell with the ``recovered:<source>`` cases appended (`RECOVERED_PRIORS`,
    method ``exact``) for each fitted scene of ``fits`` ({source: the recovered scene}): the
    relight is given the recovered scene edited to the cell's light position and sphere
    colour, and the truth stays the true scene's. Also returns, per source, how many cells
    were left out because the edit made the recovered scene invalid (the cell's light
    inside the fitted sphere). Prior ``shapes``: ``exact`` on the recovered shapes; prior
    ``none``: ``exact`` on the source's own field with the recovered materials."""
    out, invalid = [], dict.fromkeys(fits, 0)
    for cell in cells:
        extra = []
        for src, fitted in fits.items():
            try:
                scene = fitted.replace(light_position=cell.scene.light.position,
                                       sphere_albedo=cell.scene.sphere.albedo)
            except SceneError:
                invalid[src] += 1
                continue
            extra += [Case(scene, cell.camera, cell.k, recovered(src), p, "exact")
                      for p in RECOVERED_PRIORS]
        out.append(replace(cell, cases=cell.cases + tuple(extra)))
    return out, invalid


@dataclass(frozen=True)
class Cases:
    """Every cell of a run: ``matrix`` (recovered cases included), ``sweeps`` (empty when
    the sweeps are off), ``speed`` (the speed series' cell, None without a series), and the
    counts left out: ``invalid_lights`` (sweep light positions inside the sphere or under the
    plane) and ``invalid_recovered`` ({source: cells whose edit the fitted scene refused})."""

    matrix: list[Cell]
    sweeps: list[Cell]
    speed: Cell | None
    invalid_lights: int = 0
    invalid_recovered: dict[str, int] = field(default_factory=dict)


def build(cfg: MatrixConfig, base: Scene, cameras: list[Camera],
          fits: dict[str, Scene] | None = None, with_budgets: bool = False) -> Cases:
    """Every cell ``cfg`` asks for on ``base`` seen from ``cameras`` (`matrix_cameras`):
    the matrix with the recovered cases of ``fits`` ({source: fitted scene}), the sweeps
    (with the NeRF budget sweep if ``with_budgets``) and the speed cell."""
    cells = matrix_cells(cfg, base, cameras)
    invalid_rec: dict[str, int] = {}
    if fits:  # what a user with only the capture gets: the recovered scene, relit
        cells, invalid_rec = add_recovered_cases(cells, fits)
    sweeps, invalid = sweep_cells(cfg, base, with_budgets) if cfg.sweeps.enabled else ([], 0)
    speed = None
    if cfg.speed.spp:
        speed = next(c for c in cells if c.camera.name == cameras[cfg.speed.view].name)
    return Cases(cells, sweeps, speed, invalid, invalid_rec)
