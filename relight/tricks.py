"""The 2022 report's geometric decisions, as precomputed constants and compiled tests.

- view cone: a ray from o hits the sphere iff d.(c - o)/|c - o| > sqrt(1 - r^2/|c - o|^2)
  (exact for a sphere: the cone of rays tangent to it).
- terminator plane: the plane through the circle where rays from the light touch the
  sphere; signed distance n_L.(x - c) - r^2/|p_L - c| with n_L = (p_L - c)/|p_L - c|,
  positive on the lit side; the report softened it with sigmoid(20 * distance).
- shadow ellipse: the sphere's shadow on the plane for a DISTANT light along n_L, an ellipse
  centred at the shadow of the sphere's centre, c - n_L (c_z - h)/n_Lz, semi-minor r across
  the light's azimuth, semi-major r/n_Lz along it; the report mapped it to a circle by a
  translation, a rotation and a scale, which is what `in_ellipse` computes.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from core.scene import Scene
from relight.intersect import plane_t, sphere_t
from relight.jit import SCALAR
from relight.params import ANALYTIC, CX, CY, CZ, EPS, ONE, ZERO, R

MIN_SIN = 1e-2  # light elevation (sine, seen from the centre) below which the ellipse is capped
STEEPNESS = 20.0  # the report's sigmoid steepness


def terminator(scene: Scene) -> tuple[np.ndarray, float]:
    """(n_L (3,), offset): the terminator plane is n_L.(x - c) = offset."""
    c = np.asarray(scene.sphere.center)
    v = np.asarray(scene.light.position) - c
    dist = float(np.linalg.norm(v))
    return v / dist, scene.sphere.radius ** 2 / dist


def ellipse(scene: Scene) -> tuple[float, float, float, float, float, float]:
    """(ex, ey, ax, ay, semi_major, semi_minor) of the distant-light shadow ellipse.

    (ax, ay) is the unit major axis (the light's azimuth from the centre); straight above the
    centre the azimuth is undefined and the ellipse a circle, so (1, 0) is used. A light at or
    below the centre's height (no distant-light shadow) is capped at elevation sine MIN_SIN,
    which keeps every value finite: a long strip away from the light.
    """
    n, _ = terminator(scene)
    c, r, h = scene.sphere.center, scene.sphere.radius, scene.plane.height
    sin_e = max(float(n[2]), MIN_SIN)
    hxy = math.hypot(n[0], n[1])
    ax, ay = (n[0] / hxy, n[1] / hxy) if hxy > 1e-9 else (1.0, 0.0)
    # the ray from c along -n reaches z = h after (c_z - h)/n_z; along its horizontal part
    # that is (c_z - h) * cot(elevation)
    run = (c[2] - h) * math.sqrt(max(1.0 - sin_e * sin_e, 0.0)) / sin_e
    return c[0] - ax * run, c[1] - ay * run, ax, ay, r / sin_e, r


@njit(**SCALAR)
def in_view_cone(ox, oy, oz, dx, dy, dz, prm):
    """The report's sphere-membership test for the ray (o, unit d)."""
    cx, cy, cz = prm[CX] - ox, prm[CY] - oy, prm[CZ] - oz
    p2 = cx * cx + cy * cy + cz * cz
    r2 = prm[R] * prm[R]
    if p2 <= r2:  # inside the sphere: every ray hits it
        return True
    cos_view = (cx * dx + cy * dy + cz * dz) / math.sqrt(p2)
    return cos_view > 0.0 and cos_view * cos_view > prm[ONE] - r2 / p2


@njit(**SCALAR)
def sigmoid(x, prm):
    return prm[ONE] / (prm[ONE] + math.exp(-x))


@njit(**SCALAR)
def in_ellipse(px, py, ex, ey, ax, ay, inv_major, inv_minor):
    """True if the plane point (px, py) lies in the ellipse (translate, rotate, scale)."""
    ux, uy = px - ex, py - ey
    u = (ux * ax + uy * ay) * inv_major
    w = (uy * ax - ux * ay) * inv_minor
    return u * u + w * w <= 1.0


@njit(**SCALAR)
def cone_hit(ox, oy, oz, dx, dy, dz, mode, t_in, a_in, prm):
    """(cone, t): the view-cone decision and the distance to the surface point, t <= 0 for
    background. With depth (``mode`` not ANALYTIC) t is the depth (0 where opacity < 0.5 or
    depth <= 0); without, the exact hit (the sphere's, or its closest approach where rounding
    at the silhouette misses it, inside the cone; the plane's outside)."""
    cone = in_view_cone(ox, oy, oz, dx, dy, dz, prm)
    if mode != ANALYTIC:
        if a_in < 0.5 or not t_in > 0.0:
            return cone, prm[ZERO]
        return cone, t_in
    if cone:
        t = sphere_t(ox, oy, oz, dx, dy, dz, prm)
        if t <= 0.0:
            t = max((prm[CX] - ox) * dx + (prm[CY] - oy) * dy + (prm[CZ] - oz) * dz, prm[EPS])
        return cone, t
    return cone, plane_t(ox, oy, oz, dx, dy, dz, prm)
