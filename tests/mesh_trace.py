"""An independent numpy ray cast of a scene with one mesh: Moller-Trumbore against every
triangle (float32 vertices, as Mitsuba gets them), the closed form's ray-sphere and ray-plane
(``reference/closed_form.py``), the mesh hit's normal the barycentric interpolation of the vertex
normals (Mitsuba's shading normal). Shared by tests/test_shapes_mesh_reference.py and
tests/test_shapes_exact.py."""

from __future__ import annotations

import numpy as np

from core.cameras import Camera, hemisphere_views, look_at
from reference import closed_form as cf

RES = 20


def moller_trumbore(o: np.ndarray, d: np.ndarray, v: np.ndarray, f: np.ndarray):
    """Nearest hit of each ray on the triangles: t (R,) inf on a miss, face (R,), b1, b2.
    o, d (R, 3); v (V, 3); f (F, 3)."""
    p0, e1, e2 = v[f[:, 0]], v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]
    t_best = np.full(len(o), np.inf)
    face = np.full(len(o), -1)
    b1_best, b2_best = np.zeros(len(o)), np.zeros(len(o))
    for s in range(0, len(o), 16):
        oo, dd = o[s:s + 16, None, :], d[s:s + 16, None, :]
        pv = np.cross(dd, e2)
        det = np.sum(e1 * pv, axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / det
            tv = oo - p0
            b1 = np.sum(tv * pv, axis=-1) * inv
            qv = np.cross(tv, e1)
            b2 = np.sum(dd * qv, axis=-1) * inv
            t = np.sum(e2 * qv, axis=-1) * inv
        ok = (np.abs(det) > 1e-14) & (b1 >= 0) & (b2 >= 0) & (b1 + b2 <= 1) & (t > 1e-7)
        t = np.where(ok, t, np.inf)
        j = np.argmin(t, axis=1)
        rows = np.arange(len(j))
        t_best[s:s + 16] = t[rows, j]
        face[s:s + 16] = np.where(np.isfinite(t[rows, j]), j, -1)
        b1_best[s:s + 16], b2_best[s:s + 16] = b1[rows, j], b2[rows, j]
    return t_best, face, b1_best, b2_best


def trace(scene, o, d, flat: bool = False):
    """Mask (object ids), depth and normal of the first hit, spheres, plane and the mesh."""
    mesh = scene.meshes[0]
    v = mesh.vertices.astype(np.float32).astype(np.float64)
    no_mesh = type(scene)(sphere=scene.sphere, plane=scene.plane, light=scene.light,
                          ambient=scene.ambient, more_spheres=scene.more_spheres)
    g = cf.trace(no_mesh, o, d)
    tm, face, b1, b2 = moller_trumbore(o, d, v, mesh.faces)
    on_mesh = tm < g["t"]
    mesh_id = [ob.id for ob in scene.objects() if ob.kind == "mesh"][0]
    fi = np.maximum(face, 0)
    if flat:
        p = v[mesh.faces[fi]]
        nm = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    else:
        nv = mesh.normals[mesh.faces[fi]]
        nm = (1 - b1 - b2)[:, None] * nv[:, 0] + b1[:, None] * nv[:, 1] + b2[:, None] * nv[:, 2]
    nm /= np.linalg.norm(nm, axis=-1, keepdims=True)
    mask = np.where(on_mesh, mesh_id, g["mask"])
    depth = np.where(mask > 0, np.minimum(tm, g["t"]), 0.0)
    normal = np.where(on_mesh[:, None], nm, g["n"])
    return mask, depth, normal


def views():
    cams = [Camera(m, RES, RES, name=f"h{i}") for i, m in enumerate(hemisphere_views(2, seed=3))]
    cams.append(Camera(look_at((0.4, -2.2, 1.6), (-0.1, 0.2, 0.15), up=(0.0, 0.0, 1.0)), RES,
                       RES, name="close"))
    return cams
