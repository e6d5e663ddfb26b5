"""`fit_scene`: the whole recovery, from a dataset folder and a geometry provider to a Scene.

    >>> res = fit_scene("DATA", provider("nerf:model.pt"), intensity=(8.0, 8.0, 8.0))
    >>> res.scene.to_toml()          # the DESIGN.md schema; core.scene.load_scene reads it
    >>> res.notes                    # what was assumed or could not be fitted, one line each
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import torch

from core.scene import Scene, SceneError
from relight.fit.errors import FitError
from relight.fit.model import Pixels, subsample_geometry
from relight.fit.samples import gather
from relight.fit.shapes import (
    fit_extent,
    fit_height,
    fit_plane_edge,
    fit_sphere,
    label_points,
    refine_extent,
    refine_radius,
)
from relight.fit.solve import solve
from relight.fit.views import load_views
from relight.intersect import first_hit_np

DEFAULT_INTENSITY = (8.0, 8.0, 8.0)  # the scene file's default light intensity
MAX_SPHERE = 3000  # pixels used for the material fit, per object
MAX_PLANE = 5000
MAX_VIEWS = 12
SHAPE_TOL = 0.02  # a pixel is used for shading when its point is this close to its shape


@dataclass(frozen=True)
class FitResult:
    """The recovered ``scene``; ``notes``: one line each on assumptions; ``stats``: counts,
    robust residuals, the wall time of each stage (seconds) and the process CPU time
    (``cpu_seconds``, all threads: on a busy machine the wall time is mostly waiting)."""

    scene: Scene
    notes: list[str] = field(default_factory=list)
    stats: dict[str, float] = field(default_factory=dict)


def fit_scene(data, geometry, *, intensity=None, supersample: int = 3, seed: int = 0,
              max_views: int = MAX_VIEWS) -> FitResult:
    """Recover the scene of dataset folder ``data`` with surface points from ``geometry``
    (a provider: `relight.fit.geometry`). ``intensity`` (3,) is the training light's
    intensity (the scale of albedo against intensity is otherwise ambiguous); None takes the
    scene file's default (8, 8, 8) and says so in the notes. At most ``max_views`` training
    views are used, evenly spread over the list (the geometry source renders each once).
    Raises `FitError`."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # small tensors: one thread is faster, and kind to a busy CPU
    try:
        return _fit(data, geometry, intensity, supersample, seed, max_views)
    finally:
        torch.set_num_threads(threads)


