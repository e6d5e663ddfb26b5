"""The regions the matrix measures on a scene: all, sphere, plane, one per object, and the
regions where relighting from a NeRF is expected to fail.

    >>> regions(scene, mask, camera, depth)   # {"all", "sphere", "plane", ...: (h, w) bool}
    >>> object_regions(scene)                 # ["object_1", "object_2", "object_3", ...]

On a scene with more than the first sphere and the plane the matrix also measures one
region per object, ``object_<id>`` (the truth's mask equal to that id; ``sphere`` and
``plane`` stay as they were, so ``object_1`` and ``object_2`` repeat them), for every object
of the scene whether a view sees it or not (an unseen one gives NaN), and the failure
regions where the scene has them, the plane where an object meets it (``contact``) and the
plane seen through an object (``hole``):

    >>> fp = footprint(scene)                   # once per scene (cached)
    >>> fp.names                                # ("contact", "hole") where the scene has them
    >>> failure_masks(fp, camera, depth, mask)  # {"contact": (h, w) bool, "hole": (h, w) bool}

Both are plane pixels of the truth (``mask`` equal to the plane's id, 2), located by their
world point ``o + depth * d`` (pixel-centre rays, depth the Euclidean distance, DESIGN.md):

- ``contact``: the point lies within ``CONTACT_DIST`` (world units) of an object's surface:
  the crease where the cast shadow, the inter-reflection a NeRF bakes in and the NeRF's
  soft geometry all meet. A sphere's distance is exact (``|p - c| - r``); a mesh's is the
  distance to its nearest vertex, which overstates it by at most half an edge (the torus's
  edges are under 0.07).
- ``hole``: seen from above, the point lies inside an object's outline but under none of it
  (the torus's hole): the object's top-down projection is rasterised on a grid of ``GRID``
  cells across its bounds, its holes filled (``scipy.ndimage.binary_fill_holes``), and the
  filled cells not covered are the hole. Spheres have none.

A region a scene cannot have (a hole on two spheres, a contact where every object floats
higher than ``CONTACT_DIST``) is not listed in ``names``; one a view does not see is empty
and its metrics are NaN, as for an object out of view.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from core.cameras import Camera
from core.scene import Scene
from validation.metrics import object_masks, region_masks

CONTACT_DIST = 0.1  # world units: plane points this close to an object are its contact
GRID = 256  # cells across an object's top-down bounds for its outline
PLANE_ID = 2


@dataclass(frozen=True)
class Footprint:
    """What the regions need of a scene: spheres (centre, radius), mesh vertex trees, and
    each mesh's hole cells on its top-down grid."""

    spheres: tuple[tuple[np.ndarray, float], ...]
    trees: tuple[cKDTree, ...]
    holes: tuple[tuple[np.ndarray, np.ndarray, np.ndarray], ...]  # (lo xy, cell, bool grid)
    touches: bool  # some object within CONTACT_DIST of the plane

    @property
    def names(self) -> tuple[str, ...]:
        return (("contact",) if self.touches else ()) + (("hole",) if self.holes else ())


