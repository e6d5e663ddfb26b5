"""``approx``: the report's geometric tricks feeding the contract's physical shading.

Per sub-sample ray (decisions from `relight.tricks`):
- background: opacity < 0.5 or depth <= 0 (with depth); without depth (analytic) the exact
  intersections supply it, and the depth, so the error is that of the tricks alone.
- region: sphere if the ray is in the view cone, else plane.
- point: o + depth d; sphere normal normalise(p - c), plane normal +z.
- visibility: sphere, sigmoid(20 * signed distance to the terminator plane); plane, 0 inside
  the distant-light shadow ellipse, else 1.
- shading: `relight.shading.shade` (E = I max(0, n.l)/d^2 * visibility, Lambert + Phong).
``shadow`` holds that visibility on the sphere (the trick's own soft estimate, also where
n.l <= 0) and 0/1 on the plane. Its domain: a distant light above the sphere's top
(`domain_warnings`); outside it the output stays finite, only less accurate.
Defined for one sphere on the plane only: the view cone, the terminator plane and the shadow
ellipse are those of the single known sphere, and no such trick exists for a second sphere
or a mesh, so any other scene is refused (ValueError naming ``scene``; the CLI exits 2)
rather than silently shaded as if it held one sphere (a warning would still be wrong output).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from core.scene import Scene
from relight.jit import SCALAR, SHADE_KERNEL
from relight.methods.base import KernelMethod
from relight.params import CX, CY, CZ, N_BASE, ONE, ZERO, pack
from relight.shading import PLANE, SPHERE, shade, sphere_normal, to_light
from relight.tricks import (
    STEEPNESS,
    cone_hit,
    ellipse,
    in_ellipse,
    sigmoid,
    terminator,
)

# extra parameters after the scene's
TNX, TNY, TNZ, TOFF, STEEP = N_BASE, N_BASE + 1, N_BASE + 2, N_BASE + 3, N_BASE + 4
EX, EY, EAX, EAY, EINV_MAJ, EINV_MIN = (N_BASE + 5 + i for i in range(6))

MAGNIFICATION_TOL = 1.05  # point-light shadow larger than the distant ellipse by > 5%


def params(scene: Scene, dtype, rays_d=None) -> np.ndarray:
    n, off = terminator(scene)
    ex, ey, ax, ay, major, minor = ellipse(scene)
    return pack(scene, dtype, [*n, off, STEEPNESS, ex, ey, ax, ay, 1.0 / major, 1.0 / minor])


def domain_warnings(scene: Scene) -> list[str]:
    """Where ``scene`` leaves the domain of the shadow ellipse (a distant light above the
    sphere's top). Empty inside it."""
    c, r = np.asarray(scene.sphere.center), scene.sphere.radius
    lp = np.asarray(scene.light.position)
    top = c[2] + r
    out = []
    if lp[2] <= top:
        out.append(f"approx: light.position z = {lp[2]:g} is at or below the sphere's top "
                   f"(z = {top:g}): the true shadow is unbounded, not the ellipse used")
        return out
    ex, ey, *_ = ellipse(scene)
    dist = float(np.linalg.norm(lp - c))
    mag = float(np.linalg.norm(lp - (ex, ey, scene.plane.height))) / math.sqrt(dist ** 2 - r * r)
    if mag > MAGNIFICATION_TOL:
        out.append(f"approx: light not distant: the point light's shadow is {mag:.2f}x the "
                   f"size of the distant-light ellipse (tolerance {MAGNIFICATION_TOL})")
    return out


@njit(**SCALAR)
def sample(ox, oy, oz, dx, dy, dz, mode, t_in, a_in, nx, ny, nz, label, vis, prm):
    """One sub-sample: (region, ambient rgb, diffuse rgb, specular rgb, lit)."""
    z = prm[ZERO]
    cone, t = cone_hit(ox, oy, oz, dx, dy, dz, mode, t_in, a_in, prm)
    if not t > 0.0:
        return 0, z, z, z, z, z, z, z, z, z, z
    px, py, pz = ox + t * dx, oy + t * dy, oz + t * dz
    lx, ly, lz, dist, inv_d2 = to_light(px, py, pz, prm)
    if cone:
        region = SPHERE
        nx, ny, nz = sphere_normal(px, py, pz, prm)
        sd = (prm[TNX] * (px - prm[CX]) + prm[TNY] * (py - prm[CY])
              + prm[TNZ] * (pz - prm[CZ]) - prm[TOFF])
        vis = sigmoid(prm[STEEP] * sd, prm)
    else:
        region = PLANE
        nx, ny, nz = z, z, prm[ONE]
        vis = prm[ONE]
        if in_ellipse(px, py, prm[EX], prm[EY], prm[EAX], prm[EAY], prm[EINV_MAJ],
                      prm[EINV_MIN]):
            vis = z
    ar, ag, ab, fr, fg, fb, sr, sg, sb, lit = shade(region, nx, ny, nz, -dx, -dy, -dz,
                                                    lx, ly, lz, inv_d2, vis, prm)
    return region, ar, ag, ab, fr, fg, fb, sr, sg, sb, vis


METHOD = KernelMethod(
    name="approx",
    sample=sample,
    options=SHADE_KERNEL,  # relight.jit: the same bits compiled or loaded from the cache
    params=params,
    domain_warnings=domain_warnings,
    summary="the report's tricks (view cone, terminator sigmoid, shadow ellipse) with "
            "physical shading",
    albedo_linear=True,
)
