"""Depth priors of ``exact`` (DESIGN.md "Methods"): ``centre`` and ``none`` against the closed
form, each floor with a negative twin, and the inputs ``none`` needs, checked.

What each path is given: the exact closed-form depth (float32, what an oracle render holds),
and for ``none`` the closed-form normal, the object ids (the reference's mask) and the 0/1
transmittance of the shadow segment through the sphere (its own surface included). From
those ``none`` must reproduce ``exact`` from analytic geometry; normals turned by 10 degrees,
or depth 5% long, must not.
"""

from __future__ import annotations

import numpy as np
import pytest
from perturb import turn
from skimage.metrics import peak_signal_noise_ratio

import relight
from core.cameras import Camera, look_at
from core.imageio import srgb_encode
from core.scene import Scene
from reference import closed_form as cf

K = 2
CAMS = [Camera(look_at((2.8, -2.0, 2.2), (0.0, 0.0, 0.3)), 64, 64, name="oblique"),
        Camera(look_at((-1.5, 3.2, 1.2), (0.0, 0.0, 0.4)), 64, 48, name="low")]
SCENES = {"default": Scene(),
          "moved": Scene().replace(light_position=(1.5, -1.0, 2.0))}
# From exact inputs only float32 rounding is left: measured worst component 132.0 dB (none)
# and 132.0 dB (centre) over both views and scenes (shapes: 160+ dB). The floors sit 30 dB
# under that; a perturbed input must fall below BITES_DB, the least a path fed the truth
# must reach (measured: normals turned 10 degrees 21.9-27.0 dB, depth +5% 29.8-33.3 dB with
# none and 15.1-18.5 dB with centre, while the snap keeps 48.2-59.2 dB).
NONE_DB = 100.0
CENTRE_DB = 100.0
BITES_DB = 50.0
SHADED = ("composite", "diffuse", "specular", "shadow")


def psnr(ref, test, component: str) -> float:
    f = (lambda x: np.asarray(x, np.float64)) if component == "shadow" else srgb_encode
    a, b = f(np.asarray(ref)), f(np.asarray(test))
    if np.array_equal(a, b):
        return float("inf")
    return float(peak_signal_noise_ratio(a, b, data_range=1.0))


