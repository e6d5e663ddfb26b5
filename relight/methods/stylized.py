"""``stylized``: the 2022 report's own look (its ``change_color``), reproduced faithfully.

What the report computed, in display (sRGB) values, and what is kept:
- sphere pixels by the view-cone test (`relight.tricks.in_view_cone`), flat colour =
  ``sphere.albedo`` written straight into display values, times the shadow weight
  ``(1 - a) sigmoid(20 dist) + a``, a = 0.2, dist = signed distance to the terminator plane;
  plus a white highlight ``clip((l.r)^5, 0, 1)`` (r = the view direction mirrored about n)
  added in display space; the sum clipped to [0, 1].
- sphere points from depth, with its quirk KEPT: it multiplied NeRF's z-depth by the unit
  ray direction, so points off the image centre fall inside the sphere. Here z-depth =
  depth * (d.f), f the optical axis, the normalised mean ray direction (exact for a full
  pinhole image).
- plane colour ``plane.albedo`` (the report's 0.8), and ``0.2 * plane.albedo`` inside its
  shadow ellipse, with its quirks KEPT: the light's elevation measured from the plane's
  centre, the ellipse centred at c - n_L r/sin(elevation), semi-axes r and r/sin(elevation).
- NOT kept: its background (0.8 everywhere: its plane filled the frame); pixels that hit
  nothing stay black like the reference's.
Components (linear, so that the harness's sRGB encode gives back the report's display
values): composite = decode(display); ambient = decode(0.2 x flat colour), the report's
shadow floor; diffuse = decode(display without highlight) - ambient; specular = composite -
decode(display without highlight). ``shadow`` is sigmoid(20 dist) on the sphere and 0/1
(inside/outside the ellipse) on the plane. One sphere on the plane only: any other scene is
refused (ValueError naming ``scene``; the CLI exits 2), not shaded as if it held one sphere.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from core.scene import Scene
from relight.jit import SCALAR, SHADE_KERNEL
from relight.methods.base import KernelMethod
from relight.params import (
    CX,
    CY,
    CZ,
    EPS,
    LX,
    LY,
    LZ,
    N_BASE,
    ONE,
    PH,
    SB,
    SG,
    SR,
    TWO,
    ZERO,
    pack,
)
from relight.shading import PLANE, SPHERE, sphere_normal
from relight.tricks import STEEPNESS, cone_hit, in_ellipse, sigmoid, terminator

SHADOW_FLOOR = 0.2  # the report's a: sphere_ambient = 0.2, plane_ambient = 0.2 * 0.8
HIGHLIGHT_POWER = 5.0

TNX, TNY, TNZ, TOFF, STEEP, FLOOR, HPOW = (N_BASE + i for i in range(7))
EX, EY, EAX, EAY, EINV_MAJ, EINV_MIN = (N_BASE + 7 + i for i in range(6))
FX, FY, FZ = N_BASE + 13, N_BASE + 14, N_BASE + 15
# decoded constant colours: sphere floor, plane floor (= plane in shadow), lit plane
SAR, SAG, SAB, PAR, PAG, PAB, PLR, PLG, PLB = (N_BASE + 16 + i for i in range(9))


def report_ellipse(scene: Scene) -> tuple[float, float, float, float, float, float]:
    """(ex, ey, ax, ay, semi_major, semi_minor) exactly as the report's code built it."""
    c, r = np.asarray(scene.sphere.center), scene.sphere.radius
    lp = np.asarray(scene.light.position)
    n, _ = terminator(scene)
    elev = math.atan2(lp[2] - scene.plane.height, math.hypot(lp[0], lp[1]))
    major = r / math.sin(elev)  # elev > 0: the scene keeps the light above the plane
    e = c - n * major
    axis = lp[:2] - e[:2]
    norm = float(np.linalg.norm(axis))
    ax, ay = (axis / norm) if norm > 1e-12 else (1.0, 0.0)
    return float(e[0]), float(e[1]), float(ax), float(ay), major, r


_AXIS_BLOCK = 65536  # rays a block of the sum: fixed, so the bits do not depend on threads


@njit(cache=True)
def _ray_sum(d):
    """(3,) float64 sum of the rows of ``d`` (n, 3): in fixed blocks, then the blocks in
    order (the bits of the threaded sum it replaced: one compile instead of a gufunc's two)."""
    n = d.shape[0]
    nb = (n + _AXIS_BLOCK - 1) // _AXIS_BLOCK
    part = np.zeros((nb, 3))
    for b in range(nb):
        x = 0.0
        y = 0.0
        z = 0.0
        for i in range(b * _AXIS_BLOCK, min(n, (b + 1) * _AXIS_BLOCK)):
            x += d[i, 0]
            y += d[i, 1]
            z += d[i, 2]
        part[b, 0] = x
        part[b, 1] = y
        part[b, 2] = z
    out = np.zeros(3)
    for b in range(nb):
        out += part[b]
    return out


def optical_axis(rays_d: np.ndarray) -> np.ndarray:
    """(3,) normalised mean ray direction: the optical axis of a full pinhole image.
    (numpy's ``mean(axis=0)`` of (5.76 M, 3) rays took 110 ms, most of a stylized call.)"""
    d = np.ascontiguousarray(np.asarray(rays_d).reshape(-1, 3))
    if d.dtype not in (np.float32, np.float64):
        d = d.astype(np.float64)
    m = _ray_sum(d)
    n = float(np.linalg.norm(m))
    return m / n if n > 0 else np.array([0.0, 0.0, -1.0])


