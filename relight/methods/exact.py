"""``exact``: the contract's shading model in closed form.

Geometry, per sub-sample ray, by geometry mode (`relight.params`; DESIGN.md "Methods"):
- ``ANALYTIC`` (no depth): the nearer of the ray-sphere and ray-plane (square) hits.
- with depth (``oracle`` or ``nerf``), background where ``opacity < 0.5`` or ``depth <= 0``
  (and, prior ``none``, where the label is 0); otherwise, by prior:
  - ``SHAPES``: the depth point ``o + depth d`` picks the shape it is nearer to (distance to
    the sphere's surface against distance to the square) and is snapped onto it: the ray's
    own hit, or where the ray misses it (a NeRF silhouette a little too wide), the closest
    point of the shape to the depth point.
  - ``CENTRE``: the depth point itself, the nearer shape as above; normal from the known
    centre (sphere) or +z (plane); the shadow ray from the point tested against the sphere.
  - ``NONE``: the depth point, the source's normal (normalised; a zero normal shades as
    ambient only), the material of the source's label, and the source's visibility in
    [0, 1] multiplying E; nothing from the scene's shapes. The visibility is a transmittance
    to the light with the point's own object included, so a point the light reaches (above
    ``VISIBLE_LIT``) counts as lit in ``shadow`` whatever its normal's n.l (its E stays
    max(0, n.l)): a normal tilted away from a grazing light on a flat surface does not
    shadow it (evidence: ``python -m benchmarks.nerf_relight``; docs/decisions.md).
Other scenes (several spheres, meshes): analytic geometry is `relight.shapes.exact.render_exact`
(closed-form spheres with mutual shadows, meshes through a BVH); prior ``none`` as above, one
material row per object; priors ``shapes`` and ``centre``, which need the single known
sphere, are refused. Shading: `relight.shading.shade` (a sphere point of ``ANALYTIC`` or
``SHAPES`` is lit exactly where n.l > 0; plane points test the shadow segment).
"""

from __future__ import annotations

import math

from numba import njit

from core.scene import Scene
from relight.intersect import plane_t, segment_blocked, sphere_t
from relight.jit import SCALAR
from relight.methods.base import KernelMethod
from relight.params import (
    ANALYTIC,
    CENTRE,
    CX,
    CY,
    CZ,
    EPS,
    NONE,
    ONE,
    PE,
    PH,
    ZERO,
    R,
    pack,
)
from relight.shading import PLANE, SPHERE, shade, sphere_normal, to_light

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


def any_scene(scene: Scene, o, d, k: int, out: dict) -> None:
    """Analytic geometry on any scene: `relight.shapes.exact.render_exact` into ``out``."""
    from relight.shapes.exact import render_exact

    render_exact(scene, o, d, k, out=out)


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
)
