"""Two spheres: the closed form worked by hand at three points, then Mitsuba against it.

Hand-worked scene: light (0, 0, 5), I = 8; sphere 1 at (0, 0, 0.5), radius 0.5; sphere 2
floating at (0, 0, 2), radius 0.25, between the light and sphere 1's top.

* x = (0, -0.3, 0.9) on sphere 1 (|x - c| = |(0, -0.3, 0.4)| = 0.5), n = (0, -0.6, 0.8).
  To the light: (0, 0.3, 4.1), d^2 = 16.9. The segment reaches z = 2 at s = 1.1/4.1, where
  y = -0.3 + 0.3 s = -0.21951, 0.21951 < 0.25 from sphere 2's centre: in its shadow, so
  diffuse = specular = 0, shadow = 0, ambient = rho A. Without sphere 2 it is lit with
  n.l = (-0.18 + 3.28)/sqrt(16.9) = 0.754082 and diffuse = rho/pi * 8 * 0.754082/16.9.
  The camera ray reaching it: from x + 2n = (0, -1.5, 2.5) along -n (it passes sphere 2 at
  0.9 from its centre).
* x = (2, 0, 0) on the plane, from (2, -1, 1) along (0, 1, -1)/sqrt 2: to the light
  (-2, 0, 5), d^2 = 29, n.l = 5/sqrt 29, unblocked (the segment passes 1.29 from sphere 1's
  centre and 1.2 from sphere 2's), so diffuse = 0.8/pi * 8 * 5/29^1.5.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from reference_views import cameras, psnr

from core.scene import Scene, Sphere, load_scene
from reference import closed_form as cf

SCENES = Path(__file__).resolve().parent.parent / "scenes"
K = 3
RHO1, RHO2 = (0.8, 0.7, 0.05), (0.1, 0.3, 0.85)


def hand_scene(with_second: bool = True) -> Scene:
    more = (Sphere(center=(0.0, 0.0, 2.0), radius=0.25, albedo=RHO2),) if with_second else ()
    return Scene(sphere=Sphere(albedo=RHO1), more_spheres=more).replace(
        light_position=(0.0, 0.0, 5.0))


def rays():
    n = np.array([0.0, -0.6, 0.8])
    x = np.array([0.0, -0.3, 0.9])
    o = np.array([x + 2.0 * n, [2.0, -1.0, 1.0]])
    d = np.array([-n, np.array([0.0, 1.0, -1.0]) / math.sqrt(2.0)])
    return o, d


def test_point_in_the_other_spheres_shadow_is_dark():
    o, d = rays()
    got = cf.shade_rays(hand_scene(), o, d)
    assert got["mask"].tolist() == [1, 2]
    np.testing.assert_allclose(got["depth"], [2.0, math.sqrt(2.0)], rtol=1e-12)
    np.testing.assert_allclose(got["diffuse"][0], 0.0, atol=0)
    np.testing.assert_allclose(got["specular"][0], 0.0, atol=0)
    assert got["shadow"][0] == 0.0
    np.testing.assert_allclose(got["ambient"][0], np.asarray(RHO1) * 0.05, rtol=1e-12)
    plane = 0.8 / math.pi * 8.0 * 5.0 / 29.0 ** 1.5
    np.testing.assert_allclose(got["diffuse"][1], plane, rtol=1e-12)
    assert got["shadow"][1] == 1.0


def test_without_the_second_sphere_the_point_is_lit():
    """The negative twin: the same point lit, with the hand-worked value."""
    o, d = rays()
    got = cf.shade_rays(hand_scene(with_second=False), o, d)
    n_dot_l = (-0.18 + 3.28) / math.sqrt(16.9)
    assert n_dot_l == pytest.approx(0.754082, abs=1e-6)
    np.testing.assert_allclose(got["diffuse"][0],
                               np.asarray(RHO1) / math.pi * 8.0 * n_dot_l / 16.9, rtol=1e-12)
    assert got["shadow"][0] == 1.0
    # and dropping sphere 2 only as an occluder gives the same lit value
    kept = cf.shade_rays(hand_scene(), o, d, occluders=(1,))
    np.testing.assert_allclose(kept["diffuse"][0], got["diffuse"][0], rtol=1e-12)


def test_object_ids_follow_the_file_order():
    s = load_scene(SCENES / "two_spheres.toml")
    assert [(o.id, o.kind, o.name) for o in s.objects()] == [
        (1, "sphere", "sphere"), (2, "plane", "plane"), (3, "sphere", "sphere[1]")]
    assert s.sphere is s.spheres[0] and s.spheres[1].radius == 0.35


@pytest.fixture(scope="module")
def renderer():
    from reference.renderer import ReferenceRenderer

    return ReferenceRenderer(load_scene(SCENES / "two_spheres.toml"))


def two_sphere_scenes():
    """The scene file and the same with the light elsewhere (a light no test was tuned to)."""
    s = load_scene(SCENES / "two_spheres.toml")
    return {"file": s, "light_moved": s.replace(light_position=(1.4, 1.9, 2.2))}


@pytest.mark.slow
@pytest.mark.parametrize("which", ["file", "light_moved"])
def test_reference_matches_two_sphere_closed_form(renderer, which):
    """Mitsuba vs the closed form at >= 60 dB composite, >= 50 dB the other components; the
    second sphere's shadow falls on the first (checked: some sphere-1 pixels are dark only
    because of it) and dropping it from the closed form fails the floor (negative twin)."""
    scene = two_sphere_scenes()[which]
    renderer.set_scene(scene)
    worst, without, mutual = math.inf, math.inf, 0
    for cam in cameras():
        ours = renderer.render(cam, k=K)
        truth = cf.render(scene, cam, K)
        p = psnr(truth["composite"], ours["composite"], "composite")
        worst = min(worst, p)
        for comp in ("ambient", "diffuse", "specular", "shadow"):
            assert psnr(truth[comp], ours[comp], comp) >= 50.0, f"{cam.name}/{comp}"
        np.testing.assert_array_equal(ours["mask"][cf.interior(scene, cam)],
                                      truth["mask"][cf.interior(scene, cam)])
        lone = cf.render(scene, cam, K, occluders=(1,))
        without = min(without, psnr(lone["composite"], ours["composite"], "composite"))
        o, d = cam.rays(1)
        a, b = cf.shade_rays(scene, o, d), cf.shade_rays(scene, o, d, occluders=(1,))
        mutual += int(np.sum((a["mask"] == 1) & (a["shadow"] == 0) & (b["shadow"] == 1)))
    assert worst >= 60.0, f"{which}: composite {worst:.1f} dB < 60 dB"
    assert without < 60.0, f"{which}: the closed form without sphere 2's shadow reaches " \
                           f"{without:.1f} dB; the floor would not bite"
    if which == "file":
        assert mutual > 20, f"only {mutual} sphere-1 pixels in sphere 2's shadow"
