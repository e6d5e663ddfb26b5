"""Normals refined by the capture's own shading: where the field's colour says they point.

A field's density gradient is a noisy normal (5-7 degrees on the benchmark spheres, most of
the error of prior ``none``). The field's colour holds more: under the capture's light the
contract's shading model (`relight.shading.shade`) says which normal gives that colour -- the
highlight sits where the mirrored light direction meets the view, and the diffuse term fixes
n.l. Per pixel, a damped Gauss-Newton fit in the tangent plane of the field's normal n0:

    min_{a, b}  | enc(f(n)) - enc(c) |^2 + weight (a^2 + b^2),   n = unit(n0 + a t1 + b t2)

with ``c`` the field's colour (linear radiance) at the pixel, ``f`` the shading model for the
pixel's object (ambient + diffuse + specular, with the field's transmittance towards the
capture light), ``enc`` x ** (1 / 2.2) (a smooth stand-in for the display encoding the metrics
use) and t1, t2 a tangent basis of n0. ``weight`` holds the fit near n0 where the colour says
little (a shadowed pixel has only the ambient term, which no normal changes).

What it is given besides the field: the **capture** scene's light, ambient term and
materials per object (the scene file as it was when the images were taken, before any edit).
That is the scene file's information prior ``none`` is given anyway, for the capture's light
instead of the new one; nothing about shape. `benchmarks/nerf_relight.py` labels the rows
that use it.

    >>> n = refine_normals(normal, point, view, labels, rgb, visibility, capture_scene)
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from core.scene import Scene
from core.threads import over_rows
from relight import params
from relight.arrays import to_numpy
from relight.checks import finite_range
from relight.jit import KERNEL, SCALAR
from relight.shading import shade, to_light

DEFAULT_WEIGHT = 0.01  # chosen on benchmarks/nerf_scene.toml (0.001, 0.01, 0.1, 1)
DEFAULT_ITERS = 20
GAMMA = 1.0 / 2.2
MAX_TURN = 0.6  # |(a, b)| at most this (about 31 degrees): a fit never flips a normal
_H = 1e-4  # finite-difference step in (a, b)


@njit(**SCALAR)
def _residual(label, n0x, n0y, n0z, t1x, t1y, t1z, t2x, t2y, t2z, a, b, vx, vy, vz,
              lx, ly, lz, inv_d2, vis, cr, cg, cb, prm):
    """enc(f(n(a, b))) - enc(c), 3 values."""
    nx = n0x + a * t1x + b * t2x
    ny = n0y + a * t1y + b * t2y
    nz = n0z + a * t1z + b * t2z
    s = 1.0 / math.sqrt(nx * nx + ny * ny + nz * nz)
    nx, ny, nz = nx * s, ny * s, nz * s
    ar, ag, ab, dr, dg, db, sr, sg, sb, _ = shade(label, nx, ny, nz, vx, vy, vz, lx, ly, lz,
                                                  inv_d2, vis, prm)
    fr, fg, fb = max(ar + dr + sr, 1e-6), max(ag + dg + sg, 1e-6), max(ab + db + sb, 1e-6)
    return (fr ** GAMMA - max(cr, 1e-6) ** GAMMA, fg ** GAMMA - max(cg, 1e-6) ** GAMMA,
            fb ** GAMMA - max(cb, 1e-6) ** GAMMA)


@njit(**KERNEL)
def _refine(normal, point, view, labels, rgb, vis, prm, n_labels, weight, iters, out):
    n = normal.shape[0]
    for i in range(n):
        n0x, n0y, n0z = normal[i, 0], normal[i, 1], normal[i, 2]
        out[i, 0], out[i, 1], out[i, 2] = n0x, n0y, n0z
        lab = labels[i]
        if lab <= 0 or lab >= n_labels or n0x * n0x + n0y * n0y + n0z * n0z < 0.25:
            continue
        # a tangent basis of n0
        if abs(n0z) < 0.9:
            ux, uy, uz = -n0y, n0x, 0.0
        else:
            ux, uy, uz = 0.0, -n0z, n0y
        s = 1.0 / math.sqrt(ux * ux + uy * uy + uz * uz)
        t1x, t1y, t1z = ux * s, uy * s, uz * s
        t2x, t2y, t2z = n0y * t1z - n0z * t1y, n0z * t1x - n0x * t1z, n0x * t1y - n0y * t1x
        lx, ly, lz, _, inv_d2 = to_light(point[i, 0], point[i, 1], point[i, 2], prm)
        vx, vy, vz = view[i, 0], view[i, 1], view[i, 2]
        cr, cg, cb = rgb[i, 0], rgb[i, 1], rgb[i, 2]
        v = vis[i]
        a, b, mu = 0.0, 0.0, 1e-3
        r0, r1, r2 = _residual(lab, n0x, n0y, n0z, t1x, t1y, t1z, t2x, t2y, t2z, a, b,
                               vx, vy, vz, lx, ly, lz, inv_d2, v, cr, cg, cb, prm)
        cost = r0 * r0 + r1 * r1 + r2 * r2
        for _ in range(iters):
            p0, p1, p2 = _residual(lab, n0x, n0y, n0z, t1x, t1y, t1z, t2x, t2y, t2z, a + _H,
                                   b, vx, vy, vz, lx, ly, lz, inv_d2, v, cr, cg, cb, prm)
            q0, q1, q2 = _residual(lab, n0x, n0y, n0z, t1x, t1y, t1z, t2x, t2y, t2z, a,
                                   b + _H, vx, vy, vz, lx, ly, lz, inv_d2, v, cr, cg, cb, prm)
            ja0, ja1, ja2 = (p0 - r0) / _H, (p1 - r1) / _H, (p2 - r2) / _H
            jb0, jb1, jb2 = (q0 - r0) / _H, (q1 - r1) / _H, (q2 - r2) / _H
            # (J'J + (weight + mu) I) step = -(J'r + weight (a, b))
            haa = ja0 * ja0 + ja1 * ja1 + ja2 * ja2 + weight + mu
            hbb = jb0 * jb0 + jb1 * jb1 + jb2 * jb2 + weight + mu
            hab = ja0 * jb0 + ja1 * jb1 + ja2 * jb2
            ga = ja0 * r0 + ja1 * r1 + ja2 * r2 + weight * a
            gb = jb0 * r0 + jb1 * r1 + jb2 * r2 + weight * b
            det = haa * hbb - hab * hab
            if det <= 0.0:
                break
            na = a - (hbb * ga - hab * gb) / det
            nb = b - (haa * gb - hab * ga) / det
            m = math.sqrt(na * na + nb * nb)
            if m > MAX_TURN:
                na, nb = na * MAX_TURN / m, nb * MAX_TURN / m
            s0, s1, s2 = _residual(lab, n0x, n0y, n0z, t1x, t1y, t1z, t2x, t2y, t2z, na, nb,
                                   vx, vy, vz, lx, ly, lz, inv_d2, v, cr, cg, cb, prm)
            new = s0 * s0 + s1 * s1 + s2 * s2 + weight * (na * na + nb * nb)
            if new < cost + weight * (a * a + b * b):
                a, b, r0, r1, r2 = na, nb, s0, s1, s2
                cost = s0 * s0 + s1 * s1 + s2 * s2
                mu = max(mu * 0.3, 1e-7)
            else:
                mu *= 10.0
                if mu > 1e3:
                    break
        nx = n0x + a * t1x + b * t2x
        ny = n0y + a * t1y + b * t2y
        nz = n0z + a * t1z + b * t2z
        s = 1.0 / math.sqrt(nx * nx + ny * ny + nz * nz)
        out[i, 0], out[i, 1], out[i, 2] = nx * s, ny * s, nz * s


def _array(name: str, x, shape: tuple, dtype) -> np.ndarray:
    """``x`` (numpy, torch or nested sequences) as a contiguous ``dtype`` array whose last
    axis is ``shape`` (when given), every value finite; else ValueError naming ``name``."""
    a, _ = to_numpy(x, name)
    if shape and (a.ndim < 1 or a.shape[-1:] != shape):
        raise ValueError(f"{name}: expected shape (..., {', '.join(map(str, shape))}), "
                         f"got {a.shape}")
    a = np.ascontiguousarray(a, dtype=dtype)
    if not finite_range(a)[0]:
        raise ValueError(f"{name}: expected finite numbers")
    return a


def refine_normals(normal, point, view, labels, rgb, visibility, capture: Scene, *,
                   weight: float = DEFAULT_WEIGHT, iters: int = DEFAULT_ITERS) -> np.ndarray:
    """Normals (..., 3) float32 refined as the module docstring says.

    ``normal``, ``point`` (world), ``view`` (unit, from the point towards the camera) and
    ``rgb`` (the field's linear colour under the capture) are (..., 3); ``labels`` (...)
    object ids (DESIGN.md's, materials from ``capture``; 0, and ids ``capture`` has no
    object for, are left as they are);
    ``visibility`` (...) the field's transmittance towards ``capture``'s light.
    """
    if not isinstance(capture, Scene):
        raise ValueError(f"capture: expected a core.scene.Scene, got {type(capture).__name__}")
    if isinstance(weight, bool) or not (isinstance(weight, (int, float))
                                        and math.isfinite(weight) and weight > 0):
        raise ValueError(f"weight: expected a finite number > 0, got {weight!r}")
    if isinstance(iters, bool) or not isinstance(iters, int) or iters < 0:
        raise ValueError(f"iters: expected an integer >= 0, got {iters!r}")
    nrm = _array("normal", normal, (3,), np.float64)
    lead = nrm.shape[:-1]
    arrays = {"point": (point, (3,)), "view": (view, (3,)), "rgb": (rgb, (3,)),
              "labels": (labels, ()), "visibility": (visibility, ())}
    flat = {}
    for name, (x, shp) in arrays.items():
        a = _array(name, x, shp, np.float64)
        if a.shape != lead + shp:
            raise ValueError(f"{name}: expected shape {lead + shp}, got {a.shape}")
        flat[name] = a.reshape((-1,) + shp)
    out = np.empty((int(np.prod(lead, dtype=np.int64)), 3), np.float64)
    prm = params.pack(capture, np.float64)
    args = (nrm.reshape(-1, 3), flat["point"], flat["view"], flat["labels"].astype(np.int64),
            flat["rgb"], flat["visibility"], prm, params.n_labels(capture),
            float(weight), int(iters), out)
    over_rows(_refine, out.shape[0], args, (1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 1))
    return out.reshape(lead + (3,)).astype(np.float32)
