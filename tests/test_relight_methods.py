"""What distinguishes ``approx`` and ``stylized``: their tricks, their domain, their look.

Expected values come from the report's formulas (the 2022 report, docs/DESIGN.md): the view-
cone test, the terminator plane n_L.(x - c) = r^2/|p_L - c| softened by sigmoid(20 dist),
the shadow ellipse, the display colours 0.8 and 0.2 x 0.8 of the plane and the sphere's
shadow weight (1 - 0.2) sigmoid(20 dist) + 0.2.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import relight
from core.cameras import Camera, look_at
from core.imageio import srgb_encode
from core.scene import Scene
from reference import closed_form as cf

CAM = Camera(look_at((2.8, -2.0, 2.2), (0.0, 0.0, 0.3)), 40, 40, name="oblique")
FAR = tuple(100.0 * np.array([1.0, 1.0, 2.0]) / math.sqrt(6.0))


def one(scene, point, frm, method):
    o = np.asarray(frm, np.float64)[None]
    d = np.asarray(point, np.float64) - o
    d /= np.linalg.norm(d)
    return {c: np.asarray(v)[0] for c, v in relight.relight(scene, o, d, method=method).items()}


# -- approx ---------------------------------------------------------------------------------
def test_approx_domain_warnings():
    approx = relight.methods.get("approx")
    assert approx.domain_warnings(Scene().replace(light_position=FAR)) == []
    # (0, 0, 5): |p_L - e| / sqrt(D^2 - r^2) = 5 / sqrt(4.5^2 - 0.25) = 1.118
    (w,) = approx.domain_warnings(Scene().replace(light_position=(0.0, 0.0, 5.0)))
    assert "light not distant" in w and "1.12x" in w
    (w,) = approx.domain_warnings(Scene().replace(light_position=(2.0, 0.0, 0.9)))
    assert "at or below the sphere's top" in w
    assert relight.methods.get("exact").domain_warnings(Scene()) == []


@pytest.mark.parametrize("light", [(0.0, 0.0, 3.0), (2.0, 0.0, 1.0), (2.0, 1.0, 0.3)],
                         ids=["straight-above", "at-the-top", "below-the-centre"])
def test_approx_is_finite_outside_its_domain(light):
    scene = Scene().replace(light_position=light)
    o, d = CAM.rays(2)
    out = relight.relight(scene, o, d, method="approx", supersample=2)
    for c in relight.COMPONENTS:
        assert np.all(np.isfinite(out[c])), c
        assert np.all(np.asarray(out[c]) >= 0.0), c


def test_approx_view_cone_is_the_sphere():
    # The cone of rays tangent to the sphere is exactly its silhouette: same mask as exact.
    o, d = CAM.rays(1)
    a = relight.relight(Scene(), o, d, method="approx")["mask"]
    np.testing.assert_array_equal(a, cf.trace(Scene(), o, d)["mask"])


def test_approx_terminator_sigmoid():
    # Light (0, 2.5, 1.5), c = (0, 0, 0.5): D = |p_L - c| = sqrt(7.25); the terminator plane
    # is n_L.(x - c) = r^2/D. A sphere point with n.(p_L - c) = r^2... i.e. n.n_L = r/D lies
    # on it: sigmoid(0) = 1/2. One 0.1 towards the light: sigmoid(2) = 0.8808.
    scene = Scene()
    c = np.array([0.0, 0.0, 0.5])
    n_l = np.array([0.0, 2.5, 1.0]) / math.sqrt(7.25)
    side = np.array([1.0, 0.0, 0.0])  # perpendicular to n_L
    for dist, want in ((0.0, 0.5), (0.1, 1.0 / (1.0 + math.exp(-2.0)))):
        cos_a = (0.25 / math.sqrt(7.25) + dist) / 0.5
        n = cos_a * n_l + math.sqrt(1.0 - cos_a ** 2) * side
        p = c + 0.5 * n
        out = one(scene, p, p + 2.0 * n, "approx")
        assert out["mask"] == 1
        np.testing.assert_allclose(out["shadow"], want, rtol=1e-9)


# -- stylized -------------------------------------------------------------------------------
def test_stylized_plane_colours():
    # Light (0, 2.5, 1.5): the report's elevation from the origin, atan2(1.5, 2.5), gives
    # sin = 0.5145, the ellipse centre c - n_L r/sin = (0, -0.902) and semi-axes
    # 0.5 x 0.972 along y: (0, -0.9) is inside it, (2, 2) far outside.
    scene = Scene()
    eye = (0.3, -3.5, 3.0)
    lit = one(scene, (2.0, 2.0, 0.0), eye, "stylized")
    dark = one(scene, (0.0, -0.9, 0.0), eye, "stylized")
    np.testing.assert_allclose(srgb_encode(lit["composite"]), 0.8, atol=1e-9)
    np.testing.assert_allclose(srgb_encode(dark["composite"]), 0.16, atol=1e-9)
    assert lit["shadow"] == 1.0 and dark["shadow"] == 0.0


def test_stylized_sphere_shadow_weight_and_decomposition():
    scene = Scene()
    o, d = CAM.rays(1)
    out = relight.relight(scene, o, d, method="stylized")
    total = out["ambient"] + out["diffuse"] + out["specular"]
    np.testing.assert_allclose(total, out["composite"], atol=1e-12)
    assert np.all(out["composite"][out["mask"] == 0] == 0.0)  # black background, not 0.8
    # without the highlight the sphere's display value is albedo * ((1 - a) s + a), a = 0.2,
    # s = sigmoid(20 dist) (the shadow output)
    sphere = out["mask"] == 1
    s = out["shadow"][sphere][:, None]
    base = srgb_encode(out["ambient"] + out["diffuse"])[sphere]
    np.testing.assert_allclose(base, np.array([0.8, 0.7, 0.05]) * (0.8 * s + 0.2), atol=1e-9)
    assert s.min() < 0.01 and s.max() > 0.99
    assert np.all(srgb_encode(out["composite"]) <= 1.0)
