"""Mitsuba's render of the torus scene against an independent numpy ray cast of its triangles.

The independent side: Moller-Trumbore against every triangle of the scene's mesh (float32
vertices, as Mitsuba gets them), the closed form's ray-sphere and ray-plane
(``reference/closed_form.py``); the normal of a mesh hit is the barycentric interpolation of the
vertex normals, normalised (Mitsuba's shading normal). On the pixel-centre rays of small views
(a few hundred rays), away from silhouettes: the mask exactly, depth within 1e-4, normal within
1e-4. Negative twin: flat face normals miss the normal floor.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from core.cameras import Camera, hemisphere_views, look_at
from core.scene import load_scene
from reference import closed_form as cf

SCENES = Path(__file__).resolve().parent.parent / "scenes"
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


@pytest.fixture(scope="module")
def rendered():
    from reference.renderer import ReferenceRenderer

    scene = load_scene(SCENES / "torus.toml")
    r = ReferenceRenderer(scene)
    out = []
    for cam in views():
        ref = r.render(cam, k=1, components=("depth", "normal", "mask"))
        o, d = cam.rays(1)
        o, d = o.reshape(-1, 3), d.reshape(-1, 3)
        o2, d2 = cam.rays(2)
        m2 = trace(scene, o2.reshape(-1, 3), d2.reshape(-1, 3))[0].reshape(RES, 2, RES, 2)
        out.append((cam, ref, o, d, m2))
    return scene, out


@pytest.mark.slow
def test_reference_geometry_matches_triangle_ray_cast(rendered):
    scene, views_ = rendered
    mesh_id = [ob.id for ob in scene.objects() if ob.kind == "mesh"][0]
    on_mesh = 0
    for cam, ref, o, d, m2 in views_:
        mask, depth, normal = trace(scene, o, d)
        mask, depth, normal = mask.reshape(RES, RES), depth.reshape(RES, RES), \
            normal.reshape(RES, RES, 3)
        ok = np.all(m2 == mask[:, None, :, None], axis=(1, 3))
        assert ok.mean() > 0.8, cam.name
        np.testing.assert_array_equal(ref["mask"][ok], mask[ok])
        assert np.abs(ref["depth"] - depth)[ok].max() <= 1e-4, cam.name
        assert np.abs(ref["normal"] - normal)[ok].max() <= 1e-4, cam.name
        on_mesh += int(np.sum(ok & (mask == mesh_id)))
    assert on_mesh >= 100, f"only {on_mesh} interior rays on the torus"


@pytest.mark.slow
def test_flat_normals_miss_the_normal_floor(rendered):
    """The negative twin: face normals instead of interpolated ones are off by far more."""
    scene, views_ = rendered
    worst = 0.0
    for _, ref, o, d, m2 in views_:
        mask, _, normal = trace(scene, o, d, flat=True)
        mask, normal = mask.reshape(RES, RES), normal.reshape(RES, RES, 3)
        ok = np.all(m2 == mask[:, None, :, None], axis=(1, 3)) & (mask >= 3)
        worst = max(worst, float(np.abs(ref["normal"] - normal)[ok].max()))
    assert worst > 1e-2


def test_mitsuba_vertex_normals_are_the_scenes_when_the_ply_has_none(tmp_path):
    """A PLY without normals: Mitsuba's ``recompute_vertex_normals`` equals
    `core.mesh.angle_weighted_normals` (what `Scene.meshes` holds)."""
    from core.mitsuba_env import import_mitsuba
    from core.ply import read_ply, write_ply
    from reference import mitsuba_scene as ms

    mi = import_mitsuba()
    v, f, _ = read_ply(SCENES / "torus.ply")
    rng = np.random.default_rng(0)
    write_ply(tmp_path / "bumpy.ply", v * (1 + 0.05 * rng.random((len(v), 1))), f)
    (tmp_path / "s.toml").write_text('[sphere]\ncenter = [2, 2, 0.5]\n[[mesh]]\n'
                                     'file = "bumpy.ply"\ntranslate = [0, 0, 0.3]\n'
                                     'rotate_z_deg = 30\nscale = 1.2')
    mesh = load_scene(tmp_path / "s.toml").meshes[0]
    assert not mesh.has_normals
    shape = ms.mesh_shape(mesh, "mesh_0")
    theirs = np.array(mi.traverse(shape)["vertex_normals"]).reshape(-1, 3)
    np.testing.assert_allclose(theirs, mesh.normals, atol=1e-5)  # float32 sums
    # and they are not the torus's exact normals (the bumps change them)
    _, _, exact = read_ply(SCENES / "torus.ply")
    assert np.abs(theirs - exact @ np.array([[np.cos(np.pi / 6), -np.sin(np.pi / 6), 0],
                                            [np.sin(np.pi / 6), np.cos(np.pi / 6), 0],
                                            [0, 0, 1.0]]).T).max() > 1e-2
