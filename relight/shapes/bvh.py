"""A bounding volume hierarchy over triangles, and exact ray casting through it (numba).

    >>> bvh = build_bvh(vertices, faces)      # vertices (V, 3) float64, faces (F, 3) int
    >>> # inside a kernel: closest_hit(ox, ..., bvh arrays, stack) / any_hit(...) /
    >>> # any_hit_hinted(..., stack, hint)   (shadow rays: the last blocker tried first)

Build: at each node the triangles are sorted by centroid along each of the three axes and
split where the surface area heuristic is lowest over all three (`_sah_split`), at most
`LEAF` triangles per leaf. Nodes are flat arrays: ``lo``, ``hi`` (M, 3) float64
bounds; ``first`` (M,) int32 (an inner node's left child, the right one is ``first + 1``, or a
leaf's first triangle) and ``count`` (M,) int32 (0 for an inner node); a tree of no
triangles is one node with ``first = -1``. Triangles are stored in
leaf order as ``v0``, ``e1 = v1 - v0``, ``e2 = v2 - v0`` (T, 3) float64 with ``tri`` (T,)
int32 the original face index. Ray-triangle: Moller-Trumbore in float64, ``t`` in
``(t_min, t_max)``, barycentrics ``u`` (weight of v1), ``v`` (of v2).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from relight.jit import TRACE_SCALAR

LEAF = 4
BIG = 1e30  # a miss (no infinities: the kernels are compiled with fast math)
STACK = 64  # pending nodes of one traversal (at most the depth + 1)


class Bvh(NamedTuple):
    lo: np.ndarray  # (M, 3) float64
    hi: np.ndarray  # (M, 3) float64
    first: np.ndarray  # (M,) int32
    count: np.ndarray  # (M,) int32
    v0: np.ndarray  # (T, 3) float64
    e1: np.ndarray  # (T, 3) float64
    e2: np.ndarray  # (T, 3) float64
    tri: np.ndarray  # (T,) int32 original face index


@njit(cache=True)
def _area(lo, hi):
    ex, ey, ez = hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]
    return ex * ey + ey * ez + ez * ex


@njit(cache=True)
def _sah_split(tlo, thi, order, s, e):
    """(cost, split index in (s, e)) of triangles sorted along one axis that minimises the
    surface area heuristic: area(left) * n_left + area(right) * n_right."""
    n = e - s
    left = np.empty(n)
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for i in range(n):
        t = order[s + i]
        for a in range(3):
            lo[a] = min(lo[a], tlo[t, a])
            hi[a] = max(hi[a], thi[t, a])
        left[i] = _area(lo, hi) * (i + 1)
    lo[:] = np.inf
    hi[:] = -np.inf
    best, at = np.inf, s + n // 2
    for i in range(n - 1, 0, -1):
        t = order[s + i]
        for a in range(3):
            lo[a] = min(lo[a], tlo[t, a])
            hi[a] = max(hi[a], thi[t, a])
        cost = left[i - 1] + _area(lo, hi) * (n - i)
        if cost < best:
            best, at = cost, s + i
    return best, at


@njit(cache=True)
def _build(tlo, thi, cen, leaf, sah):
    n = len(cen)
    order = np.arange(n)
    m = max(2 * n, 1)
    lo = np.empty((m, 3))
    hi = np.empty((m, 3))
    first = np.zeros(m, np.int32)
    count = np.zeros(m, np.int32)
    st_node = np.empty(m, np.int64)
    st_s = np.empty(m, np.int64)
    st_e = np.empty(m, np.int64)
    st_d = np.empty(m, np.int64)
    st_node[0], st_s[0], st_e[0], st_d[0] = 0, 0, n, 1
    sp, used, depth = 1, 1, 1
    while sp > 0:
        sp -= 1
        node, s, e, dep = st_node[sp], st_s[sp], st_e[sp], st_d[sp]
        depth = max(depth, dep)
        clo = np.full(3, np.inf)
        chi = np.full(3, -np.inf)
        for a in range(3):
            lo[node, a], hi[node, a] = np.inf, -np.inf
        for i in range(s, e):
            t = order[i]
            for a in range(3):
                lo[node, a] = min(lo[node, a], tlo[t, a])
                hi[node, a] = max(hi[node, a], thi[t, a])
                clo[a] = min(clo[a], cen[t, a])
                chi[a] = max(chi[a], cen[t, a])
        ext = chi - clo
        axis = int(np.argmax(ext))
        if e - s <= leaf or ext[axis] <= 0.0:
            first[node], count[node] = s, e - s
            continue
        sub = order[s:e].copy()
        if sah:  # the lowest SAH cost over the three axes' centroid orders
            best, mid, best_order = np.inf, s + (e - s) // 2, sub
            for ax in range(3):
                if ext[ax] <= 0.0:
                    continue
                order[s:e] = sub[np.argsort(cen[sub, ax], kind="mergesort")]
                cost, at = _sah_split(tlo, thi, order, s, e)
                if cost < best:
                    best, mid, best_order = cost, at, order[s:e].copy()
            order[s:e] = best_order
        else:
            order[s:e] = sub[np.argsort(cen[sub, axis], kind="mergesort")]
            mid = s + (e - s) // 2
        first[node], count[node] = used, 0
        st_node[sp], st_s[sp], st_e[sp], st_d[sp] = used, s, mid, dep + 1
        st_node[sp + 1], st_s[sp + 1], st_e[sp + 1], st_d[sp + 1] = used + 1, mid, e, dep + 1
        sp += 2
        used += 2
    return (lo[:used].copy(), hi[:used].copy(), first[:used].copy(), count[:used].copy(),
            order, depth)


def build_bvh(vertices: np.ndarray, faces: np.ndarray) -> Bvh:
    """The BVH of triangles ``faces`` (F, 3) over ``vertices`` (V, 3); deterministic. Its
    depth stays below `STACK` (a traversal keeps at most depth + 1 pending nodes)."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    p = v[f]  # (F, 3, 3)
    args = (p.min(axis=1), p.max(axis=1), p.mean(axis=1), LEAF)
    lo, hi, first, count, order, depth = _build(*args, True)
    if depth >= STACK - 1:  # an unbalanced SAH tree: median splits keep the depth ~log2 F
        lo, hi, first, count, order, depth = _build(*args, False)
    q = p[order]
    c = np.ascontiguousarray
    return Bvh(lo, hi, first, count, c(q[:, 0]), c(q[:, 1] - q[:, 0]), c(q[:, 2] - q[:, 0]),
               order.astype(np.int32))


