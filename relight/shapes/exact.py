"""``exact`` from analytic geometry for any scene: spheres, the plane and triangle meshes.

    >>> out = render_exact(scene, rays_o, rays_d, k=3)   # rays (H*k, W*k, 3) -> (H, W) maps
    >>> mask, depth = cast(scene, rays_o, rays_d)       # first hits only, (H, W) each

`render_exact` checks its arguments and runs the ``exact`` method's any-scene binding of the
one pixel loop (`relight.methods.exact.any_scene`: the first hit of every object, the shadow
ray to the point light against every sphere and triangle, the contract's shading model, the
BSDF zero where n.v <= 0 as Mitsuba's), box-averaged over the k x k sub-samples; ``mask``
(object ids), ``depth`` and ``normal`` are the (k//2, k//2) sub-sample's (the pixel centre
for odd k). Returns float32 ``ambient``, ``diffuse``, ``specular``, ``composite`` (H, W, 3),
``shadow`` (H, W), ``depth`` (H, W), ``normal`` (H, W, 3) and uint8 ``mask`` (H, W). One
compiled kernel per ray dtype for every scene: the scene travels as arrays
(`relight.params.pack_scene`). `cast` is the same first hits without shading (its own loop,
`cast_kernel`), which ``python -m benchmarks.shapes`` times apart from the shading.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from core.scene import Scene
from core.threads import over_rows
from relight.arrays import readonly
from relight.intersect import first_hit
from relight.jit import TRACE_KERNEL
from relight.methods.exact import any_scene
from relight.params import pack_scene
from relight.shapes.bvh import STACK


@njit(**TRACE_KERNEL)
def cast_kernel(o, d, sph, sph_id, plane, lo, hi, first, count, v0, e1, e2, tri_obj, tri_n,
                mask, depth, scratch):
    """First hits only (the ray casting of ``exact``'s any-scene sample, timed on its own by
    ``benchmarks.shapes``): o, d (H, W, 3) rays;
    mask (H, W) uint8 and depth (H, W) float32 written in place; scratch (H, STACK) int32,
    each row's BVH stack."""
    h, w = depth.shape
    for i in range(h):
        stack = scratch[i]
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
    over_rows(cast_kernel, d.shape[0],
              (o, d, p.spheres, p.sphere_ids, p.plane, b.lo, b.hi, b.first, b.count, b.v0, b.e1,
               b.e2, p.tri_obj, p.tri_n, mask, depth, np.empty((d.shape[0], STACK), np.int32)),
              (1, 1, *(0,) * 12, 1, 1, 1))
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
    any_scene(scene, o, d, int(k), out, out["depth"], out["normal"])
    if fresh:
        out = {c: v if c == "mask" else v.astype(np.float32, copy=False)
               for c, v in out.items()}
    return out
