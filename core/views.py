"""Held-out views: cameras at least some angle from every training view.

The angle between two views is the angle between their directions from the target (the
world origin), so "5 degrees from every training view" means no training camera sits within
a 5 degree cone around an evaluation camera's direction. The matrix (`validation.cases`) and
the benchmark (`reference.benchmark`) both draw their evaluation views here.
"""

from __future__ import annotations

import math

import numpy as np

from core.cameras import Camera, hemisphere_views

VIEW_SEED_OFFSET = 10_000  # held-out views come from their own seeded stream
CANDIDATES_PER_VIEW = 64


def _direction(c2w: np.ndarray, target=(0.0, 0.0, 0.0)) -> np.ndarray:
    d = np.asarray(c2w)[:3, 3] - np.asarray(target)
    return d / np.linalg.norm(d)


def view_angles(cameras: list[Camera], training: list[np.ndarray]) -> list[float]:
    """Degrees from each camera to its nearest training view (directions from the target);
    inf for every camera when there is no training view."""
    if not training:
        return [math.inf] * len(cameras)
    t = np.stack([_direction(m) for m in training])
    out = []
    for c in cameras:
        cos = np.clip(t @ _direction(c.c2w), -1.0, 1.0)
        out.append(float(np.degrees(np.arccos(cos.max()))))
    return out


def held_out_views(n: int, res: int, training: list[np.ndarray], min_angle_deg: float,
                   seed: int, *, name: str = "v{:03d}", field: str = "views") -> list[Camera]:
    """The first ``n`` views (``res`` x ``res``) of the stream seeded ``VIEW_SEED_OFFSET +
    seed`` that are at least ``min_angle_deg`` from every ``training`` c2w, named
    ``name.format(i)`` (``v000``, ``v001``... by default; the benchmark's ``r_{}``).
    ValueError naming ``field`` when too few candidates are far enough."""
    cand_n = n * CANDIDATES_PER_VIEW
    mats = hemisphere_views(cand_n, seed=VIEW_SEED_OFFSET + seed)
    cands = [Camera(m, res, res) for m in mats]
    angles = view_angles(cands, training)
    kept = [c for c, a in zip(cands, angles, strict=True) if a >= min_angle_deg]
    if len(kept) < n:
        raise ValueError(f"{field}: only {len(kept)} of {cand_n} candidate views are "
                         f"{min_angle_deg:g} deg from every training view")
    return [Camera(c.c2w, c.w, c.h, name=name.format(i)) for i, c in enumerate(kept[:n])]
