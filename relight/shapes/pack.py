"""Any scene (spheres, the plane, meshes) as the flat arrays the `relight.shapes` kernels read.

    >>> p = pack_scene(scene)     # a `Packed`; the mesh BVH is built once per mesh geometry

Materials are indexed by object id (`core.scene.Scene.objects`): row ``i`` of ``mat`` is
(rho_r, rho_g, rho_b, k_s (N + 2) / (2 pi), N); the plane's row has k_s = 0. Light and colours
are plain values here, so changing them rebuilds nothing; only new mesh geometry builds a BVH.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from core.scene import Scene
from relight.shapes.bvh import Bvh, build_bvh


class Packed(NamedTuple):
    spheres: np.ndarray  # (S, 4) float64: centre, radius
    sphere_ids: np.ndarray  # (S,) int32 object ids
    mat: np.ndarray  # (n_objects + 1, 5) float64, by object id
    light: np.ndarray  # (6,) float64: position, intensity
    ambient: np.ndarray  # (3,) float64
    plane: np.ndarray  # (2,) float64: height, extent
    bvh: Bvh  # every mesh's triangles in one tree
    tri_obj: np.ndarray  # (T,) int32 object id of each stored triangle
    tri_n: np.ndarray  # (T, 3, 3) float64 vertex normals of each stored triangle's corners


_BVH_CACHE: dict[tuple, tuple[Bvh, np.ndarray, np.ndarray]] = {}


def _empty_bvh() -> Bvh:
    z3 = np.zeros((1, 3))
    return Bvh(np.full((1, 3), 1.0), np.full((1, 3), -1.0), np.full(1, -1, np.int32),
               np.zeros(1, np.int32), z3, z3, z3, np.zeros(1, np.int32))


def _mesh_arrays(scene: Scene) -> tuple[Bvh, np.ndarray, np.ndarray]:
    key = tuple((m.digest, m.file, m.translate, m.rotate_z_deg, m.scale) for m in scene.meshes)
    if key in _BVH_CACHE:
        return _BVH_CACHE[key]
    ids = [o.id for o in scene.objects() if o.kind == "mesh"]
    if not scene.meshes:
        out = (_empty_bvh(), np.zeros(1, np.int32), np.zeros((1, 3, 3)))
    else:
        verts, faces, normals, obj, base = [], [], [], [], 0
        for oid, m in zip(ids, scene.meshes, strict=True):
            # Mitsuba's vertices are float32: cast the same way, then compute in float64
            verts.append(m.vertices.astype(np.float32).astype(np.float64))
            faces.append(m.faces + base)
            normals.append(m.normals.astype(np.float32).astype(np.float64))
            obj.append(np.full(len(m.faces), oid, np.int32))
            base += len(m.vertices)
        v, f, n = np.concatenate(verts), np.concatenate(faces), np.concatenate(normals)
        bvh = build_bvh(v, f)
        out = (bvh, np.concatenate(obj)[bvh.tri], np.ascontiguousarray(n[f[bvh.tri]]))
    if len(_BVH_CACHE) > 8:
        _BVH_CACHE.clear()
    _BVH_CACHE[key] = out
    return out


def pack_scene(scene: Scene) -> Packed:
    """The `Packed` arrays of ``scene`` (float64, C-contiguous)."""
    objs = scene.objects()
    mat = np.zeros((len(objs) + 1, 5))
    spheres, sphere_ids = [], []
    for o in objs:
        s = o.shape
        ks, n = (0.0, 1.0) if o.kind == "plane" else (s.specular, s.shininess)
        mat[o.id] = (*s.albedo, ks * (n + 2.0) / (2.0 * math.pi), n)
        if o.kind == "sphere":
            spheres.append((*s.center, s.radius))
            sphere_ids.append(o.id)
    bvh, tri_obj, tri_n = _mesh_arrays(scene)
    return Packed(np.asarray(spheres, np.float64).reshape(-1, 4),
                  np.asarray(sphere_ids, np.int32), mat,
                  np.asarray([*scene.light.position, *scene.light.intensity], np.float64),
                  np.asarray(scene.ambient.radiance, np.float64),
                  np.asarray([scene.plane.height, scene.plane.extent], np.float64),
                  bvh, tri_obj, tri_n)
