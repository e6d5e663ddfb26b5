"""``exact``: the contract's shading model in closed form.

Geometry, per sub-sample ray:
- no depth (``analytic``): the nearer of the ray-sphere and ray-plane (square) hits.
- with depth (``oracle`` or ``nerf``): background where ``opacity < 0.5`` or ``depth <= 0``;
  otherwise the depth point ``o + depth d`` picks the shape it is nearer to (distance to the
  sphere's surface against distance to the square), and the point is snapped onto that shape:
  the ray's own intersection with it, or where the ray misses it (a NeRF silhouette a little
  too wide), the closest point of the shape to the depth point.
Shading: `relight.shading.shade` with the visibility of a shadow ray against the sphere
(plane points; a sphere point is lit exactly where n.l > 0, its self-shadow).
"""

from __future__ import annotations

import math

from numba import njit, prange

from core.scene import Scene
from relight.intersect import plane_t, segment_blocked, sphere_t, unit
from relight.jit import KERNEL, SCALAR
from relight.methods.base import KernelMethod
from relight.methods.store import add, store, store_sample
from relight.params import CX, CY, CZ, EPS, INV_SAMPLES, ONE, PE, PH, ZERO, R, pack
from relight.shading import PLANE, SPHERE, shade, sphere_normal, to_light


@njit(**SCALAR)
def _snap(ox, oy, oz, dx, dy, dz, t, prm):
    """Region and snapped point (region, px, py, pz) for a depth point at distance t."""
    px, py, pz = ox + t * dx, oy + t * dy, oz + t * dz
    cx, cy, cz = px - prm[CX], py - prm[CY], pz - prm[CZ]
    d_sphere = abs(math.sqrt(cx * cx + cy * cy + cz * cz) - prm[R])
    qx = max(abs(px) - prm[PE], prm[ZERO])
    qy = max(abs(py) - prm[PE], prm[ZERO])
    qz = pz - prm[PH]
    d_plane = math.sqrt(qx * qx + qy * qy + qz * qz)
    if d_sphere <= d_plane:
        ts = sphere_t(ox, oy, oz, dx, dy, dz, prm)
        if ts > 0.0:
            return SPHERE, ox + ts * dx, oy + ts * dy, oz + ts * dz
        s = prm[R] / max(math.sqrt(cx * cx + cy * cy + cz * cz), prm[EPS])
        return SPHERE, prm[CX] + cx * s, prm[CY] + cy * s, prm[CZ] + cz * s
    if dz != 0.0:
        tp = (prm[PH] - oz) / dz
        if tp > 0.0:
            return PLANE, ox + tp * dx, oy + tp * dy, prm[PH]
    return PLANE, px, py, prm[PH]


@njit(**SCALAR)
def sample(ox, oy, oz, dx, dy, dz, has_depth, t_in, a_in, prm):
    """One sub-sample: (region, ambient rgb, diffuse rgb, specular rgb, lit)."""
    z = prm[ZERO]
    if has_depth:
        if a_in < 0.5 or not t_in > 0.0:
            return 0, z, z, z, z, z, z, z, z, z, z
        region, px, py, pz = _snap(ox, oy, oz, dx, dy, dz, t_in, prm)
    else:
        ts = sphere_t(ox, oy, oz, dx, dy, dz, prm)
        tp = plane_t(ox, oy, oz, dx, dy, dz, prm)
        if ts > 0.0 and (tp <= 0.0 or ts <= tp):
            region, t = SPHERE, ts
        elif tp > 0.0:
            region, t = PLANE, tp
        else:
            return 0, z, z, z, z, z, z, z, z, z, z
        px, py, pz = ox + t * dx, oy + t * dy, oz + t * dz
    lx, ly, lz, dist, inv_d2 = to_light(px, py, pz, prm)
    vis = prm[ONE]
    if region == SPHERE:
        nx, ny, nz = sphere_normal(px, py, pz, prm)
    else:
        nx, ny, nz = z, z, prm[ONE]
        if segment_blocked(px, py, pz, lx, ly, lz, dist, prm):
            vis = z
    ar, ag, ab, fr, fg, fb, sr, sg, sb, lit = shade(region, nx, ny, nz, -dx, -dy, -dz,
                                                    lx, ly, lz, inv_d2, vis, prm)
    return region, ar, ag, ab, fr, fg, fb, sr, sg, sb, lit


@njit(**SCALAR)
def sample_at(o, d, depth, opacity, has_depth, has_opacity, y, x, prm):
    """`sample` for the ray at (y, x) of the (H*k, W*k) grids; d is normalised here."""
    dx, dy, dz = unit(d[y, x, 0], d[y, x, 1], d[y, x, 2], prm)
    t_in = depth[y, x] if has_depth else prm[ZERO]
    a_in = opacity[y, x] if has_opacity else prm[ONE]
    return sample(o[y, x, 0], o[y, x, 1], o[y, x, 2], dx, dy, dz,
                  has_depth, t_in, a_in, prm)


@njit(**KERNEL)
def kernel1(o, d, depth, opacity, has_depth, has_opacity, prm,
            amb, dif, spe, com, shd, mask):
    """k = 1: o, d (H, W, 3); depth, opacity (H, W) or (1, 1) dummies (``has_depth``,
    ``has_opacity`` say which are real); outputs amb, dif, spe, com (H, W, 3), shd (H, W),
    mask (H, W) uint8, written in place."""
    h, w = shd.shape
    for i in prange(h):
        for j in range(w):
            s = sample_at(o, d, depth, opacity, has_depth, has_opacity, i, j, prm)
            store_sample(s, i, j, amb, dif, spe, com, shd, mask)


@njit(**KERNEL)
def kernel(o, d, depth, opacity, has_depth, has_opacity, k, prm,
           amb, dif, spe, com, shd, mask):
    """Shade k x k sub-samples per pixel and box-average: as `kernel1` with o, d
    (H*k, W*k, 3) and depth, opacity (H*k, W*k); the mask is the (k//2, k//2) sub-sample's."""
    h, w = shd.shape
    mid = k // 2
    z = prm[ZERO]
    for i in prange(h):
        for j in range(w):
            acc = (z, z, z, z, z, z, z, z, z, z)
            reg = 0
            for a in range(k):
                for b in range(k):
                    s = sample_at(o, d, depth, opacity, has_depth, has_opacity,
                                  i * k + a, j * k + b, prm)
                    acc = add(acc, s)
                    if a == mid and b == mid:
                        reg = s[0]
            store(acc, prm[INV_SAMPLES], reg, i, j, amb, dif, spe, com, shd, mask)


def domain_warnings(scene: Scene) -> list[str]:
    """``exact`` is the model itself: valid for every scene the contract accepts."""
    return []


METHOD = KernelMethod(
    kernel1=kernel1,
    name="exact",
    kernel=kernel,
    params=lambda scene, dtype, rays_d: pack(scene, dtype),
    domain_warnings=domain_warnings,
    summary="the contract's shading model in closed form (ray-sphere, ray-plane, shadow ray)",
)
