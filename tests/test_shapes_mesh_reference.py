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
from mesh_trace import RES, trace, views

from core.scene import load_scene

SCENES = Path(__file__).resolve().parent.parent / "scenes"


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
