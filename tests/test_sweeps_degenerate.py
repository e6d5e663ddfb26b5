"""Degenerate but valid scenes give finite images for every method.

The cases are `validation.sweeps.degenerate_cases`: the light straight above the centre, at
the height of the sphere's top, below it, very far, just outside the sphere; a tiny sphere;
a huge Phong exponent; a camera looking straight down, at a grazing angle, level with the
plane. Each is relit from analytic geometry and from a depth map (the closed-form ray
distance, as oracle or NeRF geometry would supply it, with opacity 1 where it hits).
"""

from __future__ import annotations

import numpy as np
import pytest

from core.scene import Scene
from validation.cases import degenerate_cases

METHODS = ("exact", "approx", "stylized")
CASES = degenerate_cases(Scene(), res=24)


def closed_form_depth(scene: Scene, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(h, w) distance to the first hit of the sphere or the finite plane, 0 for none.

    Ray-sphere: t = -b - sqrt(b^2 - c) with b = d.(o - c0), c = |o - c0|^2 - r^2;
    ray-plane: t = (height - o_z) / d_z inside |x|, |y| <= extent.
    """
    c0 = np.asarray(scene.sphere.center)
    oc = o - c0
    b = np.einsum("...i,...i", d, oc)
    disc = b * b - (np.einsum("...i,...i", oc, oc) - scene.sphere.radius ** 2)
    t_s = np.where(disc >= 0, -b - np.sqrt(np.maximum(disc, 0.0)), np.inf)
    t_s = np.where(t_s > 0, t_s, np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_p = (scene.plane.height - o[..., 2]) / d[..., 2]
    p = o + np.nan_to_num(t_p, posinf=0.0, neginf=0.0)[..., None] * d
    inside = (np.abs(p[..., 0]) <= scene.plane.extent) & (np.abs(p[..., 1]) <=
                                                            scene.plane.extent)
    t_p = np.where((t_p > 0) & inside, t_p, np.inf)
    t = np.minimum(t_s, t_p)
    return np.where(np.isfinite(t), t, 0.0)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(("name", "scene", "camera"), CASES, ids=[c[0] for c in CASES])
def test_degenerate_scene_is_finite(name, scene, camera, method):
    import relight

    k = 2
    o, d = camera.rays(k)
    depth = closed_form_depth(scene, o, d)
    for geometry, kw in (("analytic", {}),
                         ("depth", {"depth": depth, "opacity": (depth > 0).astype(float)})):
        out = relight.relight(scene, o, d, method=method, supersample=k, **kw)
        for comp in ("ambient", "diffuse", "specular", "composite", "shadow"):
            img = np.asarray(out[comp])
            assert img.shape[:2] == (camera.h, camera.w)
            bad = int((~np.isfinite(img)).sum())
            assert bad == 0, f"{method}/{geometry} {name}: {bad} non-finite {comp} values"
