"""Ray and segment tests against the scene's two shapes, as compiled scalar functions.

Scalar numba functions (called from the method kernels): every argument is one float of the
kernel's dtype, ``prm`` is `relight.params.pack`'s array. Directions are unit length.
"""

from __future__ import annotations

import math

from numba import njit

from relight.jit import SCALAR
from relight.params import CX, CY, CZ, EPS, ONE, PE, PH, UNIT_TOL, R


@njit(**SCALAR)
def unit(dx, dy, dz, prm):
    """d normalised; left as it is when already unit to within UNIT_TOL (camera rays are),
    which spares the per-ray square root and division (20% of the `exact` kernel)."""
    n2 = dx * dx + dy * dy + dz * dz
    if abs(n2 - prm[ONE]) <= prm[UNIT_TOL]:
        return dx, dy, dz
    inv = prm[ONE] / math.sqrt(n2)
    return dx * inv, dy * inv, dz * inv


@njit(**SCALAR)
def sphere_t(ox, oy, oz, dx, dy, dz, prm):
    """Distance to the first sphere hit along the ray, or -1 if none.

    Uses the perpendicular-distance form of the discriminant (r^2 - |q|^2, q the offset of the
    closest approach), which keeps float32 accurate at a distance of many radii.
    """
    ocx, ocy, ocz = ox - prm[CX], oy - prm[CY], oz - prm[CZ]
    b = ocx * dx + ocy * dy + ocz * dz
    qx, qy, qz = ocx - b * dx, ocy - b * dy, ocz - b * dz
    disc = prm[R] * prm[R] - (qx * qx + qy * qy + qz * qz)
    if disc < 0.0:
        return -prm[ONE]
    s = math.sqrt(disc)
    t = -b - s
    if t > prm[EPS]:
        return t
    t = -b + s  # origin inside the sphere
    if t > prm[EPS]:
        return t
    return -prm[ONE]


@njit(**SCALAR)
def plane_t(ox, oy, oz, dx, dy, dz, prm):
    """Distance to the square plane (half side ``extent``) along the ray, or -1 if none."""
    if dz == 0.0:
        return -prm[ONE]
    t = (prm[PH] - oz) / dz
    if t <= prm[EPS]:
        return -prm[ONE]
    x, y = ox + t * dx, oy + t * dy
    if abs(x) > prm[PE] or abs(y) > prm[PE]:
        return -prm[ONE]
    return t


@njit(**SCALAR)
def segment_blocked(px, py, pz, lx, ly, lz, dist, prm):
    """True if the segment from p along unit l, length dist, meets the sphere; p and the
    segment's end (the light) both outside it.

    With both ends outside, the segment meets the sphere iff the line does (r^2 > |q|^2, q
    the offset of the closest approach) and the closest approach, at -b = (c - p).l, lies
    strictly between the ends: no square root needed.
    """
    ocx, ocy, ocz = px - prm[CX], py - prm[CY], pz - prm[CZ]
    b = ocx * lx + ocy * ly + ocz * lz
    if b >= 0.0 or -b >= dist:
        return False
    qx, qy, qz = ocx - b * lx, ocy - b * ly, ocz - b * lz
    return prm[R] * prm[R] - (qx * qx + qy * qy + qz * qz) > 0.0