def _fit(data, geometry, intensity, supersample: int, seed: int,
         max_views: int) -> FitResult:
    t0, cpu0 = time.perf_counter(), time.process_time()
    notes: list[str] = []
    if intensity is None:
        intensity = DEFAULT_INTENSITY
        notes.append("light.intensity: not given; assumed the scene default 8 8 8 (the "
                     "albedo and the light's distance scale with it)")
    inten = np.asarray(intensity, np.float64)
    if inten.shape != (3,) or not np.all(np.isfinite(inten)) or (inten <= 0).any():
        raise FitError(f"intensity: expected 3 positive numbers, got {intensity!r}")
    views = load_views(data)
    if len(views) > max_views:
        views = [views[i] for i in np.linspace(0, len(views) - 1, max_views).round().astype(int)]
    smp = gather(views, geometry)
    t_maps = time.perf_counter()
    labels = smp.label if smp.has_labels else label_points(smp.point, smp.normal)
    if not smp.has_labels:
        notes.append(f"labels: {geometry.name} has none; the plane is the dominant height of "
                     "upward-facing points, the sphere what lies above it")
    c, r, sph_rms = fit_sphere(smp.point[labels == 1])
    h, pl_rms = fit_height(smp.point[labels == 2, 2])
    on_plane = (labels == 2) & (np.abs(smp.point[:, 2] - h) <= 3 * pl_rms + 0.005)
    lo, hi = fit_extent(smp.point[on_plane], smp.empty_o, smp.empty_d, h)
    h_depth = h
    edge = fit_plane_edge(views, c, r, h, lo)
    if edge is not None:
        h, extent, n_edge = edge
    else:
        n_edge = 0
        notes.append(f"plane.height: no image shows the plane's edge against the background; "
                     f"from the {geometry.name} surface points (a NeRF's plane sits high)")
        if np.isfinite(hi):
            extent = refine_extent(views, h, c, r, lo, hi)
        else:
            extent = lo
            notes.append(f"plane.extent: no image shows the plane's edge; wrote the furthest "
                         f"plane point seen, {lo:.3f} (a lower bound)")
    if c[2] - r < h:  # resting on the plane: the fits meet to within their noise
        if h - (c[2] - r) > 2 * SHAPE_TOL + 2 * pl_rms:
            raise FitError(f"sphere.center: the fitted sphere sinks {h - c[2] + r:.3f} into "
                           "the fitted plane; the surface points are not a sphere on a plane")
        c = np.array([c[0], c[1], h + r])
    r_depth = r
    r, n_sil = refine_radius(views, c, r, h, extent)
    if n_sil < 50:
        notes.append(f"sphere.radius: from the surface points only ({n_sil} silhouette pixels "
                     "against the background)")
    elif c[2] - r < h:
        c = np.array([c[0], c[1], h + r])
    t_shapes = time.perf_counter()
    # pixels whose ray hits, on the fitted shapes, what the source says it hit
    t_hit, lab_hit = first_hit_np(smp.o, smp.d, c, r, h, extent + 1e-6)
    near = np.linalg.norm(smp.o + np.where(np.isfinite(t_hit), t_hit, 0)[:, None] * smp.d
                          - smp.point, axis=1) < max(SHAPE_TOL, 4 * max(sph_rms, pl_rms))
    keep = (lab_hit == labels) & (labels > 0) & near
    rng = np.random.default_rng(seed)
    idx, groups = [], []
    cams = [v.camera for v in views]
    for obj, cap, k in ((1, MAX_SPHERE, supersample), (2, MAX_PLANE, 1)):
        ids = np.flatnonzero(keep & (labels == obj))
        ids = np.sort(rng.choice(ids, cap, replace=False) if len(ids) > cap else ids)
        idx.append(ids)
        groups.append(subsample_geometry(cams, smp.view[ids], smp.pix[ids], k, c, r, h,
                                         extent))
    idx = np.concatenate(idx)
    g = Pixels(tuple(groups))
    origins = np.stack([cm.origin for cm in cams])
    forward = np.stack([-cm.c2w[:3, 2] for cm in cams])
    m = solve(g, smp.radiance[idx], c, r, h, inten, labels[idx] == 1, origins, forward)
    t_mat = time.perf_counter()
    try:
        scene = Scene.from_dict({
            "sphere": {"center": c.tolist(), "radius": r,
                       "albedo": np.clip(m.rho_sphere, 0, 1).tolist(),
                       "specular": max(m.specular, 0.0), "shininess": max(m.shininess, 1.0)},
            "plane": {"height": h, "extent": extent,
                      "albedo": np.clip(m.rho_plane, 0, 1).tolist()},
            "light": {"position": m.light.tolist(), "intensity": inten.tolist()},
            "ambient": {"radiance": np.maximum(m.ambient, 0).tolist()}})
    except SceneError as e:
        raise FitError(f"the recovered scene is not valid: {e}") from None
    stats = {"pixels": float(len(smp)), "radius_depth": r_depth, "silhouette": float(n_sil),
             "edge": float(n_edge), "height_depth": h_depth,
             "pixels_shading": float(len(idx)),
             "sphere_rms": sph_rms, "plane_rms": pl_rms, "extent_lo": lo, "extent_hi": hi,
             "shadowed": float(m.shadowed), "highlight": float(m.highlight),
             "seconds_maps": t_maps - t0, "seconds_shapes": t_shapes - t_maps,
             "seconds_materials": t_mat - t_shapes, "seconds": t_mat - t0,
             "cpu_seconds": time.process_time() - cpu0}
    return FitResult(scene, notes, stats)
