"""`relight` against closed forms worked by hand, and its input contract.

Expected values are derived in the comments from the shading model of
``docs/DESIGN.md``: E = I max(0, n.l)/d^2 V, diffuse = rho/pi E, specular =
k_s (N+2)/(2 pi) max(0, r.v)^N E, ambient = rho A. Whole images are compared with
``reference/closed_form.py``, an independent float64 numpy evaluation of the same model.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import relight
from core.cameras import Camera, box_downsample, look_at
from core.scene import Scene
from reference import closed_form as cf

CAM = Camera(look_at((2.8, -2.0, 2.2), (0.0, 0.0, 0.3)), 48, 40, name="oblique")


def ray_to(point, frm) -> tuple[np.ndarray, np.ndarray]:
    """(1, 3) origin and unit direction of the ray from ``frm`` through ``point``."""
    o = np.asarray(frm, dtype=np.float64)
    d = np.asarray(point, dtype=np.float64) - o
    return o[None], (d / np.linalg.norm(d))[None]


def one(scene, point, frm, method="exact", **kw):
    o, d = ray_to(point, frm)
    out = relight.relight(scene, o, d, method=method, **kw)
    return {c: np.asarray(v)[0] for c, v in out.items()}


# -- closed forms --------------------------------------------------------------------------
def test_lambert_straight_below_the_light():
    # Light 2 above the plane point x = (1.5, 1, 0), far from the sphere's shadow:
    # n.l = 1, d = 2, E = I/d^2 = 8/4 = 2, diffuse = rho/pi E = 0.8/pi * 2 = 0.50930,
    # ambient = 0.8 * 0.05 = 0.04, specular 0 (the plane is Lambertian).
    scene = Scene().replace(light_position=(1.5, 1.0, 2.0))
    for method in ("exact", "approx"):
        out = one(scene, (1.5, 1.0, 0.0), (3.0, 1.0, 1.5), method=method)
        np.testing.assert_allclose(out["diffuse"], 0.8 / math.pi * 2.0, rtol=1e-12)
        np.testing.assert_allclose(out["ambient"], 0.04, rtol=1e-12)
        np.testing.assert_array_equal(out["specular"], 0.0)
        np.testing.assert_allclose(out["composite"], 0.04 + 1.6 / math.pi, rtol=1e-12)
        assert out["shadow"] == 1.0 and out["mask"] == 2


def test_lambert_cosine_and_inverse_square():
    # Light (0, 0, 5), plane point (2, 0, 0): d^2 = 29, n.l = 5/sqrt(29);
    # diffuse = 0.8/pi * 8 * 5/29^1.5.
    out = one(Scene().replace(light_position=(0.0, 0.0, 5.0)), (2.0, 0.0, 0.0), (3.0, 0, 2.0))
    np.testing.assert_allclose(out["diffuse"], 0.8 / math.pi * 8 * 5 / 29 ** 1.5, rtol=1e-12)


def test_phong_peak_at_the_mirror_direction():
    # Sphere top x = (0, 0, 1), n = +z; light (1, 0, 2): l = (1, 0, 1)/sqrt2, d^2 = 2,
    # n.l = 1/sqrt2, E = 8/(sqrt2 * 2) = 2 sqrt2. Viewing along r = 2(n.l)n - l =
    # (-1, 0, 1)/sqrt2 gives r.v = 1: specular = k_s (N+2)/(2 pi) E = 0.4*22/(2 pi) * 2 sqrt2.
    scene = Scene().replace(light_position=(1.0, 0.0, 2.0))
    x = np.array([0.0, 0.0, 1.0])
    r = np.array([-1.0, 0.0, 1.0]) / math.sqrt(2.0)
    e = 2.0 * math.sqrt(2.0)
    peak = 0.4 * 22.0 / (2 * math.pi) * e
    out = one(scene, x, x + 3.0 * r)
    np.testing.assert_allclose(out["specular"], peak, rtol=1e-9)
    np.testing.assert_allclose(out["diffuse"], np.array([0.8, 0.7, 0.05]) / math.pi * e,
                               rtol=1e-9)
    # 10 degrees off the mirror direction (rotated about the y axis, still hitting the top):
    # the lobe falls as cos(10 deg)^20.
    a = math.radians(10.0)
    v = np.array([r[0] * math.cos(a) + r[2] * math.sin(a), 0.0,
                  -r[0] * math.sin(a) + r[2] * math.cos(a)])
    off = one(scene, x, x + 3.0 * v)
    np.testing.assert_allclose(off["specular"], peak * math.cos(a) ** 20, rtol=1e-9)


def test_cast_shadow_of_a_light_straight_above():
    # Light (0, 0, 5) above the centre (0, 0, 0.5), r = 0.5, distance D = 4.5: the tangent
    # cone has sin(alpha) = r/D = 1/9, so the shadow on z = 0 is a disc of radius
    # 5 tan(alpha) = 5/sqrt(80) = 0.5590. The distant-light ellipse of `approx` is the disc of
    # radius r = 0.5 (the light is straight above: its rotation is undefined, handled).
    scene = Scene().replace(light_position=(0.0, 0.0, 5.0))
    # seen from low and radially outside, so that the ray passes under the sphere's bulge
    eye = (3.0 * math.cos(2.0), 3.0 * math.sin(2.0), 0.8)
    for rad, exact_lit, approx_lit in ((0.3, 0, 0), (0.49, 0, 0), (0.53, 0, 1), (0.55, 0, 1),
                                       (0.57, 1, 1), (1.0, 1, 1)):
        p = (rad * math.cos(2.0), rad * math.sin(2.0), 0.0)
        ex, ap = one(scene, p, eye), one(scene, p, eye, method="approx")
        assert ex["mask"] == 2 and ap["mask"] == 2
        assert ex["shadow"] == exact_lit, rad
        assert ap["shadow"] == approx_lit, rad
        if not exact_lit:  # in shadow only the ambient term is left
            np.testing.assert_array_equal(ex["diffuse"], 0.0)
            np.testing.assert_allclose(ex["composite"], 0.04, rtol=1e-12)


def test_sphere_self_shadow():
    # Light (0, 2.5, 1.5): the sphere point facing -y, (0, -0.5, 0.5), has n.l < 0.
    scene = Scene()
    out = one(scene, (0.0, -0.5, 0.5), (0.0, -3.0, 0.6))
    assert out["mask"] == 1 and out["shadow"] == 0.0
    np.testing.assert_array_equal(out["diffuse"] + out["specular"], 0.0)
    np.testing.assert_allclose(out["ambient"], np.array([0.8, 0.7, 0.05]) * 0.05, rtol=1e-12)


def test_background_is_black():
    out = one(Scene(), (10.0, 10.0, 3.0), (0.0, 0.0, 3.0))
    assert out["mask"] == 0 and out["shadow"] == 0.0
    np.testing.assert_array_equal(out["composite"], 0.0)


@pytest.mark.parametrize("scene", [Scene(), Scene().replace(light_position=(-1.0, 0.5, 2.5),
                                                            sphere_center=(0.4, -0.3, 0.7))])
def test_exact_image_matches_independent_closed_form(scene):
    """Whole k = 3 image against ``reference/closed_form.py`` (float64): equal to 1e-9 except
    where a sub-sample sits on a silhouette or a shadow edge (float rounding decides)."""
    truth = cf.render(scene, CAM, 3)
    o, d = CAM.rays(3)
    out = relight.relight(scene, o, d, supersample=3)
    for c in relight.COMPONENTS:
        err = np.abs(np.asarray(out[c], np.float64) - truth[c])
        # one flipped sub-sample of 9 moves a pixel by at most ~1/9 of its value
        assert np.mean(err > 1e-9) < 0.002, c
    np.testing.assert_array_equal(out["mask"], truth["mask"])


# -- geometry from depth --------------------------------------------------------------------
def test_depth_geometry_reproduces_analytic():
    """Given the exact depth (what an oracle render holds), `exact` decides the region from
    depth and snaps onto the shape: the result is the analytic one."""
    scene = Scene()
    o, d = CAM.rays(2)
    depth = cf.shade_rays(scene, o, d)["depth"]
    a = relight.relight(scene, o, d, supersample=2)
    b = relight.relight(scene, o, d, depth=depth, supersample=2)
    for c in relight.OUTPUTS:
        np.testing.assert_allclose(b[c], a[c], rtol=0, atol=1e-9, err_msg=c)


def test_depth_snapping_and_opacity():
    # A depth 3% long still snaps onto the sphere; opacity < 0.5 or depth 0 is background.
    scene = Scene()
    o, d = ray_to((0.0, -0.5, 0.5), (0.0, -3.0, 0.6))
    t = cf.trace(scene, o, d)["t"]
    ref = relight.relight(scene, o, d)
    got = relight.relight(scene, o, d, depth=t * 1.03)
    np.testing.assert_allclose(got["composite"], ref["composite"], rtol=1e-12)
    bg = relight.relight(scene, o, d, depth=t, opacity=np.array([0.4]))
    assert bg["mask"][0] == 0 and np.all(bg["composite"] == 0)
    assert relight.relight(scene, o, d, depth=np.zeros(1))["mask"][0] == 0


# -- supersampling, kinds and dtypes -------------------------------------------------------------
def test_supersample_is_the_box_average_of_the_subsample_rays():
    scene = Scene()
    o, d = CAM.rays(4)
    fine = relight.relight(scene, o.reshape(-1, 3), d.reshape(-1, 3))  # any (..., 3) batch
    coarse = relight.relight(scene, o, d, supersample=4)
    for c in relight.COMPONENTS:
        want = box_downsample(np.asarray(fine[c]).reshape(o.shape[:2] + fine[c].shape[1:]), 4)
        np.testing.assert_allclose(coarse[c], want, rtol=0, atol=1e-12, err_msg=c)


def test_mask_is_the_pixel_centre_ray_for_odd_k():
    scene = Scene()
    o1, d1 = CAM.rays(1)
    o3, d3 = CAM.rays(3)
    np.testing.assert_array_equal(relight.relight(scene, o3, d3, supersample=3)["mask"],
                                  relight.relight(scene, o1, d1)["mask"])


def test_numpy_torch_parity():
    torch = pytest.importorskip("torch")
    scene = Scene()
    o, d = CAM.rays(2, dtype=np.float32)
    depth = cf.shade_rays(scene, o.astype(np.float64), d.astype(np.float64))["depth"]
    for kw in ({}, {"depth": depth.astype(np.float32)}):
        a = relight.relight(scene, o, d, supersample=2, method="approx", **kw)
        tkw = {k: torch.from_numpy(v) for k, v in kw.items()}
        b = relight.relight(scene, torch.from_numpy(o), torch.from_numpy(d), supersample=2,
                            method="approx", **tkw)
        for c in relight.OUTPUTS:
            assert isinstance(b[c], torch.Tensor) and b[c].device.type == "cpu"
            assert b[c].shape == a[c].shape
            np.testing.assert_array_equal(b[c].numpy(), a[c], err_msg=c)
        assert b["composite"].dtype == torch.float32
    b64 = relight.relight(scene, torch.from_numpy(o).double(), torch.from_numpy(d).double())
    assert b64["composite"].dtype == torch.float64


def test_float32_agrees_with_float64():
    scene = Scene()
    o, d = CAM.rays(3)
    a = relight.relight(scene, o, d, supersample=3)
    b = relight.relight(scene, o.astype(np.float32), d.astype(np.float32), supersample=3)
    assert a["composite"].dtype == np.float64 and b["composite"].dtype == np.float32
    for c in relight.COMPONENTS:
        err = np.abs(a[c] - b[c])
        # float32 rounding (relative 1e-6 of values up to ~1); a handful of pixels where a
        # sub-sample on an edge flips
        assert np.mean(err > 1e-5) < 0.003, c


def test_output_shapes_follow_the_input():
    scene = Scene()
    o, d = CAM.rays(1)
    batch = d[:6, :4].reshape(2, 3, 4, 3)
    out = relight.relight(scene, o[0, 0], batch)  # one (3,) origin broadcasts
    assert out["composite"].shape == (2, 3, 4, 3) and out["shadow"].shape == (2, 3, 4)
    assert out["mask"].dtype == np.uint8
    single = relight.relight(scene, o[0, 0], d[0, 0])  # one (3,) ray: () and (3,) outputs
    assert single["composite"].shape == (3,) and single["shadow"].shape == ()
    assert relight.relight(scene, np.zeros((0, 3)), np.zeros((0, 3)))["composite"].shape == (0, 3)


# -- the contract's bad inputs --------------------------------------------------------------
@pytest.mark.parametrize(("kw", "match"), [
    ({"rays_d": np.zeros((4, 2))}, r"rays_d: expected shape \(\.\.\., 3\)"),
    ({"rays_o": np.zeros((5, 3))}, "rays_o: shape .* does not broadcast"),
    ({"depth": np.ones(3)}, r"depth: expected shape \(4,\)"),
    ({"depth": np.array([1.0, np.nan, 1.0, 1.0])}, "depth: expected finite values"),
    ({"depth": np.array([1.0, 1.0, 1.0, -np.inf])}, "depth: expected finite values"),
    ({"depth": -np.ones(4)}, "depth: expected distances >= 0"),
    ({"opacity": np.ones(4)}, "opacity: given without depth"),
    ({"method": "magic"}, "method: unknown method 'magic'; expected one of approx, exact"),
    ({"supersample": 0}, "supersample: expected a positive integer, got 0"),
    ({"supersample": 2.0}, "supersample: expected a positive integer"),
    ({"supersample": 2}, r"rays_d: with supersample=2 expected \(h\*2, w\*2, 3\)"),
    ({"scene": "scene.toml"}, "scene: expected a core.scene.Scene"),
    ({"rays_d": np.array(["a", "b", "c"])}, "rays_d: expected a numeric array"),
])
def test_bad_input_is_refused(kw, match):
    args = {"scene": Scene(), "rays_o": np.zeros(3), "rays_d": np.tile([0.0, 0.0, -1.0], (4, 1))}
    args.update(kw)
    scene, o, d = args.pop("scene"), args.pop("rays_o"), args.pop("rays_d")
    with pytest.raises(ValueError, match=match):
        relight.relight(scene, o, d, **args)


def test_the_input_scan_is_numpys_checks_in_one_pass():
    from relight.checks import finite_range

    rng = np.random.default_rng(2)
    x = rng.normal(size=(301, 257, 3))  # more values than blocks: every block has work
    assert finite_range(x) == (True, x.min(), x.max())
    assert finite_range(x.astype(np.float32)) == (True, x.astype(np.float32).min(),
                                                   x.astype(np.float32).max())
    assert finite_range(np.zeros(0)) == (True, np.inf, -np.inf)
    # the twins: one bad value anywhere (here the last of the last block) is found
    for bad in (np.nan, np.inf, -np.inf):
        y = x.copy()
        y[-1, -1, -1] = bad
        fin = y[np.isfinite(y)]
        assert finite_range(y) == (False, fin.min(), fin.max())
    # one band or several (big inputs on every thread, small ones on one): the same answer
    from core.threads import over_rows
    from relight.checks import _scan

    flat = y.reshape(-1)
    for threads in (1, 2, 3):
        parts = over_rows(_scan, flat.size, (flat,), (1,), threads=threads)
        assert len(parts) == (1 if threads == 1 else 2 * threads)
        assert (sum(p[0] for p in parts), min(p[1] for p in parts),
                max(p[2] for p in parts)) == (1, fin.min(), fin.max())


def test_odd_shaped_grid_is_refused_for_supersampling():
    o, d = CAM.rays(1)
    with pytest.raises(ValueError, match="with supersample=3 expected"):
        relight.relight(Scene(), o, d, supersample=3)  # 40 x 48 is not a multiple of 3
