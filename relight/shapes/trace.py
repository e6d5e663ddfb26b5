"""First hits and shadow rays against every object of a scene (compiled scalar functions).

Arguments are `relight.shapes.pack.Packed`'s arrays; the mesh part is the BVH of
`relight.shapes.bvh` (``lo, hi, first, count, v0, e1, e2``), ``tri_n`` the stored
triangles' vertex normals. Directions are unit length; everything is float64.

`first_hit` returns (object id, t, point, shading normal, geometric normal): a sphere's and
the plane's own normal, a mesh's vertex normals interpolated with the barycentrics and
normalised (Mitsuba's shading normal) and its face normal. `lit_by` is the shadow ray as
Mitsuba spawns it (``Interaction::spawn_ray_to``): the origin moved off the surface along the
geometric normal, towards the light, by (1 + max |p_i|) * 1500 * 2^-24, and the segment
short of the light by a factor 1 - 15000 * 2^-24; a sphere never shadows its own lit side,
so a sphere point skips its own sphere.
"""

from __future__ import annotations

import math

from numba import njit

from relight.shapes.bvh import BIG, any_hit_hinted, closest_hit
from relight.shapes.jit import CALLED, SCALAR

RAY_EPS = 1500.0 * 2.0 ** -24
SHADOW_EPS = 10.0 * RAY_EPS


@njit(**SCALAR)
def sphere_hit(ox, oy, oz, dx, dy, dz, sph, s, t_min):
    """Nearest t > t_min on sphere s (rows of ``sph``: centre, radius), or BIG."""
    ocx, ocy, ocz = ox - sph[s, 0], oy - sph[s, 1], oz - sph[s, 2]
    b = ocx * dx + ocy * dy + ocz * dz
    qx, qy, qz = ocx - b * dx, ocy - b * dy, ocz - b * dz
    disc = sph[s, 3] * sph[s, 3] - (qx * qx + qy * qy + qz * qz)
    if disc < 0.0:
        return BIG
    r = math.sqrt(disc)
    if -b - r > t_min:
        return -b - r
    if -b + r > t_min:
        return -b + r
    return BIG


@njit(**CALLED)
def first_hit(ox, oy, oz, dx, dy, dz, sph, sph_id, plane, lo, hi, first, count, v0, e1, e2,
              tri_obj, tri_n, stack):
    """(id, t, px, py, pz, nx, ny, nz, gx, gy, gz, sphere index or -1); id 0 on a miss."""
    best, oid, which = BIG, 0, -1
    if dz != 0.0:
        t = (plane[0] - oz) / dz
        if t > 1e-9 and abs(ox + t * dx) <= plane[1] and abs(oy + t * dy) <= plane[1]:
            best, oid = t, 2
    for s in range(sph.shape[0]):
        t = sphere_hit(ox, oy, oz, dx, dy, dz, sph, s, 1e-9)
        if t < best:
            best, oid, which = t, sph_id[s], s
    tm, j, u, v = closest_hit(ox, oy, oz, dx, dy, dz, best, lo, hi, first, count, v0, e1, e2,
                              stack)
    z = 0.0
    if j >= 0:
        best, oid = tm, tri_obj[j]
    if oid == 0:
        return 0, z, z, z, z, z, z, z, z, z, z, -1
    px, py, pz = ox + best * dx, oy + best * dy, oz + best * dz
    if j >= 0:
        w = 1.0 - u - v
        nx = w * tri_n[j, 0, 0] + u * tri_n[j, 1, 0] + v * tri_n[j, 2, 0]
        ny = w * tri_n[j, 0, 1] + u * tri_n[j, 1, 1] + v * tri_n[j, 2, 1]
        nz = w * tri_n[j, 0, 2] + u * tri_n[j, 1, 2] + v * tri_n[j, 2, 2]
        inv = 1.0 / max(math.sqrt(nx * nx + ny * ny + nz * nz), 1e-30)
        gx = e1[j, 1] * e2[j, 2] - e1[j, 2] * e2[j, 1]
        gy = e1[j, 2] * e2[j, 0] - e1[j, 0] * e2[j, 2]
        gz = e1[j, 0] * e2[j, 1] - e1[j, 1] * e2[j, 0]
        ginv = 1.0 / max(math.sqrt(gx * gx + gy * gy + gz * gz), 1e-30)
        return (oid, best, px, py, pz, nx * inv, ny * inv, nz * inv, gx * ginv, gy * ginv,
                gz * ginv, -1)
    if oid == 2:
        return oid, best, px, py, pz, z, z, 1.0, z, z, 1.0, -1
    inv = 1.0 / sph[which, 3]
    nx, ny, nz = (px - sph[which, 0]) * inv, (py - sph[which, 1]) * inv, (pz - sph[which, 2]) * inv
    return oid, best, px, py, pz, nx, ny, nz, nx, ny, nz, which


@njit(**CALLED)
def lit_by(px, py, pz, gx, gy, gz, own, light, sph, lo, hi, first, count, v0, e1, e2, stack,
           hint):
    """True when the segment from the surface point p (geometric normal g, sphere index
    ``own`` or -1) to the light is unblocked. ``hint``: int32 (1,), the last triangle found
    blocking a shadow ray (`relight.shapes.bvh.any_hit_hinted`; -1 for none)."""
    mag = (1.0 + max(abs(px), abs(py), abs(pz))) * RAY_EPS
    if gx * (light[0] - px) + gy * (light[1] - py) + gz * (light[2] - pz) < 0.0:
        mag = -mag
    ox, oy, oz = px + mag * gx, py + mag * gy, pz + mag * gz
    dx, dy, dz = light[0] - ox, light[1] - oy, light[2] - oz
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    inv = 1.0 / dist
    dx, dy, dz = dx * inv, dy * inv, dz * inv
    t_max = dist * (1.0 - SHADOW_EPS)
    for s in range(sph.shape[0]):
        if s != own and sphere_hit(ox, oy, oz, dx, dy, dz, sph, s, 0.0) < t_max:
            return False
    return not any_hit_hinted(ox, oy, oz, dx, dy, dz, t_max, lo, hi, first, count, v0, e1, e2,
                              stack, hint)