def params(scene: Scene, dtype, rays_d: np.ndarray) -> np.ndarray:
    n, off = terminator(scene)
    ex, ey, ax, ay, major, minor = report_ellipse(scene)
    f = optical_axis(rays_d)
    s_alb, p_alb = np.asarray(scene.sphere.albedo), np.asarray(scene.plane.albedo)
    consts = [srgb_decode_np(SHADOW_FLOOR * s_alb), srgb_decode_np(SHADOW_FLOOR * p_alb),
              srgb_decode_np(p_alb)]
    return pack(scene, dtype, [*n, off, STEEPNESS, SHADOW_FLOOR, HIGHLIGHT_POWER,
                               ex, ey, ax, ay, 1.0 / major, 1.0 / minor, *f,
                               *np.concatenate(consts)])


def srgb_decode_np(x: np.ndarray) -> np.ndarray:
    from core.imageio import srgb_decode as decode

    return decode(np.clip(x, 0.0, 1.0))


def domain_warnings(scene: Scene) -> list[str]:
    """The report's look has no physical domain; it is compared, never trusted: none."""
    return []


@njit(**SCALAR)
def srgb_decode(x, prm):
    if x <= 0.04045:
        return x / 12.92
    return ((x + 0.055) / 1.055) ** 2.4


@njit(**SCALAR)
def clip01(x, prm):
    return min(max(x, prm[ZERO]), prm[ONE])


@njit(**SCALAR)
def sample(ox, oy, oz, dx, dy, dz, mode, t_in, a_in, nx, ny, nz, label, vis, prm):
    """One sub-sample: (region, ambient rgb, diffuse rgb, specular rgb, lit), linear."""
    z = prm[ZERO]
    cone, t = cone_hit(ox, oy, oz, dx, dy, dz, mode, t_in, a_in, prm)
    if not t > 0.0:
        return 0, z, z, z, z, z, z, z, z, z, z
    if not cone:
        if dz < 0.0:  # the report intersected the ray with the plane
            tg = (prm[PH] - oz) / dz
            px, py = ox + tg * dx, oy + tg * dy
        else:
            px, py = ox + t * dx, oy + t * dy
        ar, ag, ab = prm[PAR], prm[PAG], prm[PAB]
        if in_ellipse(px, py, prm[EX], prm[EY], prm[EAX], prm[EAY], prm[EINV_MAJ],
                      prm[EINV_MIN]):
            return PLANE, ar, ag, ab, z, z, z, z, z, z, z
        return (PLANE, ar, ag, ab, prm[PLR] - ar, prm[PLG] - ag, prm[PLB] - ab, z, z, z,
                prm[ONE])
    tz = t * (dx * prm[FX] + dy * prm[FY] + dz * prm[FZ])  # the z-depth quirk
    px, py, pz = ox + tz * dx, oy + tz * dy, oz + tz * dz
    nx, ny, nz = sphere_normal(px, py, pz, prm)
    sd = (prm[TNX] * (px - prm[CX]) + prm[TNY] * (py - prm[CY])
          + prm[TNZ] * (pz - prm[CZ]) - prm[TOFF])
    lit = sigmoid(prm[STEEP] * sd, prm)
    wgt = (prm[ONE] - prm[FLOOR]) * lit + prm[FLOOR]
    cr, cg, cb = prm[SR] * wgt, prm[SG] * wgt, prm[SB] * wgt
    ndv = -(nx * dx + ny * dy + nz * dz)
    rx, ry, rz = prm[TWO] * ndv * nx + dx, prm[TWO] * ndv * ny + dy, prm[TWO] * ndv * nz + dz
    rn = math.sqrt(rx * rx + ry * ry + rz * rz)
    lx, ly, lz = prm[LX] - px, prm[LY] - py, prm[LZ] - pz
    ln = math.sqrt(lx * lx + ly * ly + lz * lz)
    cosr = (lx * rx + ly * ry + lz * rz) / max(rn * ln, prm[EPS])
    ar, ag, ab = prm[SAR], prm[SAG], prm[SAB]
    br, bg, bb = (srgb_decode(clip01(cr, prm), prm), srgb_decode(clip01(cg, prm), prm),
                  srgb_decode(clip01(cb, prm), prm))
    if cosr <= 0.0:
        return SPHERE, ar, ag, ab, br - ar, bg - ag, bb - ab, z, z, z, lit
    hl = min(cosr ** prm[HPOW], prm[ONE])
    kr, kg, kb = (srgb_decode(clip01(cr + hl, prm), prm), srgb_decode(clip01(cg + hl, prm), prm),
                  srgb_decode(clip01(cb + hl, prm), prm))
    return SPHERE, ar, ag, ab, br - ar, bg - ag, bb - ab, kr - br, kg - bg, kb - bb, lit


METHOD = KernelMethod(
    name="stylized",
    sample=sample,
    options=SHADE_KERNEL,  # relight.jit: the same bits compiled or loaded from the cache
    params=params,
    domain_warnings=domain_warnings,
    summary="the 2022 report's own look (flat colour, sigmoid shadow, display-space "
            "highlight)",
)
