"""A region's statistics of one measured image, read in one pass: what `validation.metrics`
reports per region.

For the maps of an image under test (all (h, w): the squared display error ``sq``, the SSIM
map ``smap``, the largest linear error ``err`` and the non-finite flag ``bad``) and a region
(flat pixel indices, or every pixel) one pass gives the mean of ``sq``, the mean of
``smap``, the largest ``err`` and the count of ``bad``, instead of four gathers and four
reductions a region.

The sums are taken over fixed blocks of `BLOCK` pixels, in parallel, and the block sums then
added in order, so the result is the same bits on any number of threads (a Dask worker has
one, a serial run two); the rounding error is that of a sum of `BLOCK` terms plus one of the
block sums (against numpy's pairwise mean: within 1e-14 relative, tested to 1e-13).
"""

from __future__ import annotations

import numba
import numpy as np

from core.kernels import variants

BLOCK = 4096  # pixels a block
PARALLEL_MIN = 1 << 16  # pixels: threads only pay off on big regions


def _stats_body(sq, smap, err, bad, idx, every):
    """(sum sq, sum smap, max err, count bad) over ``idx`` (m,) int64 flat indices, or over
    every pixel if ``every``; the maps flat (n,)."""
    m = sq.shape[0] if every else idx.shape[0]
    nb = (m + BLOCK - 1) // BLOCK
    s_sq = np.zeros(nb)
    s_sm = np.zeros(nb)
    e_mx = np.full(nb, -np.inf)
    n_bad = np.zeros(nb, np.int64)
    for b in numba.prange(nb):
        t0 = b * BLOCK
        t1 = min(m, t0 + BLOCK)
        a = 0.0
        s = 0.0
        e = -np.inf
        n = 0
        for t in range(t0, t1):
            p = t if every else idx[t]
            a += sq[p]
            s += smap[p]
            e = max(e, err[p])
            n += 1 if bad[p] else 0
        s_sq[b] = a
        s_sm[b] = s
        e_mx[b] = e
        n_bad[b] = n
    a = 0.0
    s = 0.0
    e = -np.inf
    n = 0
    for b in range(nb):
        a += s_sq[b]
        s += s_sm[b]
        e = max(e, e_mx[b])
        n += n_bad[b]
    return a, s, e, n


_stats_par, _stats_ser = variants(_stats_body)
_EVERY = np.zeros(0, np.int64)


def region_stats(sq: np.ndarray, smap: np.ndarray, err: np.ndarray, bad: np.ndarray,
                 idx: np.ndarray | None) -> tuple[float, float, float, int]:
    """(mean sq, mean smap, max err, count bad) over the region ``idx`` (flat pixel indices
    (m,), m >= 1) or every pixel (``None``); the maps (h, w) C-contiguous, ``bad`` bool."""
    flat = [np.ascontiguousarray(a).reshape(-1) for a in (sq, smap, err, bad)]
    every = idx is None
    ix = _EVERY if every else np.ascontiguousarray(idx, dtype=np.int64)
    m = flat[0].shape[0] if every else ix.shape[0]
    if m == 0:
        raise ValueError("region: expected at least one pixel")
    f = _stats_par if m >= PARALLEL_MIN else _stats_ser
    a, s, e, n = f(*flat, ix, every)
    return a / m, s / m, float(e), int(n)