@njit(**TRACE_SCALAR)
def inverse(x):
    """1 / x, with |x| raised to 1e-30 first (so never an infinity)."""
    if abs(x) < 1e-30:
        return 1e30 if x >= 0.0 else -1e30
    return 1.0 / x


@njit(**TRACE_SCALAR)
def box_enter(ox, oy, oz, ix, iy, iz, lo, hi, node, t_max):
    """Entry distance of the ray (origin o, inverse direction i) into node's box, or BIG
    when it misses the box within [0, t_max]."""
    t0 = (lo[node, 0] - ox) * ix
    t1 = (hi[node, 0] - ox) * ix
    tn, tf = min(t0, t1), max(t0, t1)
    t0 = (lo[node, 1] - oy) * iy
    t1 = (hi[node, 1] - oy) * iy
    tn, tf = max(tn, min(t0, t1)), min(tf, max(t0, t1))
    t0 = (lo[node, 2] - oz) * iz
    t1 = (hi[node, 2] - oz) * iz
    tn, tf = max(tn, min(t0, t1)), min(tf, max(t0, t1))
    tn = max(tn, 0.0)
    if tn <= tf * 1.0000001 and tn < t_max:
        return tn
    return BIG


@njit(**TRACE_SCALAR)
def triangle(ox, oy, oz, dx, dy, dz, v0, e1, e2, j, t_min, t_max):
    """Moller-Trumbore against stored triangle j: (t, u, v), t = BIG on a miss."""
    ax, ay, az = e1[j, 0], e1[j, 1], e1[j, 2]
    bx, by, bz = e2[j, 0], e2[j, 1], e2[j, 2]
    px, py, pz = dy * bz - dz * by, dz * bx - dx * bz, dx * by - dy * bx
    det = ax * px + ay * py + az * pz
    if det == 0.0:
        return BIG, 0.0, 0.0
    inv = 1.0 / det
    sx, sy, sz = ox - v0[j, 0], oy - v0[j, 1], oz - v0[j, 2]
    u = (sx * px + sy * py + sz * pz) * inv
    if u < 0.0 or u > 1.0:
        return BIG, 0.0, 0.0
    qx, qy, qz = sy * az - sz * ay, sz * ax - sx * az, sx * ay - sy * ax
    v = (dx * qx + dy * qy + dz * qz) * inv
    if v < 0.0 or u + v > 1.0:
        return BIG, 0.0, 0.0
    t = (bx * qx + by * qy + bz * qz) * inv
    if t <= t_min or t >= t_max:
        return BIG, 0.0, 0.0
    return t, u, v


