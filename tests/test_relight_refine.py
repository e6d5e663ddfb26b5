"""`relight.refine`: normals refined by the capture's shading, on a sphere whose colour is the
contract's shading model (numpy here, independent of the kernel). Each floor has a twin."""

from __future__ import annotations

import numpy as np
import pytest

from core.cameras import Camera, look_at
from core.scene import Scene
from relight.refine import refine_normals


def _shade(scene: Scene, p, n, v):
    """Linear radiance (N, 3) of the sphere at points p, normals n, view v (unit, to the eye),
    unshadowed (DESIGN.md's model)."""
    sp, li = scene.sphere, scene.light
    to = np.asarray(li.position) - p
    d2 = (to ** 2).sum(-1)
    l = to / np.sqrt(d2)[:, None]
    ndl = np.maximum((n * l).sum(-1), 0.0)
    r = 2 * ndl[:, None] * n - l
    lobe = sp.specular * (sp.shininess + 2) / (2 * np.pi) * np.maximum(
        (r * v).sum(-1), 0.0) ** sp.shininess
    e = np.asarray(li.intensity) * (ndl / d2)[:, None]
    rho = np.asarray(sp.albedo)
    return rho * np.asarray(scene.ambient.radiance) + (rho / np.pi + lobe[:, None]) * e


def _turn(n, deg, seed):
    """Each unit normal turned by ``deg`` degrees about a random axis normal to it."""
    g = np.random.default_rng(seed)
    a = np.cross(n, g.normal(size=n.shape))
    a /= np.linalg.norm(a, axis=-1, keepdims=True)
    t = np.radians(deg)
    return n * np.cos(t) + np.cross(a, n) * np.sin(t)


def _sphere_view(scene: Scene):
    """Points, true normals, view directions of the lit sphere seen by one camera."""
    sp = scene.sphere
    cam = Camera(look_at([0.3, 2.6, 1.6], list(sp.center)), 64, 64, 0.45, "t")
    o, d = cam.rays(1)
    o, d = o.reshape(-1, 3).astype(np.float64), d.reshape(-1, 3).astype(np.float64)
    oc = o - np.asarray(sp.center)
    b = (oc * d).sum(-1)
    disc = b * b - ((oc * oc).sum(-1) - sp.radius ** 2)
    hit = disc > 0
    t = -b[hit] - np.sqrt(disc[hit])
    p = o[hit] + t[:, None] * d[hit]
    n = (p - np.asarray(sp.center)) / sp.radius
    l = np.asarray(scene.light.position) - p
    lit = (n * l).sum(-1) > 0.05 * np.linalg.norm(l, axis=-1)
    return p[lit], n[lit], -d[hit][lit]


def _angle(a, b):
    return np.degrees(np.arccos(np.clip((a * b).sum(-1), -1, 1)))


def test_refinement_recovers_turned_normals_from_the_shading():
    scene = Scene()
    p, n, v = _sphere_view(scene)
    assert len(p) > 500
    rgb = _shade(scene, p, n, v)
    n0 = _turn(n, 8.0, seed=0)
    labels = np.ones(len(p), np.uint8)
    got = refine_normals(n0, p, v, labels, rgb, np.ones(len(p)), scene)
    before, after = _angle(n0, n), _angle(got, n)
    enc = [np.abs(_shade(scene, p, m, v) ** (1 / 2.2) - rgb ** (1 / 2.2)).mean()
           for m in (n0, got)]
    # the refined normals give the capture's colour back ...
    assert enc[1] < 0.08 * enc[0], enc  # measured 0.032
    # ... so n.l is right (the diffuse term fixes one of a normal's two degrees of freedom;
    # the highlight the other, up to a mirror pair, which the weight picks from)
    to = np.asarray(scene.light.position) - p
    l = to / np.linalg.norm(to, axis=-1, keepdims=True)
    ndl = [np.abs(((m - n) * l).sum(-1)).mean() for m in (n0, got)]
    assert ndl[1] < 0.15 * ndl[0], ndl  # measured 0.090
    assert after.mean() < 0.75 * before.mean(), (before.mean(), after.mean())
    # twin: the same fit against a capture light that was not the one used bends them wrong
    wrong = scene.replace(light_position=(-2.0, 1.5, 2.5))
    bad = _angle(refine_normals(n0, p, v, labels, rgb, np.ones(len(p)), wrong), n)
    assert bad.mean() > 1.5 * before.mean(), (bad.mean(), before.mean())  # 21.6 against 8
    # pixels with no label are left as they are
    none = refine_normals(n0, p, v, np.zeros(len(p), np.uint8), rgb, np.ones(len(p)), scene)
    assert np.allclose(none, n0, atol=1e-6)


@pytest.mark.parametrize("change, field", [
    ({"capture": "scene.toml"}, "capture"),
    ({"weight": 0.0}, "weight"),
    ({"iters": -1}, "iters"),
    ({"rgb": np.zeros((4, 2))}, "rgb"),
    ({"point": np.full((4, 3), np.nan)}, "point"),
    ({"labels": np.zeros(5)}, "labels"),
])
def test_bad_input_names_the_field(change, field):
    args = {"normal": np.tile([0.0, 0.0, 1.0], (4, 1)), "point": np.zeros((4, 3)),
            "view": np.tile([0.0, 0.0, 1.0], (4, 1)), "labels": np.ones(4, np.uint8),
            "rgb": np.zeros((4, 3)), "visibility": np.ones(4), "capture": Scene()}
    kw = {k: change.pop(k) for k in ("weight", "iters") if k in change}
    args.update(change)
    with pytest.raises(ValueError, match=f"^{field}:"):
        refine_normals(**args, **kw)
