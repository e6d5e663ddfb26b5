"""The contract's shading model at one surface point, as a compiled scalar function.

For a point p with unit normal n, unit view direction v (towards the camera), unit light
direction l = (p_L - p)/|p_L - p| with ``inv_d2`` = 1/|p_L - p|^2, and a visibility factor
``vis`` in [0, 1] (1 = the segment to the light is free):
E = I max(0, n.l) inv_d2 vis, r = 2(n.l)n - l,
ambient = rho A, diffuse = rho/pi E, specular = k_s (N+2)/(2 pi) max(0, r.v)^N E (sphere
only; an object whose material has k_s = 0 is Lambertian). ``lit`` is ``vis`` where
n.l > 0, else 0: the per-sample ``shadow`` value (the lit fraction; soft where vis is).
"""

from __future__ import annotations

import math

from numba import njit

from relight.jit import SCALAR
from relight.params import (
    AB,
    AG,
    AR,
    CX,
    CY,
    CZ,
    IB,
    IG,
    INV_PI,
    IR,
    LX,
    LY,
    LZ,
    M_B,
    M_G,
    M_N,
    M_PHONG,
    M_R,
    MAT,
    MAT_STRIDE,
    ONE,
    TWO,
    ZERO,
)

SPHERE, PLANE = 1, 2


@njit(**SCALAR)
def to_light(px, py, pz, prm):
    """(lx, ly, lz, dist, inv_d2): unit direction and distance from p to the light."""
    lx, ly, lz = prm[LX] - px, prm[LY] - py, prm[LZ] - pz
    d2 = lx * lx + ly * ly + lz * lz
    dist = math.sqrt(d2)
    inv = prm[ONE] / dist
    return lx * inv, ly * inv, lz * inv, dist, inv * inv


@njit(**SCALAR)
def sphere_normal(px, py, pz, prm):
    """Unit outward normal of the sphere at p (p on the sphere, up to rounding)."""
    nx, ny, nz = px - prm[CX], py - prm[CY], pz - prm[CZ]
    inv = prm[ONE] / math.sqrt(nx * nx + ny * ny + nz * nz)
    return nx * inv, ny * inv, nz * inv


@njit(**SCALAR)
def shade(label, nx, ny, nz, vx, vy, vz, lx, ly, lz, inv_d2, vis, prm):
    """Returns (ambient rgb, diffuse rgb, specular rgb, lit): 10 scalars of prm's dtype, for
    the material of object ``label`` (a row of the packed table, `relight.params.material`;
    a row whose Phong factor is 0 is Lambertian: the plane)."""
    m = MAT + label * MAT_STRIDE
    rr, rg, rb = prm[m + M_R], prm[m + M_G], prm[m + M_B]
    phong = prm[m + M_PHONG]
    ar, ag, ab = rr * prm[AR], rg * prm[AG], rb * prm[AB]
    z = prm[ZERO]
    ndl = nx * lx + ny * ly + nz * lz
    if ndl <= 0.0 or vis <= 0.0:
        return ar, ag, ab, z, z, z, z, z, z, z
    e = ndl * inv_d2 * vis
    er, eg, eb = prm[IR] * e, prm[IG] * e, prm[IB] * e
    k = prm[INV_PI]
    sr, sg, sb = z, z, z
    if phong > 0.0:
        rdv = prm[TWO] * ndl * (nx * vx + ny * vy + nz * vz) - (lx * vx + ly * vy + lz * vz)
        if rdv > 0.0:
            lobe = phong * rdv ** prm[m + M_N]
            sr, sg, sb = lobe * er, lobe * eg, lobe * eb
    return ar, ag, ab, rr * k * er, rg * k * eg, rb * k * eb, sr, sg, sb, vis