def visibility(scene: Scene, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(...) 0/1: the segment from the first hit to the light misses the sphere (1 where
    nothing is hit), the transmittance prior ``none`` takes: V of the contract (as
    `closed_form.shade_rays` computes it) on the plane, and on the sphere its own surface
    (0 where the point faces away from the light, which the segment then enters)."""
    g = cf.trace(scene, o, d)
    to_light = np.asarray(scene.light.position) - g["x"]
    dist = np.linalg.norm(to_light, axis=-1)
    t = cf.intersect_sphere(g["x"], to_light / dist[..., None], scene.sphere.center,
                            scene.sphere.radius, t_min=1e-6)
    return np.where((g["mask"] > 0) & (t < dist), 0.0, 1.0)


def exact_inputs(scene: Scene, cam: Camera) -> dict[str, np.ndarray]:
    o, d = cam.rays(K)
    g = cf.shade_rays(scene, o, d)
    return {"depth": g["depth"].astype(np.float32), "normal": g["normal"].astype(np.float32),
            "labels": g["mask"].astype(np.uint8),
            "visibility": visibility(scene, o, d).astype(np.float32)}


def worst(scene, cam, **kw) -> tuple[float, str]:
    o, d = cam.rays(K, dtype=np.float32)
    want = relight.relight(scene, o, d, supersample=K)
    got = relight.relight(scene, o, d, supersample=K, **kw)
    return min((psnr(want[c], got[c], c), c) for c in SHADED)


@pytest.mark.parametrize("scene_name", SCENES)
def test_none_from_exact_inputs_is_exact(scene_name):
    scene = SCENES[scene_name]
    for cam in CAMS:
        db, comp = worst(scene, cam, prior="none", **exact_inputs(scene, cam))
        assert db >= NONE_DB, (cam.name, comp, db)


@pytest.mark.parametrize("change", ["normal", "depth"])
def test_none_floor_bites(change):
    scene = SCENES["default"]
    for cam in CAMS:
        kw = exact_inputs(scene, cam)
        if change == "normal":
            kw["normal"] = turn(kw["normal"], 10.0)
        else:
            kw["depth"] = kw["depth"] * np.float32(1.05)
        db, comp = worst(scene, cam, prior="none", **kw)
        assert db < BITES_DB, (cam.name, comp, db)


@pytest.mark.parametrize("scene_name", SCENES)
def test_centre_from_exact_depth(scene_name):
    scene = SCENES[scene_name]
    for cam in CAMS:
        db, comp = worst(scene, cam, prior="centre", depth=exact_inputs(scene, cam)["depth"])
        assert db >= CENTRE_DB, (cam.name, comp, db)


def test_centre_floor_bites():
    scene = SCENES["default"]
    for cam in CAMS:
        depth = exact_inputs(scene, cam)["depth"] * np.float32(1.05)
        db, comp = worst(scene, cam, prior="centre", depth=depth)
        assert db < BITES_DB, (cam.name, comp, db)
        # the control: the snap ignores where the depth point is (it keeps the silhouette)
        db_shapes, _ = worst(scene, cam, prior="shapes", depth=depth)
        assert db_shapes > db, (cam.name, db_shapes, db)


def test_none_soft_visibility_scales_e_and_is_the_shadow():
    scene = SCENES["default"]
    cam = CAMS[0]
    o, d = cam.rays(1, dtype=np.float32)
    g = cf.shade_rays(scene, o, d)
    kw = {"depth": g["depth"].astype(np.float32), "normal": g["normal"].astype(np.float32),
          "labels": g["mask"].astype(np.uint8)}
    full = relight.relight(scene, o, d, prior="none", visibility=np.ones(g["mask"].shape), **kw)
    part = relight.relight(scene, o, d, prior="none",
                           visibility=np.full(g["mask"].shape, 0.3), **kw)
    lit = np.sum(g["normal"] * (np.asarray(scene.light.position) - cf.trace(scene, o, d)["x"]),
                 axis=-1) > 0
    lit &= g["mask"] > 0
    np.testing.assert_allclose(part["shadow"], np.where(lit, 0.3, 0.0), atol=1e-7)
    for c in ("diffuse", "specular"):
        np.testing.assert_allclose(part[c], 0.3 * full[c], rtol=1e-5, atol=1e-9)
    np.testing.assert_array_equal(part["ambient"], full["ambient"])
    np.testing.assert_array_equal(part["mask"], g["mask"])


def test_none_lit_where_the_light_arrives_whatever_the_normal():
    """A plane normal tilted away from the light (a field's normal near the horizon): lit in
    ``shadow`` where the visibility is above ``VISIBLE_LIT``, with no diffuse light (E is
    max(0, n.l)); below it the sign test holds and the point is dark. The twin: the same
    normals with the visibility just under the threshold stay unlit."""
    from relight.methods.exact import VISIBLE_LIT

    scene = SCENES["moved"]
    cam = CAMS[0]
    o, d = cam.rays(1, dtype=np.float32)
    g = cf.shade_rays(scene, o, d)
    plane = g["mask"] == 2
    x = cf.trace(scene, o, d)["x"]
    to_l = np.asarray(scene.light.position) - x
    to_l /= np.linalg.norm(to_l, axis=-1, keepdims=True)
    away = g["normal"] - 2.0 * np.sum(g["normal"] * to_l, -1, keepdims=True) * to_l
    away = np.where(plane[..., None], away, g["normal"]).astype(np.float32)  # n.l < 0 on the plane
    kw = {"depth": g["depth"].astype(np.float32), "normal": away,
          "labels": g["mask"].astype(np.uint8)}
    for v, want in ((1.0, 1.0), (0.995, 0.995), (VISIBLE_LIT - 0.005, 0.0), (0.5, 0.0)):
        out = relight.relight(scene, o, d, prior="none",
                              visibility=np.full(g["mask"].shape, v, np.float32), **kw)
        np.testing.assert_allclose(out["shadow"][plane], want, atol=1e-6, err_msg=str(v))
        assert not np.any(out["diffuse"][plane]), v


def test_none_material_comes_from_the_label():
    """The labels pick the material row: every hit pixel called the plane (2) has the
    plane's Lambertian albedo and no highlight; called 0 it is background."""
    scene = SCENES["default"]
    cam = CAMS[0]
    o, d = cam.rays(1, dtype=np.float32)
    g = cf.shade_rays(scene, o, d)
    base = {"depth": g["depth"].astype(np.float32), "normal": g["normal"].astype(np.float32),
            "visibility": np.ones(g["mask"].shape, np.float32)}
    hit = g["mask"] > 0
    plane = relight.relight(scene, o, d, prior="none", labels=np.where(hit, 2, 0), **base)
    assert np.all(plane["specular"] == 0)
    want = np.where(hit[..., None], np.asarray(scene.plane.albedo) *
                    np.asarray(scene.ambient.radiance), 0.0)
    np.testing.assert_allclose(plane["ambient"], want, rtol=1e-6)
    none = relight.relight(scene, o, d, prior="none", labels=np.zeros(g["mask"].shape), **base)
    assert not np.any(none["composite"]) and not np.any(none["mask"])


def test_prior_inputs_torch_parity():
    torch = pytest.importorskip("torch")
    scene = SCENES["moved"]
    cam = CAMS[1]
    o, d = cam.rays(K, dtype=np.float32)
    kw = exact_inputs(scene, cam)
    kw["visibility"] = (0.25 + 0.75 * kw["visibility"]).astype(np.float32)
    want = relight.relight(scene, o, d, prior="none", supersample=K, **kw)
    got = relight.relight(scene, torch.from_numpy(o), torch.from_numpy(d), prior="none",
                          supersample=K, **{n: torch.from_numpy(v) for n, v in kw.items()})
    for c, v in want.items():
        assert isinstance(got[c], torch.Tensor)
        np.testing.assert_array_equal(got[c].numpy(), v)
    cen = relight.relight(scene, o, d, prior="centre", supersample=K, depth=kw["depth"])
    cen_t = relight.relight(scene, torch.from_numpy(o), torch.from_numpy(d), prior="centre",
                            supersample=K, depth=torch.from_numpy(kw["depth"]))
    np.testing.assert_array_equal(cen_t["composite"].numpy(), cen["composite"])


def test_prior_inputs_batch_shapes():
    """Any (..., 3) batch: the inputs follow rays_d's leading shape."""
    scene = SCENES["default"]
    kw = exact_inputs(scene, CAMS[0])  # at the (h*K, w*K) sub-samples
    o, d = CAMS[0].rays(K)
    img = relight.relight(scene, o, d, prior="none", **kw)
    flat = {n: v.reshape(-1, *v.shape[2:]) for n, v in kw.items()}
    got = relight.relight(scene, o.reshape(-1, 3), d.reshape(-1, 3), prior="none", **flat)
    for c, v in img.items():
        np.testing.assert_array_equal(got[c], v.reshape(-1, *v.shape[2:]))


@pytest.mark.parametrize(("kw", "message"), [
    ({"prior": "centre"}, "prior: 'centre' applies to geometry from depth"),
    ({"prior": "sphere", "depth": 1}, "prior: unknown prior 'sphere'"),
    ({"prior": "none", "depth": 1, "labels": 1, "visibility": 1}, "normal: prior 'none' needs"),
    ({"prior": "none", "depth": 1, "normal": 1, "visibility": 1}, "labels: prior 'none' needs"),
    ({"prior": "none", "depth": 1, "normal": 1, "labels": 1}, "visibility: prior 'none' needs"),
    ({"prior": "centre", "depth": 1, "normal": 1}, "normal: used only with depth and prior"),
    ({"depth": 1, "visibility": 1}, "visibility: used only with depth and prior"),
    ({"prior": "centre", "depth": 1, "method": "approx"}, "prior: method 'approx' implements"),
    ({"prior": "none", "depth": 1, "normal": 1, "labels": 7, "visibility": 1},
     "labels: object id 7 is not in the scene"),
    ({"prior": "none", "depth": 1, "normal": 1, "labels": 1.5, "visibility": 1},
     "labels: expected integer object ids"),
    ({"prior": "none", "depth": 1, "normal": 1, "labels": 1, "visibility": 1.2},
     "visibility: expected values in [0, 1]"),
    ({"prior": "none", "depth": 1, "normal": "n", "labels": 1, "visibility": 1},
     "normal: expected shape"),
])
def test_prior_bad_input(kw, message):
    o, d = CAMS[0].rays(1)
    shapes = {"depth": (64, 64), "visibility": (64, 64), "labels": (64, 64),
              "normal": (64, 64, 3)}
    args = {}
    for name, v in kw.items():
        if name in shapes and not isinstance(v, str):
            args[name] = np.full(shapes[name], v)
        elif name == "normal":
            args[name] = np.ones((64, 64))
        else:
            args[name] = v
    with pytest.raises(ValueError) as e:
        relight.relight(Scene(), o, d, **args)
    assert str(e.value).startswith(message), str(e.value)
