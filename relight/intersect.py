"""Every ray test of `relight`: spheres, the square plane, shadow segments, scene first hits.

Compiled scalar functions (inlined into the kernels, so they run under the kernel's flags):
- `ray_sphere`, `ray_plane`: the one ray-sphere and ray-plane test, values as plain floats;
  `sphere_t`, `plane_t`, `segment_blocked`, `unit` read the one-sphere kernels' packed
  array ``prm`` (`relight.params.pack`, floats of the kernel's dtype);
- `first_hit`, `lit_by`: against every object of a scene, from `relight.params.Packed`'s
  float64 arrays, meshes through the BVH of `relight.shapes.bvh` (``lo, hi, first, count,
  v0, e1, e2``; ``tri_n`` the stored triangles' vertex normals).
Directions are unit length. `first_hit` returns (object id, t, point, shading normal,
geometric normal, sphere index): a mesh's shading normal is its vertex normals interpolated
with the barycentrics and normalised (Mitsuba's). `lit_by` is the shadow ray as Mitsuba
spawns it (``Interaction::spawn_ray_to``): the origin moved off the surface along the
geometric normal, towards the light, by (1 + max |p_i|) * 1500 * 2^-24, the segment short of
the light by a factor 1 - 15000 * 2^-24; a sphere point skips its own sphere (a sphere never
shadows its own lit side).
The numpy forms for fitting, (..., 3) rays to (...) results with inf on a miss, are
`sphere_t_np`, `plane_t_np`, `first_hit_np`: the same formulas, vectorised.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from relight.jit import SCALAR, TRACE_SCALAR
from relight.params import CX, CY, CZ, EPS, ONE, PE, PH, UNIT_TOL, R
from relight.shapes.bvh import BIG, any_hit_hinted, closest_hit

RAY_EPS = 1500.0 * 2.0 ** -24
SHADOW_EPS = 10.0 * RAY_EPS


def ray_sphere(ox, oy, oz, dx, dy, dz, cx, cy, cz, r, t_min, miss):
    """Nearest t > t_min on the sphere (c, r), or ``miss``.

    Uses the perpendicular-distance form of the discriminant (r^2 - |q|^2, q the offset of the
    closest approach), which keeps float32 accurate at a distance of many radii; an origin
    inside the sphere gets the far root.
    """
    ocx, ocy, ocz = ox - cx, oy - cy, oz - cz
    b = ocx * dx + ocy * dy + ocz * dz
    qx, qy, qz = ocx - b * dx, ocy - b * dy, ocz - b * dz
    disc = r * r - (qx * qx + qy * qy + qz * qz)
    if disc < 0.0:
        return miss
    s = math.sqrt(disc)
    t = -b - s
    if t > t_min:
        return t
    t = -b + s
    if t > t_min:
        return t
    return miss


def ray_plane(ox, oy, oz, dx, dy, dz, height, extent, t_min, miss):
    """t > t_min where the ray meets the square z = height of half side ``extent``, or
    ``miss``."""
    if dz == 0.0:
        return miss
    t = (height - oz) / dz
    if t <= t_min:
        return miss
    if abs(ox + t * dx) > extent or abs(oy + t * dy) > extent:
        return miss
    return t


# one definition each, compiled apart for the two kernel families: a helper inlined into both
# made the one-sphere kernels' last bits depend on which compiled first in a process
_ray_sphere, _ray_plane = njit(**TRACE_SCALAR)(ray_sphere), njit(**TRACE_SCALAR)(ray_plane)
ray_sphere, ray_plane = njit(**SCALAR)(ray_sphere), njit(**SCALAR)(ray_plane)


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
    """Distance to the first hit of prm's sphere along the ray (t > EPS), or -1 if none."""
    return ray_sphere(ox, oy, oz, dx, dy, dz, prm[CX], prm[CY], prm[CZ], prm[R], prm[EPS],
                      -prm[ONE])


@njit(**SCALAR)
def plane_t(ox, oy, oz, dx, dy, dz, prm):
    """Distance to prm's square plane along the ray (t > EPS), or -1 if none."""
    return ray_plane(ox, oy, oz, dx, dy, dz, prm[PH], prm[PE], prm[EPS], -prm[ONE])


@njit(**SCALAR)
def segment_blocked(px, py, pz, lx, ly, lz, dist, prm):
    """True if the segment from p along unit l, length dist, meets prm's sphere; p and the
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


@njit(**TRACE_SCALAR)
def first_hit(ox, oy, oz, dx, dy, dz, sph, sph_id, plane, lo, hi, first, count, v0, e1, e2,
              tri_obj, tri_n, stack):
    """(id, t, px, py, pz, nx, ny, nz, gx, gy, gz, sphere index or -1); id 0 on a miss.
    ``stack``: int32 scratch of `relight.shapes.bvh.STACK` entries."""
    best, oid, which = BIG, 0, -1
    t = _ray_plane(ox, oy, oz, dx, dy, dz, plane[0], plane[1], 1e-9, BIG)
    if t < best:
        best, oid = t, 2
    for s in range(sph.shape[0]):
        t = _ray_sphere(ox, oy, oz, dx, dy, dz, sph[s, 0], sph[s, 1], sph[s, 2], sph[s, 3],
                       1e-9, BIG)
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


@njit(**TRACE_SCALAR)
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
        if s != own and _ray_sphere(ox, oy, oz, dx, dy, dz, sph[s, 0], sph[s, 1], sph[s, 2],
                                   sph[s, 3], 0.0, BIG) < t_max:
            return False
    return not any_hit_hinted(ox, oy, oz, dx, dy, dz, t_max, lo, hi, first, count, v0, e1, e2,
                              stack, hint)


def sphere_t_np(o: np.ndarray, d: np.ndarray, c, r: float) -> np.ndarray:
    """(...) distance to the first hit (t > 1e-9) of the sphere (c, r), inf on a miss."""
    oc = o - np.asarray(c, dtype=np.float64)
    b = np.einsum("...i,...i->...", oc, d)
    q = oc - b[..., None] * d
    disc = r * r - np.einsum("...i,...i->...", q, q)
    s = np.sqrt(np.maximum(disc, 0.0))
    t = -b - s
    t = np.where(t > 1e-9, t, -b + s)
    return np.where((disc >= 0.0) & (t > 1e-9), t, np.inf)


def plane_t_np(o: np.ndarray, d: np.ndarray, height: float,
               extent: float = np.inf) -> np.ndarray:
    """(...) distance to the plane z = height (within the square of half side extent), inf
    where the ray misses it."""
    dz = d[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (height - o[..., 2]) / dz
    p = o + np.where(np.isfinite(t), t, 0.0)[..., None] * d
    inside = np.maximum(np.abs(p[..., 0]), np.abs(p[..., 1])) <= extent
    return np.where(np.isfinite(t) & (t > 1e-9) & inside, t, np.inf)


def first_hit_np(o: np.ndarray, d: np.ndarray, c, r: float, height: float,
                 extent: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """(t (...), label (...) uint8: 0 none, 1 sphere, 2 plane) of the nearest hit of the
    sphere (c, r) and the plane."""
    ts = sphere_t_np(o, d, c, r)
    tp = plane_t_np(o, d, height, extent)
    t = np.minimum(ts, tp)
    lab = np.where(~np.isfinite(t), 0, np.where(ts <= tp, 1, 2)).astype(np.uint8)
    return t, lab
