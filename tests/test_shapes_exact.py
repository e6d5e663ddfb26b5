"""``exact`` from analytic geometry on any scene (`relight.shapes.exact.render_exact`).

Against the independent closed form (``reference/closed_form.py``) on the two-sphere scene and
the one-sphere default, at >= 60 dB composite; against the numpy Moller-Trumbore cast of
``tests/test_shapes_mesh_reference.py`` for the torus's depth, normal and mask; against
Mitsuba on the torus scene at >= 50 dB composite. Each floor has a negative twin.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from mesh_trace import trace, views
from reference_views import cameras, psnr

from core.scene import load_scene
from reference import closed_form as cf

SCENES = Path(__file__).resolve().parent.parent / "scenes"
K = 3
SHADING = ("ambient", "diffuse", "specular", "shadow", "composite")


def exact(scene, cam, k=K):
    from relight.shapes.exact import render_exact

    o, d = cam.rays(k)
    return render_exact(scene, o, d, k)


@pytest.mark.parametrize("name", ["two_spheres", "default"])
def test_exact_matches_the_sphere_closed_form(name):
    scene = load_scene(SCENES / f"{name}.toml")
    for cam in cameras(64):
        ours, truth = exact(scene, cam), cf.render(scene, cam, K)
        assert psnr(truth["composite"], ours["composite"], "composite") >= 60.0, cam.name
        for c in SHADING:
            assert psnr(truth[c], ours[c], c) >= 50.0, f"{cam.name}/{c}"
        ok = cf.interior(scene, cam)
        np.testing.assert_array_equal(ours["mask"][ok], truth["mask"][ok])
        assert np.abs(ours["depth"] - truth["depth"])[ok].max() <= 1e-4
        assert np.abs(ours["normal"] - truth["normal"])[ok].max() <= 1e-5


def test_missing_mutual_shadow_fails_the_floor():
    """The negative twin: the closed form without sphere 2's shadow is below 60 dB of exact,
    so the two-sphere floor sees the mutual shadow."""
    scene = load_scene(SCENES / "two_spheres.toml")
    worst = min(psnr(cf.render(scene, cam, K, occluders=(1,))["composite"],
                     exact(scene, cam)["composite"], "composite") for cam in cameras(64))
    assert worst < 60.0


def test_mesh_geometry_matches_triangle_ray_cast():
    scene = load_scene(SCENES / "torus.toml")
    on_mesh = 0
    for cam in views():
        ours = exact(scene, cam, 1)
        o, d = cam.rays(1)
        mask, depth, normal = trace(scene, o.reshape(-1, 3), d.reshape(-1, 3))
        shape = ours["mask"].shape
        mask, depth, normal = mask.reshape(shape), depth.reshape(shape), \
            normal.reshape(*shape, 3)
        o2, d2 = cam.rays(2)
        m2 = trace(scene, o2.reshape(-1, 3), d2.reshape(-1, 3))[0].reshape(shape[0], 2,
                                                                           shape[1], 2)
        ok = np.all(m2 == mask[:, None, :, None], axis=(1, 3))
        np.testing.assert_array_equal(ours["mask"][ok], mask[ok])
        assert np.abs(ours["depth"] - depth)[ok].max() <= 1e-5
        assert np.abs(ours["normal"] - normal)[ok].max() <= 1e-5
        on_mesh += int(np.sum(ok & (mask == 3)))
    assert on_mesh >= 100


@pytest.fixture(scope="module")
def torus_reference():
    from reference.renderer import ReferenceRenderer

    scene = load_scene(SCENES / "torus.toml")
    r = ReferenceRenderer(scene)
    cams = cameras(64)
    return scene, cams, [r.render(cam, k=K) for cam in cams]


@pytest.mark.slow
def test_exact_matches_mitsuba_on_the_torus_scene(torus_reference):
    scene, cams, refs = torus_reference
    for cam, ref in zip(cams, refs, strict=True):
        ours = exact(scene, cam)
        p = psnr(ref["composite"], ours["composite"], "composite")
        assert p >= 50.0, f"{cam.name}: composite {p:.1f} dB < 50 dB"
        assert np.isin(ref["mask"], ours["mask"]).all()


@pytest.mark.slow
def test_a_slightly_moved_torus_fails_the_mesh_floor(torus_reference):
    """The negative twin: the torus 1 cm off its place is below 50 dB of Mitsuba."""
    scene, cams, refs = torus_reference
    m = scene.meshes[0]
    moved = dataclasses.replace(scene, meshes=(dataclasses.replace(
        m, translate=(m.translate[0] + 0.01, m.translate[1], m.translate[2])),))
    worst = min(psnr(ref["composite"], exact(moved, cam)["composite"], "composite")
                for cam, ref in zip(cams, refs, strict=True))
    assert worst < 50.0


def test_bvh_closest_and_any_hit_equal_brute_force():
    """Random rays through the torus: the BVH finds the brute-force nearest triangle (and an
    any-hit exactly when there is one); an empty tree hits nothing (and returns)."""
    from mesh_trace import moller_trumbore

    from relight.params import _empty_bvh
    from relight.shapes.bvh import any_hit, build_bvh, closest_hit

    m = load_scene(SCENES / "torus.toml").meshes[0]
    b = build_bvh(m.vertices, m.faces)
    rng = np.random.default_rng(4)
    o = rng.uniform(-1.5, 1.5, (300, 3)) + np.array([0.0, 0.0, 1.0])
    target = rng.uniform(-0.8, 0.8, (300, 3)) * np.array([1.0, 1.0, 0.3]) + m.translate
    d = (target - o) / np.linalg.norm(target - o, axis=-1, keepdims=True)
    t_ref, face, _, _ = moller_trumbore(o, d, m.vertices, m.faces)
    assert np.isfinite(t_ref).sum() > 100  # most rays aim at the torus
    stack = np.empty(64, np.int32)
    for i in range(len(o)):
        t, j, _, _ = closest_hit(*o[i], *d[i], 1e30, *b[:7], stack)
        hit = any_hit(*o[i], *d[i], 1e30, *b[:7], stack)
        if np.isfinite(t_ref[i]):
            assert j >= 0 and b.tri[j] == face[i] and abs(t - t_ref[i]) < 1e-9
            assert hit
        else:
            assert j == -1 and not hit
    e = _empty_bvh()
    assert closest_hit(0.0, 0.0, 3.0, 0.0, 0.0, -1.0, 1e30, *e[:7], stack)[1] == -1
    assert not any_hit(0.0, 0.0, 3.0, 0.0, 0.0, -1.0, 1e30, *e[:7], stack)
