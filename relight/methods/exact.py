"""``exact``: the contract's shading model in closed form.

Geometry, per sub-sample ray, by geometry mode (`relight.params`; DESIGN.md "Methods"):
- ``ANALYTIC`` (no depth): the nearer of the ray-sphere and ray-plane (square) hits.
- with depth, background where ``opacity < 0.5``, ``depth <= 0`` (or label 0, ``none``):
  - ``SHAPES``: the depth point ``o + depth d`` picks the shape it is nearer to (distance to
    the sphere's surface against distance to the square) and is snapped onto it: the ray's
    own hit, or where the ray misses it (a NeRF silhouette a little too wide), the closest
    point of the shape to the depth point.
  - ``CENTRE``: the depth point itself, the nearer shape as above; normal from the known
    centre (sphere) or +z (plane); the shadow ray from the point tested against the sphere.
  - ``NONE``: the depth point, the source's normal (normalised; a zero normal shades as
    ambient only), the material of the source's label, and the source's visibility in
    [0, 1] multiplying E; nothing from the scene's shapes. The visibility is a transmittance
    with the point's own object included, so a point it reaches (above ``VISIBLE_LIT``) is
    lit in ``shadow`` whatever its n.l (E stays max(0, n.l)): a normal tilted away from a
    grazing light on a flat surface does not shadow it (``benchmarks.nerf_relight``).
Shading: `relight.shading.shade` (a sphere point of ``ANALYTIC`` or ``SHAPES`` is lit exactly
where n.l > 0; plane points test the shadow segment). Other scenes (several spheres, meshes),
``ANALYTIC``: `sample_any` in the same loop (binding `ANY` of `relight.methods.base._pixels`,
float64, `relight.jit.TRACE_KERNEL`): every object's first hit and the Mitsuba-spawned shadow
ray (`relight.intersect.first_hit`, `lit_by`), the BSDF zero where n.v <= 0; prior ``none``
as above; ``shapes`` and ``centre`` refused. The one sphere is the specialisation: its own
``sample`` in the same loop, in the rays' dtype from `relight.params.pack`, with the same
ray-sphere and ray-plane tests (`relight.intersect`), faster than `sample_any` on one
sphere (docs/decisions.md).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from core.scene import Scene
from core.threads import over_rows
from relight.arrays import readonly
from relight.intersect import first_hit, lit_by, plane_t, segment_blocked, sphere_t
from relight.jit import SCALAR, TRACE_KERNEL, TRACE_SCALAR
from relight.methods.base import KernelMethod, _pixels, bind
from relight.params import (
    ANALYTIC,
    CENTRE,
    CX,
    CY,
    CZ,
    EPS,
    INV_SAMPLES,
    N_BASE,
    NONE,
    ONE,
    PE,
    PH,
    ZERO,
    R,
    pack,
    pack_scene,
)
from relight.shading import PLANE, SPHERE, shade, sphere_normal, to_light
from relight.shapes.bvh import STACK

VISIBLE_LIT = 0.99  # prior none: a transmittance above this is lit whatever n.l (docstring)


@njit(**SCALAR)
def _nearer(px, py, pz, prm):
    """(region, |p - c|): the shape the depth point p is nearer to, and its centre distance."""
    cx, cy, cz = px - prm[CX], py - prm[CY], pz - prm[CZ]
    dc = math.sqrt(cx * cx + cy * cy + cz * cz)
    d_sphere = abs(dc - prm[R])
    qx = max(abs(px) - prm[PE], prm[ZERO])
    qy = max(abs(py) - prm[PE], prm[ZERO])
    qz = pz - prm[PH]
    d_plane = math.sqrt(qx * qx + qy * qy + qz * qz)
    return (SPHERE if d_sphere <= d_plane else PLANE), dc


@njit(**SCALAR)
def _snap(ox, oy, oz, dx, dy, dz, t, prm):
    """Region and snapped point (region, px, py, pz) for a depth point at distance t."""
    px, py, pz = ox + t * dx, oy + t * dy, oz + t * dz
    region, dc = _nearer(px, py, pz, prm)
    if region == SPHERE:
        ts = sphere_t(ox, oy, oz, dx, dy, dz, prm)
        if ts > 0.0:
            return SPHERE, ox + ts * dx, oy + ts * dy, oz + ts * dz
        s = prm[R] / max(dc, prm[EPS])
        return (SPHERE, prm[CX] + (px - prm[CX]) * s, prm[CY] + (py - prm[CY]) * s,
                prm[CZ] + (pz - prm[CZ]) * s)
    if dz != 0.0:
        tp = (prm[PH] - oz) / dz
        if tp > 0.0:
            return PLANE, ox + tp * dx, oy + tp * dy, prm[PH]
    return PLANE, px, py, prm[PH]


@njit(**SCALAR)
def _unit_or_zero(nx, ny, nz, prm):
    """n normalised; (0, 0, 0) for a (near) zero normal (a source's background)."""
    n2 = nx * nx + ny * ny + nz * nz
    if not n2 > prm[EPS] * prm[EPS]:
        return prm[ZERO], prm[ZERO], prm[ZERO]
    inv = prm[ONE] / math.sqrt(n2)
    return nx * inv, ny * inv, nz * inv


@njit(**SCALAR)
def sample(ox, oy, oz, dx, dy, dz, mode, t, a, nx, ny, nz, label, vis, prm):
    """One sub-sample: (region, ambient rgb, diffuse rgb, specular rgb, lit)."""
    z = prm[ZERO]
    if mode != ANALYTIC:
        if a < 0.5 or not t > 0.0 or (mode == NONE and label == 0):
            return 0, z, z, z, z, z, z, z, z, z, z
    if mode == NONE:
        px, py, pz = ox + t * dx, oy + t * dy, oz + t * dz
        lx, ly, lz, dist, inv_d2 = to_light(px, py, pz, prm)
        nx, ny, nz = _unit_or_zero(nx, ny, nz, prm)
        ar, ag, ab, fr, fg, fb, sr, sg, sb, lit = shade(label, nx, ny, nz, -dx, -dy, -dz,
                                                        lx, ly, lz, inv_d2, vis, prm)
        if vis > VISIBLE_LIT:
            lit = vis
        return label, ar, ag, ab, fr, fg, fb, sr, sg, sb, lit
    if mode == ANALYTIC:
        ts = sphere_t(ox, oy, oz, dx, dy, dz, prm)
        tp = plane_t(ox, oy, oz, dx, dy, dz, prm)
        if ts > 0.0 and (tp <= 0.0 or ts <= tp):
            region, t = SPHERE, ts
        elif tp > 0.0:
            region, t = PLANE, tp
        else:
            return 0, z, z, z, z, z, z, z, z, z, z
        px, py, pz = ox + t * dx, oy + t * dy, oz + t * dz
    elif mode == CENTRE:
        px, py, pz = ox + t * dx, oy + t * dy, oz + t * dz
        region, _ = _nearer(px, py, pz, prm)
    else:
        region, px, py, pz = _snap(ox, oy, oz, dx, dy, dz, t, prm)
    lx, ly, lz, dist, inv_d2 = to_light(px, py, pz, prm)
    v = prm[ONE]
    if region == SPHERE:
        nx, ny, nz = sphere_normal(px, py, pz, prm)
        if mode == CENTRE and segment_blocked(px, py, pz, lx, ly, lz, dist, prm):
            v = z
    else:
        nx, ny, nz = z, z, prm[ONE]
        if segment_blocked(px, py, pz, lx, ly, lz, dist, prm):
            v = z
    ar, ag, ab, fr, fg, fb, sr, sg, sb, lit = shade(region, nx, ny, nz, -dx, -dy, -dz,
                                                    lx, ly, lz, inv_d2, v, prm)
    return region, ar, ag, ab, fr, fg, fb, sr, sg, sb, lit


@njit(**TRACE_SCALAR)
def inputs_any(o, d, depth, opacity, normal, labels, vis, mode, has_opacity, y, x, prm):
    """The ray at (y, x) in float64, d normalised; the depth inputs as constants (unused)."""
    dx, dy, dz = float(d[y, x, 0]), float(d[y, x, 1]), float(d[y, x, 2])
    inv = 1.0 / math.sqrt(dx * dx + dy * dy + dz * dz)
    i, j = (y if o.shape[0] > 1 else 0), (x if o.shape[1] > 1 else 0)  # o may be (1, 1, 3)
    ox, oy, oz = float(o[i, j, 0]), float(o[i, j, 1]), float(o[i, j, 2])
    return ox, oy, oz, dx * inv, dy * inv, dz * inv, 0.0, 1.0, 0.0, 0.0, 0.0, np.int64(0), 1.0


@njit(**TRACE_SCALAR)
def begin_row_any(prm, scratch, i):
    """Row i's BVH stack and shadow hint (its last blocker, `relight.shapes.bvh.any_hit_hinted`;
    none yet: -1), views of ``scratch`` (H, STACK + 1) int32."""
    scratch[i, STACK] = -1
    return scratch[i, :STACK], scratch[i, STACK:]


@njit(**TRACE_SCALAR)
def zero_any(prm):
    """A literal float64 zero (folded away: the sums start from the first sample)."""
    return 0.0


@njit(**TRACE_SCALAR)
def blank_any(z):
    """Nothing to keep: `pick_any` stores the (k//2, k//2) sub-sample's values itself."""
    return 0


@njit(**TRACE_SCALAR)
def pick_any(s, i, j, mask, depth, normal):
    """Store the (k//2, k//2) sub-sample's id, depth (H, W) and normal (H, W, 3) at once
    (nothing carried through the sub-sample loop)."""
    mask[i, j] = s[0]
    depth[i, j] = s[11]
    normal[i, j, 0], normal[i, j, 1], normal[i, j, 2] = s[12], s[13], s[14]
    return 0


@njit(**TRACE_SCALAR)
def _grouped(x):
    """x, opaque to fast-math reassociation (a compare and select that no pass folds away):
    the composite sums (ambient + diffuse) + specular whatever order LLVM would pick."""
    return x if x > -1e300 else -1e300


@njit(**TRACE_SCALAR)
def finish_any(acc, scale, keep, i, j, amb, dif, spe, com, shd, mask, depth, normal):
    """The pixel's shading: the sums times ``scale`` (id, depth and normal: `pick_any`)."""
    a0, a1, a2, f0, f1, f2, s0, s1, s2, lit = acc
    amb[i, j, 0], amb[i, j, 1], amb[i, j, 2] = a0 * scale, a1 * scale, a2 * scale
    dif[i, j, 0], dif[i, j, 1], dif[i, j, 2] = f0 * scale, f1 * scale, f2 * scale
    spe[i, j, 0], spe[i, j, 1], spe[i, j, 2] = s0 * scale, s1 * scale, s2 * scale
    com[i, j, 0] = (_grouped(a0 + f0) + s0) * scale
    com[i, j, 1] = (_grouped(a1 + f1) + s1) * scale
    com[i, j, 2] = (_grouped(a2 + f2) + s2) * scale
    shd[i, j] = lit * scale


@njit(**TRACE_SCALAR)
def sample_any(ray, mode, prm, sph, sph_id, mat, light, amb, plane, lo, hi, first, count, v0,
               e1, e2, tri_obj, tri_n, stack, hint):
    """One unit ray (``ray``: `inputs_any`'s) of any scene, analytic geometry (module
    docstring), from `relight.params.Packed`'s arrays: (id, ambient rgb, diffuse rgb,
    specular rgb, lit, t, normal)."""
    ox, oy, oz, dx, dy, dz = ray[0], ray[1], ray[2], ray[3], ray[4], ray[5]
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
        return oid, ar, ag, ab, z, z, z, z, z, z, z, t, nx, ny, nz
    if not lit_by(px, py, pz, gx, gy, gz, own, light, sph, lo, hi, first, count, v0, e1, e2,
                  stack, hint):
        return oid, ar, ag, ab, z, z, z, z, z, z, z, t, nx, ny, nz
    if n_v <= 0.0:
        return oid, ar, ag, ab, z, z, z, z, z, z, 1.0, t, nx, ny, nz
    e = n_l / d2
    f = e / math.pi
    fr, fg, fb = mat[oid, 0] * light[3] * f, mat[oid, 1] * light[4] * f, mat[oid, 2] * light[5] * f
    sr = sg = sb = z
    if mat[oid, 3] > 0.0:
        r_v = -(2.0 * n_l * nx - lx) * dx - (2.0 * n_l * ny - ly) * dy - (2.0 * n_l * nz - lz) * dz
        if r_v > 0.0:
            lobe = mat[oid, 3] * r_v ** mat[oid, 4] * e
            sr, sg, sb = lobe * light[3], lobe * light[4], lobe * light[5]
    return oid, ar, ag, ab, fr, fg, fb, sr, sg, sb, 1.0, t, nx, ny, nz


ANY = {"inputs": inputs_any, "begin_row": begin_row_any, "shade_sample": sample_any,
       "zero": zero_any, "blank": blank_any, "pick": pick_any, "finish": finish_any}


def any_scene(scene: Scene, o, d, k: int, out: dict, depth=None, normal=None) -> None:
    """Analytic geometry on any scene into ``out`` (`relight.api.allocate`'s arrays), and the
    kept sub-sample's depth (H, W) and normal (H, W, 3) into float32 ``depth``, ``normal``
    (scratch when None); o, d (H*k, W*k, 3) C-contiguous, one float dtype (o may be
    (1, 1, 3), `relight.methods.base.inputs`). Every k runs
    `_pixels`: one kernel per dtype."""
    p = pack_scene(scene)
    b = p.bvh
    geo = (p.spheres, p.sphere_ids, p.mat, p.light, p.ambient, p.plane, b.lo, b.hi, b.first,
           b.count, b.v0, b.e1, b.e2, p.tri_obj, p.tri_n)
    prm = pack(scene, np.float64)[:N_BASE]
    prm[INV_SAMPLES] = 1.0 / (k * k)
    hh, ww = out["shadow"].shape
    depth = np.zeros((hh, ww), np.float32) if depth is None else depth
    normal = np.zeros((hh, ww, 3), np.float32) if normal is None else normal
    dummy = readonly(np.zeros((1, 1), d.dtype))
    over_rows(bind(_pixels, "exact_any", sample_any, ANY, TRACE_KERNEL), hh,
              (readonly(o), readonly(d), dummy, dummy, readonly(np.zeros((1, 1, 3), d.dtype)),
               readonly(np.zeros((1, 1), np.uint8)), dummy, ANALYTIC, False, int(k),
               tuple(prm), *geo, out["ambient"], out["diffuse"], out["specular"],
               out["composite"], out["shadow"], out["mask"], depth, normal,
               np.empty((hh, STACK + 1), np.int32)),
              (k if o.shape[0] == d.shape[0] else 0, k, 0, 0, 0, 0, 0, 0, 0, 0, 0, *(0,) * 15,
               *(1,) * 9))


def domain_warnings(scene: Scene) -> list[str]:
    """``exact`` is the model itself: valid for every scene the contract accepts."""
    return []


METHOD = KernelMethod(
    name="exact",
    sample=sample,
    params=lambda scene, dtype, rays_d: pack(scene, dtype),
    domain_warnings=domain_warnings,
    priors=("shapes", "centre", "none"),
    summary="the contract's shading model in closed form (ray-sphere, ray-plane, shadow ray)",
    any_scene=any_scene,
    any_priors=("none",),
    albedo_linear=True,
)
