"""``exact`` from analytic geometry for any scene: spheres, the plane and triangle meshes.

    >>> out = render_exact(scene, rays_o, rays_d, k=3)   # rays (H*k, W*k, 3) -> (H, W) maps

The contract's shading model (``docs/DESIGN.md``) per sub-sample ray: the first hit
(`relight.shapes.trace.first_hit`: ray-sphere in closed form, the square plane, meshes by
exact ray casting through a BVH), the shadow ray to the point light against every sphere and
triangle (`relight.shapes.trace.lit_by`, so spheres shadow each other and meshes shadow
themselves), and with the shading normal n, view v, unit l, distance d:
E = I max(0, n.l) V / d^2, ambient = rho A, diffuse = rho / pi E,
specular = k_s (N + 2) / (2 pi) max(0, r.v)^N E (spheres and meshes; the plane is
Lambertian); the BSDF is zero where n.v <= 0 (as Mitsuba's). Shading is box-averaged over the
k x k sub-samples; ``mask`` (object ids), ``depth`` and ``normal`` are the (k//2, k//2)
sub-sample's (the pixel centre for odd k).

Returns float32 ``ambient``, ``diffuse``, ``specular``, ``composite`` (H, W, 3), ``shadow``
(H, W), ``depth`` (H, W), ``normal`` (H, W, 3) and uint8 ``mask`` (H, W). One compiled kernel
for every scene: the scene travels as arrays (`relight.shapes.pack`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from core.scene import Scene
from relight.arrays import readonly
from relight.shapes.bvh import STACK
from relight.shapes.jit import CALLED, KERNEL
from relight.shapes.pack import pack_scene
from relight.shapes.trace import first_hit, lit_by


@njit(**CALLED)
def shade_ray(ox, oy, oz, dx, dy, dz, sph, sph_id, mat, light, amb, plane, lo, hi, first,
              count, v0, e1, e2, tri_obj, tri_n, stack, hint):
    """(id, t, nx, ny, nz, ambient rgb, diffuse rgb, specular rgb, lit) of one unit ray."""
    h = first_hit(ox, oy, oz, dx, dy, dz, sph, sph_id, plane, lo, hi, first, count, v0, e1,
                  e2, tri_obj, tri_n, stack)
    oid = h[0]
    z = 0.0
    if oid == 0:
        return 0, z, z, z, z, z, z, z, z, z, z, z, z, z, z
    t, px, py, pz, nx, ny, nz, gx, gy, gz, own = h[1:]
    ar, ag, ab = mat[oid, 0] * amb[0], mat[oid, 1] * amb[1], mat[oid, 2] * amb[2]
    lx, ly, lz = light[0] - px, light[1] - py, light[2] - pz
    d2 = lx * lx + ly * ly + lz * lz
    inv = 1.0 / math.sqrt(d2)
    lx, ly, lz = lx * inv, ly * inv, lz * inv
    n_l = nx * lx + ny * ly + nz * lz
    n_v = -(nx * dx + ny * dy + nz * dz)
    if n_l <= 0.0:
        return oid, t, nx, ny, nz, ar, ag, ab, z, z, z, z, z, z, z
    if not lit_by(px, py, pz, gx, gy, gz, own, light, sph, lo, hi, first, count, v0, e1, e2,
                  stack, hint):
        return oid, t, nx, ny, nz, ar, ag, ab, z, z, z, z, z, z, z
    if n_v <= 0.0:
        return oid, t, nx, ny, nz, ar, ag, ab, z, z, z, z, z, z, 1.0
    e = n_l / d2
    f = e / math.pi
    fr, fg, fb = mat[oid, 0] * light[3] * f, mat[oid, 1] * light[4] * f, mat[oid, 2] * light[5] * f
    sr = sg = sb = z
    if mat[oid, 3] > 0.0:
        r_v = -(2.0 * n_l * nx - lx) * dx - (2.0 * n_l * ny - ly) * dy - (2.0 * n_l * nz - lz) * dz
        if r_v > 0.0:
            lobe = mat[oid, 3] * r_v ** mat[oid, 4] * e
            sr, sg, sb = lobe * light[3], lobe * light[4], lobe * light[5]
    return oid, t, nx, ny, nz, ar, ag, ab, fr, fg, fb, sr, sg, sb, 1.0


@njit(**KERNEL)
def kernel(o, d, k, sph, sph_id, mat, light, amb_in, plane, lo, hi, first, count, v0, e1, e2,
           tri_obj, tri_n, amb, dif, spe, com, shd, mask, depth, normal):
    """o, d (H*k, W*k, 3) float32 or float64 rays (d any length); outputs (H, W[, 3])
    written in place."""
    h, w = shd.shape
    mid = k // 2
    scale = 1.0 / (k * k)
    for i in prange(h):
        stack = np.empty(STACK, np.int32)
        hint = np.full(1, -1, np.int32)  # the row's last shadow-ray blocker
        for j in range(w):
            a0 = a1 = a2 = f0 = f1 = f2 = s0 = s1 = s2 = lit = 0.0
            for a in range(k):
                for b in range(k):
                    y, x = i * k + a, j * k + b
                    dx, dy, dz = float(d[y, x, 0]), float(d[y, x, 1]), float(d[y, x, 2])
                    inv = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
                    ox, oy, oz = float(o[y, x, 0]), float(o[y, x, 1]), float(o[y, x, 2])
                    s = shade_ray(ox, oy, oz, dx * inv, dy * inv, dz * inv, sph, sph_id, mat,
                                  light, amb_in, plane, lo, hi, first, count, v0, e1, e2,
                                  tri_obj, tri_n, stack, hint)
                    a0, a1, a2 = a0 + s[5], a1 + s[6], a2 + s[7]
                    f0, f1, f2 = f0 + s[8], f1 + s[9], f2 + s[10]
                    s0, s1, s2 = s0 + s[11], s1 + s[12], s2 + s[13]
                    lit += s[14]
                    if a == mid and b == mid:
                        mask[i, j] = s[0]
                        depth[i, j] = s[1]
                        normal[i, j, 0], normal[i, j, 1], normal[i, j, 2] = s[2], s[3], s[4]
            amb[i, j, 0], amb[i, j, 1], amb[i, j, 2] = a0 * scale, a1 * scale, a2 * scale
            dif[i, j, 0], dif[i, j, 1], dif[i, j, 2] = f0 * scale, f1 * scale, f2 * scale
            spe[i, j, 0], spe[i, j, 1], spe[i, j, 2] = s0 * scale, s1 * scale, s2 * scale
            com[i, j, 0] = (a0 + f0 + s0) * scale
            com[i, j, 1] = (a1 + f1 + s1) * scale
            com[i, j, 2] = (a2 + f2 + s2) * scale
            shd[i, j] = lit * scale


@njit(**KERNEL)
def cast_kernel(o, d, sph, sph_id, plane, lo, hi, first, count, v0, e1, e2, tri_obj, tri_n,
                mask, depth):
    """First hits only (the ray casting part of `kernel`): o, d (H, W, 3) float64 rays;
    mask (H, W) uint8 and depth (H, W) float32 written in place."""
    h, w = depth.shape
    for i in prange(h):
        stack = np.empty(STACK, np.int32)
        for j in range(w):
            dx, dy, dz = float(d[i, j, 0]), float(d[i, j, 1]), float(d[i, j, 2])
            inv = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
            ox, oy, oz = float(o[i, j, 0]), float(o[i, j, 1]), float(o[i, j, 2])
            hit = first_hit(ox, oy, oz, dx * inv, dy * inv, dz * inv, sph, sph_id, plane, lo,
                            hi, first, count, v0, e1, e2, tri_obj, tri_n, stack)
            mask[i, j] = hit[0]
            depth[i, j] = hit[1]


def cast(scene: Scene, rays_o, rays_d) -> tuple[np.ndarray, np.ndarray]:
    """First hits of (H, W, 3) rays: (mask (H, W) uint8 object ids, depth (H, W) float32)."""
    dtype = np.float32 if np.asarray(rays_d).dtype == np.float32 else np.float64
    o = readonly(np.ascontiguousarray(rays_o, dtype=dtype))
    d = readonly(np.ascontiguousarray(rays_d, dtype=dtype))
    p = pack_scene(scene)
    b = p.bvh
    mask = np.zeros(d.shape[:2], np.uint8)
    depth = np.zeros(d.shape[:2], np.float32)
    cast_kernel(o, d, p.spheres, p.sphere_ids, p.plane, b.lo, b.hi, b.first, b.count, b.v0,
                b.e1, b.e2, p.tri_obj, p.tri_n, mask, depth)
    return mask, depth


def render_exact(scene: Scene, rays_o, rays_d, k: int = 1,
                 out: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Shade (H*k, W*k, 3) rays of ``scene`` into (H, W) components (module docstring).

    ``out``: optional C-contiguous arrays to write the shading into instead of new float32
    ones (`relight.api.allocate`'s: ambient, diffuse, specular, composite (H, W, 3), shadow
    (H, W), one float dtype, mask (H, W) uint8); depth and normal are then float32 scratch,
    returned with them."""
    if not isinstance(scene, Scene):
        raise ValueError(f"scene: expected a core.scene.Scene, got {type(scene).__name__}")
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k <= 64:
        raise ValueError(f"supersample: expected an integer k in [1, 64], got {k!r}")
    dtype = np.float32 if np.asarray(rays_d).dtype == np.float32 else np.float64
    # read as given (read-only views: one kernel variant per dtype), computed in float64
    o = readonly(np.ascontiguousarray(rays_o, dtype=dtype))
    d = readonly(np.ascontiguousarray(rays_d, dtype=dtype))
    if d.ndim != 3 or d.shape[-1] != 3 or o.shape != d.shape or d.shape[0] % k \
            or d.shape[1] % k:
        raise ValueError(f"rays_d: expected (h*{k}, w*{k}, 3) rays matching rays_o, got "
                         f"{d.shape} and {o.shape}")
    p = pack_scene(scene)
    hh, ww = d.shape[0] // k, d.shape[1] // k
    fresh = out is None
    if fresh:
        # shaded in the rays' dtype, as `relight.api.allocate`'s arrays are, then returned as
        # float32: one compiled kernel variant per ray dtype (each compiles in about 95 s)
        out = {c: np.zeros((hh, ww, 3), dtype)
               for c in ("ambient", "diffuse", "specular", "composite")}
        out["shadow"] = np.zeros((hh, ww), dtype)
        out["mask"] = np.zeros((hh, ww), np.uint8)
    else:
        out = dict(out)
    out["depth"] = np.zeros((hh, ww), np.float32)
    out["normal"] = np.zeros((hh, ww, 3), np.float32)
    b = p.bvh
    kernel(o, d, int(k), p.spheres, p.sphere_ids, p.mat, p.light, p.ambient, p.plane, b.lo,
           b.hi, b.first, b.count, b.v0, b.e1, b.e2, p.tri_obj, p.tri_n, out["ambient"],
           out["diffuse"], out["specular"], out["composite"], out["shadow"], out["mask"],
           out["depth"], out["normal"])
    if fresh:
        out = {c: v if c == "mask" else v.astype(np.float32, copy=False)
               for c, v in out.items()}
    return out