def _outline_holes(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lo (2,), cell size (2,), (GRID, GRID) bool: filled outline minus covered cells)."""
    xy = v[:, :2]
    lo, hi = xy.min(0), xy.max(0)
    cell = np.maximum((hi - lo) / GRID, 1e-9)
    tri = xy[f]  # (F, 3, 2)
    longest = float(np.max(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=-1)))
    n = int(min(max(np.ceil(2.0 * longest / cell.min()), 1), 64))  # samples per edge
    a, b = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    keep = a + b <= n
    wa, wb = a[keep] / n, b[keep] / n  # barycentric samples covering each triangle
    pts = (tri[:, 0, None] * (1 - wa - wb)[None, :, None] + tri[:, 1, None] * wa[None, :, None]
           + tri[:, 2, None] * wb[None, :, None]).reshape(-1, 2)
    ij = np.clip(((pts - lo) / cell).astype(np.int64), 0, GRID - 1)
    covered = np.zeros((GRID, GRID), bool)
    covered[ij[:, 0], ij[:, 1]] = True
    covered = ndimage.binary_closing(covered, iterations=1, border_value=0) | covered
    return lo, cell, ndimage.binary_fill_holes(covered) & ~covered


@functools.lru_cache(maxsize=8)
def footprint(scene: Scene) -> Footprint:
    """The `Footprint` of ``scene`` (cached per scene: a mesh's outline costs a few tenths of
    a second)."""
    h = scene.plane.height
    spheres, trees, holes, touches = [], [], [], False
    for o in scene.objects():
        if o.kind == "sphere":
            c, r = np.asarray(o.shape.center, np.float64), float(o.shape.radius)
            spheres.append((c, r))
            touches |= c[2] - r - h < CONTACT_DIST
        elif o.kind == "mesh":
            v = np.asarray(o.shape.vertices, np.float64)
            trees.append(cKDTree(v))
            touches |= float(v[:, 2].min()) - h < CONTACT_DIST
            lo, cell, hole = _outline_holes(v, np.asarray(o.shape.faces))
            if hole.any():
                holes.append((lo, cell, hole))
    return Footprint(tuple(spheres), tuple(trees), tuple(holes), bool(touches))


def failure_masks(fp: Footprint, camera: Camera, depth: np.ndarray, mask: np.ndarray
                  ) -> dict[str, np.ndarray]:
    """{name: (h, w) bool} for each of ``fp.names``; ``depth``, ``mask``: the truth's (h, w)
    at pixel centres (the plane's id 2 in ``mask``)."""
    depth, mask = np.asarray(depth, np.float64), np.asarray(mask)
    if depth.shape != mask.shape or depth.shape != (camera.h, camera.w):
        raise ValueError(f"depth: expected shape {(camera.h, camera.w)} (the camera's) and "
                         f"the mask's {mask.shape}, got {depth.shape}")
    plane = (np.rint(mask) == PLANE_ID) & (depth > 0)
    o, d = camera.rays(1)
    p = (np.asarray(o, np.float64) + depth[..., None] * np.asarray(d, np.float64))[plane]
    out = {}
    if "contact" in fp.names:
        dist = np.full(len(p), np.inf)
        for c, r in fp.spheres:
            dist = np.minimum(dist, np.linalg.norm(p - c, axis=-1) - r)
        for tree in fp.trees:
            dist = np.minimum(dist, tree.query(p, distance_upper_bound=CONTACT_DIST)[0])
        out["contact"] = _scatter(plane, dist < CONTACT_DIST)
    if "hole" in fp.names:
        inside = np.zeros(len(p), bool)
        for lo, cell, hole in fp.holes:
            ij = np.floor((p[:, :2] - lo) / cell).astype(np.int64)
            ok = np.all((ij >= 0) & (ij < GRID), axis=-1)
            inside[ok] |= hole[ij[ok, 0], ij[ok, 1]]
        out["hole"] = _scatter(plane, inside)
    return out


def _scatter(where: np.ndarray, values: np.ndarray) -> np.ndarray:
    out = np.zeros(where.shape, bool)
    out[where] = values
    return out


def has_objects(scene: Scene) -> bool:
    """More than the first sphere and the plane: the matrix measures ``object_<id>``."""
    return len(scene.objects()) > 2


def object_regions(scene: Scene) -> list[str]:
    """The per-object region names of ``scene`` (empty for one sphere on the plane)."""
    return [f"object_{o.id}" for o in scene.objects()] if has_objects(scene) else []


def regions(scene: Scene, mask: np.ndarray, camera: Camera | None = None,
            depth: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """{region: (h, w) bool} for the truth ``mask`` (h, w) of ``scene``: all, sphere, plane
    and, on a scene with more objects, ``object_<id>`` for every object of the scene and,
    given the ``camera`` and the truth's ``depth`` (h, w), the scene's failure regions
    (``contact``, ``hole``: `failure_masks`)."""
    out = region_masks(mask)
    if has_objects(scene):
        out.update(object_masks(mask, [o.id for o in scene.objects()]))
        if camera is not None and depth is not None:
            out.update(failure_masks(footprint(scene), camera, depth, mask))
    return out


FAILURE_KINDS = {"contact": f"plane within {CONTACT_DIST:g} of an object",
                 "hole": "plane seen through an object"}


def describe(scene: Scene) -> list[dict]:
    """[{"id", "kind", "name", "region"}] for the report (region: the row's region name),
    then, on a scene of more objects, its failure regions (id "")."""
    per = has_objects(scene)
    out = [{"id": o.id, "kind": o.kind, "name": o.name,
            "region": f"object_{o.id}" if per else ("sphere" if o.id == 1 else "plane")}
           for o in scene.objects()]
    if per:
        out += [{"id": "", "kind": FAILURE_KINDS[n], "name": n, "region": n}
                for n in footprint(scene).names]
    return out
