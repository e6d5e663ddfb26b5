"""Normals from a robust local plane or sphere fit of a depth map's surface points (image space).

For every pixel with a point, the neighbours in a ``window`` x ``window`` patch around it that
have a point and (when ``labels`` are given) the same object id are fitted with a plane by
weighted PCA: the normal is the eigenvector of the smallest eigenvalue of the weighted
covariance (``model="plane"``), or the gradient at the pixel's point of an algebraic sphere
fitted to them (``model="sphere"``: Pratt's fit, u0 + u.x + u4 |x|^2 = 0 with |u|^2 - 4 u0 u4 =
1, which becomes a plane as u4 -> 0; the local fit of point-set surfaces by algebraic spheres),
turned to face the camera. Robust: after the plain fit, ``iterations`` rounds of Cauchy
reweighting by each neighbour's distance to the current fit (scale ``scale`` world units) push
out floaters and the other side of a depth step. Uses only the depth map (and the labels),
nothing about the shapes.

Measured (``python -m benchmarks.nerf_relight ... --improve``, the 5000-step RGBA NeRF of
an untuned scene, 4 unseen views at k = 2): on the NeRF's depth points these fits do not beat
`nerf.normals`' smoothed gradient (sphere / plane mean error 7.9 / 8.7 degrees): sphere fit,
window 21: 7.5 / 9.6; plane fit, window 15: 8.8 / 10.7; relit composite 27.5 and 26.7 dB
against 27.95. On points with white noise they do (``tests/test_nerf_fit_normals.py``): the
NeRF's depth error is smooth bumps, not noise a local fit averages out.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

DEFAULT_WINDOW = 9
DEFAULT_SCALE = 0.02
DEFAULT_ITERATIONS = 2


def _windows(a: np.ndarray, r: int) -> np.ndarray:
    """(h, w, ...) -> (h, w, (2r+1)^2, ...) patches, edges padded with zeros."""
    pad = [(r, r), (r, r)] + [(0, 0)] * (a.ndim - 2)
    p = np.pad(a, pad)
    win = sliding_window_view(p, (2 * r + 1, 2 * r + 1), axis=(0, 1))
    # win: (h, w, ..., 2r+1, 2r+1) -> (h, w, (2r+1)^2, ...)
    win = np.moveaxis(win.reshape(*win.shape[:-2], -1), -1, 2)
    return win


def _smallest_eigvec(cov: np.ndarray) -> np.ndarray:
    """(n, 3, 3) symmetric -> (n, 3) unit eigenvectors of the smallest eigenvalue."""
    _, vec = np.linalg.eigh(cov)
    return vec[..., :, 0]


_PRATT_INV = np.linalg.inv(np.array([[0, 0, 0, 0, -2], [0, 1, 0, 0, 0], [0, 0, 1, 0, 0],
                                    [0, 0, 0, 1, 0], [-2, 0, 0, 0, 0]], np.float64))


def _sphere_fit(q: np.ndarray, wgt: np.ndarray, c: np.ndarray, h: float):
    """Weighted Pratt sphere fit of patches ``q`` (n, m, 3) (weights (n, m)) in coordinates
    centred on ``c`` (n, 3) and scaled by ``h``: returns the unit gradient at c (n, 3), the
    signed distances of the patch points (n, m) and of c itself (n,), along the gradient."""
    x = (q - c[:, None]) / h
    z = np.concatenate([np.ones(x.shape[:2] + (1,)), x, (x * x).sum(-1, keepdims=True)], -1)
    mm = np.einsum("nm,nmi,nmj->nij", wgt, z, z)
    val, vec = np.linalg.eig(_PRATT_INV @ mm)
    val = np.where(val.real > -1e-9 * np.abs(val.real).max(-1, keepdims=True) - 1e-15,
                   val.real, np.inf)
    u = np.take_along_axis(vec.real, np.argmin(val, -1)[:, None, None], 2)[..., 0]
    g = u[:, 1:4]                                      # gradient at c (x = 0)
    n = g / np.maximum(np.linalg.norm(g, axis=-1, keepdims=True), 1e-12)
    grad = u[:, None, 1:4] + 2.0 * u[:, None, 4:5] * x
    dist = (z @ u[..., None])[..., 0] / np.maximum(np.linalg.norm(grad, axis=-1), 1e-12) * h
    return n, dist, u[:, 0] / np.maximum(np.linalg.norm(g, axis=-1), 1e-12) * h


def depth_fit_normals(points: np.ndarray, valid: np.ndarray, view_dirs: np.ndarray,
                      labels: np.ndarray | None = None, *, window: int = DEFAULT_WINDOW,
                      scale: float = DEFAULT_SCALE, iterations: int = DEFAULT_ITERATIONS,
                      model: str = "plane", surface: bool = False):
    """(h, w, 3) unit world normals (0 where ``valid`` is False).

    ``points`` (h, w, 3) world surface points (o + depth * d), ``valid`` (h, w) bool,
    ``view_dirs`` (h, w, 3) ray directions (the normal is flipped to face against them),
    ``labels`` (h, w) object ids or None; ``window`` odd patch size in pixels;
    ``model`` ``plane`` or ``sphere`` (module docstring). With ``surface`` also returns
    (h, w) the signed distance along each ray from the pixel's point to the fitted surface
    (add it to the depth to put the point on the fit; 0 where not valid).
    """
    if model not in ("plane", "sphere"):
        raise ValueError(f"model: expected 'plane' or 'sphere', got {model!r}")
    if window < 3 or window % 2 == 0:
        raise ValueError(f"window: expected an odd integer >= 3, got {window!r}")
    h, w = valid.shape
    r = window // 2
    pts = np.where(valid[..., None], points, 0.0).astype(np.float64)
    idx = np.flatnonzero(valid.ravel())
    out = np.zeros((h * w, 3), np.float32)
    shift = np.zeros(h * w, np.float32)
    if idx.size == 0:
        return (out.reshape(h, w, 3), shift.reshape(h, w)) if surface else out.reshape(h, w, 3)
    # the patches of the valid pixels only, in chunks (memory: chunk * window^2 * 3)
    wp = _windows(pts, r).reshape(h * w, -1, 3)
    wv = _windows(valid, r).reshape(h * w, -1)
    wl = None if labels is None else _windows(np.asarray(labels), r).reshape(h * w, -1)
    lab = None if labels is None else np.asarray(labels).ravel()
    for s in range(0, idx.size, 8192):
        i = idx[s:s + 8192]
        q = wp[i]                                     # (n, m, 3)
        m = wv[i].astype(np.float64)                  # (n, m)
        if wl is not None:
            m = m * (wl[i] == lab[i][:, None])
        c = pts.reshape(-1, 3)[i]                     # (n, 3) the pixel's own point
        wgt = m
        n = None
        for it in range(iterations + 1):
            if model == "sphere":
                n, dist, sdist = _sphere_fit(q, wgt, c, 0.1)
                wgt = m / (1.0 + (dist / scale) ** 2)
                continue
            sw = wgt.sum(1, keepdims=True)
            mu = (wgt[..., None] * q).sum(1) / np.maximum(sw, 1e-12)
            dq = q - mu[:, None]
            cov = np.einsum("nm,nmi,nmj->nij", wgt, dq, dq)
            n = _smallest_eigvec(cov)
            if it < iterations:
                dist = np.einsum("nmi,ni->nm", q - c[:, None], n)
                wgt = m / (1.0 + (dist / scale) ** 2)
        d = view_dirs.reshape(-1, 3)[i]
        flip = np.einsum("ni,ni->n", n, d) > 0
        n[flip] = -n[flip]
        out[i] = n
        if surface:  # the fit's plane (or sphere's tangent plane) at the pixel
            mu = ((wgt[..., None] * q).sum(1) / np.maximum(wgt.sum(1), 1e-12)[:, None]
                  if model == "plane" else c - np.where(flip, -1.0, 1.0)[:, None] * n
                  * sdist[:, None])
            cos = np.minimum(np.einsum("ni,ni->n", n, d), -0.05)
            shift[i] = np.einsum("ni,ni->n", mu - c, n) / cos
    if surface:
        return out.reshape(h, w, 3), shift.reshape(h, w)
    return out.reshape(h, w, 3)