@njit(**TRACE_SCALAR)
def closest_hit(ox, oy, oz, dx, dy, dz, t_max, lo, hi, first, count, v0, e1, e2, stack):
    """Nearest triangle hit closer than t_max: (t, stored index, u, v); index -1 on none.
    ``stack`` is an int32 scratch array of `STACK` entries."""
    ix, iy, iz = inverse(dx), inverse(dy), inverse(dz)
    best, bj, bu, bv = t_max, -1, 0.0, 0.0
    if first[0] < 0 or box_enter(ox, oy, oz, ix, iy, iz, lo, hi, 0, best) == BIG:
        return best, bj, bu, bv
    sp = 1
    stack[0] = 0
    while sp > 0:
        sp -= 1
        node = stack[sp]
        if count[node] > 0:
            for j in range(first[node], first[node] + count[node]):
                t, u, v = triangle(ox, oy, oz, dx, dy, dz, v0, e1, e2, j, 0.0, best)
                if t < best:
                    best, bj, bu, bv = t, j, u, v
            continue
        a = first[node]
        ta = box_enter(ox, oy, oz, ix, iy, iz, lo, hi, a, best)
        tb = box_enter(ox, oy, oz, ix, iy, iz, lo, hi, a + 1, best)
        if ta <= tb:  # push the farther first, so the nearer is visited first
            if tb < BIG:
                stack[sp] = a + 1
                sp += 1
            if ta < BIG:
                stack[sp] = a
                sp += 1
        else:
            if ta < BIG:
                stack[sp] = a
                sp += 1
            stack[sp] = a + 1
            sp += 1
    return best, bj, bu, bv


@njit(**TRACE_SCALAR)
def any_hit(ox, oy, oz, dx, dy, dz, t_max, lo, hi, first, count, v0, e1, e2, stack):
    """True when some triangle is hit at 0 < t < t_max (a shadow ray)."""
    return blocker(ox, oy, oz, dx, dy, dz, t_max, lo, hi, first, count, v0, e1, e2, stack) >= 0


@njit(**TRACE_SCALAR)
def any_hit_hinted(ox, oy, oz, dx, dy, dz, t_max, lo, hi, first, count, v0, e1, e2, stack,
                   hint):
    """`any_hit`, trying stored triangle ``hint[0]`` first (int32 (1,), -1: none), and
    setting it to the blocker found. The answer is the same; shadow rays of neighbouring
    pixels are mostly blocked by the same triangle, so keeping the last one found (one hint
    per image row) skips most occluded rays' traversals."""
    j = hint[0]
    if j >= 0:
        t, _, _ = triangle(ox, oy, oz, dx, dy, dz, v0, e1, e2, j, 0.0, t_max)
        if t < BIG:
            return True
    j = blocker(ox, oy, oz, dx, dy, dz, t_max, lo, hi, first, count, v0, e1, e2, stack)
    if j >= 0:
        hint[0] = j
        return True
    return False


@njit(**TRACE_SCALAR)
def blocker(ox, oy, oz, dx, dy, dz, t_max, lo, hi, first, count, v0, e1, e2, stack):
    """A stored triangle hit at 0 < t < t_max (the first met), or -1."""
    if first[0] < 0:
        return -1
    ix, iy, iz = inverse(dx), inverse(dy), inverse(dz)
    sp = 1
    stack[0] = 0
    while sp > 0:
        sp -= 1
        node = stack[sp]
        if box_enter(ox, oy, oz, ix, iy, iz, lo, hi, node, t_max) == BIG:
            continue
        if count[node] > 0:
            for j in range(first[node], first[node] + count[node]):
                t, _, _ = triangle(ox, oy, oz, dx, dy, dz, v0, e1, e2, j, 0.0, t_max)
                if t < BIG:
                    return j
            continue
        stack[sp] = first[node]
        stack[sp + 1] = first[node] + 1
        sp += 2
    return -1
