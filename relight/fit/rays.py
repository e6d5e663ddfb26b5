"""Closed-form ray and segment tests against a sphere and a horizontal plane (numpy).

Shapes: origins and directions (..., 3) (directions unit length), results (...).
"""

from __future__ import annotations

import numpy as np


def sphere_t(o: np.ndarray, d: np.ndarray, c, r: float) -> np.ndarray:
    """(...) distance to the first hit of the sphere (c, r), inf where the ray misses."""
    oc = o - np.asarray(c, dtype=np.float64)
    b = np.einsum("...i,...i->...", oc, d)
    q = oc - b[..., None] * d
    disc = r * r - np.einsum("...i,...i->...", q, q)
    s = np.sqrt(np.maximum(disc, 0.0))
    t = -b - s
    t = np.where(t > 1e-9, t, -b + s)
    return np.where((disc >= 0.0) & (t > 1e-9), t, np.inf)


def plane_t(o: np.ndarray, d: np.ndarray, height: float,
            extent: float = np.inf) -> np.ndarray:
    """(...) distance to the plane z = height (within the square of half side extent), inf
    where the ray misses it."""
    dz = d[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (height - o[..., 2]) / dz
    p = o + np.where(np.isfinite(t), t, 0.0)[..., None] * d
    inside = np.maximum(np.abs(p[..., 0]), np.abs(p[..., 1])) <= extent
    return np.where(np.isfinite(t) & (t > 1e-9) & inside, t, np.inf)


def first_hit(o: np.ndarray, d: np.ndarray, c, r: float, height: float,
              extent: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """(t (...), label (...) uint8: 0 none, 1 sphere, 2 plane) of the nearest hit."""
    ts = sphere_t(o, d, c, r)
    tp = plane_t(o, d, height, extent)
    t = np.minimum(ts, tp)
    lab = np.where(~np.isfinite(t), 0, np.where(ts <= tp, 1, 2)).astype(np.uint8)
    return t, lab
