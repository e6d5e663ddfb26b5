"""`nerf.fit_normals`: the local sphere fit recovers a noisy sphere's normals; a local plane fit
of the same points (the twin) cannot, at the same window."""

from __future__ import annotations

import numpy as np
import pytest

from core.cameras import Camera, look_at
from nerf.fit_normals import depth_fit_normals

FLOOR_DEG = 3.0  # sphere fit, window 15, 160 px: measured 1.98 deg; the plane fit 4.05 deg


def _scene(res: int = 160):
    """Depth points of a sphere on a plane seen from (3, 1, 2), with 0.02 noise along the
    rays: (points, valid, dirs, labels, true normals, true depth, noisy depth)."""
    o, d = Camera(look_at((3.0, 1.0, 2.0)), res, res).rays(1)
    c, r = np.array([0.2, 0.1, 0.55]), 0.55
    oc = o - c
    b = (oc * d).sum(-1)
    disc = b * b - ((oc * oc).sum(-1) - r * r)
    ts = np.where(disc > 0, -b - np.sqrt(np.maximum(disc, 0.0)), np.inf)
    tp = np.where(d[..., 2] < 0, -o[..., 2] / np.minimum(d[..., 2], -1e-12), np.inf)
    t = np.minimum(ts, tp)
    labels = np.where(ts < tp, 1, 2).astype(np.uint8)
    valid = np.isfinite(t)
    t = np.where(valid, t, 0.0)
    p = o + t[..., None] * d
    n = np.where((labels == 1)[..., None], (p - c) / r, np.array([0.0, 0.0, 1.0]))
    tn = t + np.random.default_rng(0).normal(0.0, 0.02, t.shape) * valid
    return o + tn[..., None] * d, valid, d, labels, n, t, tn


def _err(model: str) -> tuple[float, float, float]:
    pts, valid, d, labels, n_true, t, tn = _scene()
    n, shift = depth_fit_normals(pts, valid, d, labels, window=15, model=model, surface=True)
    ang = np.degrees(np.arccos(np.clip((n * n_true).sum(-1), -1.0, 1.0)))
    sph = valid & (labels == 1)
    depth_after = np.abs(tn + shift - t)[valid].mean()
    return float(ang[sph].mean()), float(np.abs(tn - t)[valid].mean()), float(depth_after)


@pytest.mark.slow
def test_sphere_fit_recovers_sphere_normals_and_points():
    sphere_deg, before, after = _err("sphere")
    assert sphere_deg <= FLOOR_DEG
    assert after < 0.5 * before  # the points moved onto the fit are closer to the surface


@pytest.mark.slow
def test_plane_fit_twin_misses_the_floor():
    assert _err("plane")[0] > FLOOR_DEG


def test_bad_window():
    pts, valid, d, labels, *_ = _scene(8)
    with pytest.raises(ValueError, match="window"):
        depth_fit_normals(pts, valid, d, labels, window=4)
