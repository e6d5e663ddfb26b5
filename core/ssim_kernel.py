"""The SSIM kernel behind `core.metrics.ssim`: scikit-image's SSIM map, fused into one numba
kernel, with the truth's half kept.

`structural_similarity(..., data_range=L, full=True)` with its defaults (7 x 7 uniform
window, ``reflect`` borders, sample covariance, K1 = 0.01, K2 = 0.03: C1 = (K1 L)^2,
C2 = (K2 L)^2), per channel, then averaged over channels. Here the window sums of the truth
(mean and mean of squares) are computed once per truth image (`TruthStats`) and each test
image needs one fused pass for its own mean, mean of squares, the cross term and the SSIM
formula, in float64. ``tests/test_validation_units.py`` holds it equal to scikit-image
(float64) to 1e-6, and an image equal to the truth at exactly 1 (both sides' window sums
are taken by the same helpers, `_hsums` then `_vsum`, in the same order).

Both kernels work on blocks of consecutive output rows (one per parallel work item), each
keeping the horizontal window sums of the 7 rows its next output row needs in a ring of 7
rows, so the working set (7 x 3 rows of w*c float64: 400 kB at 800 x 3) stays in cache
instead of a (3, h, w*c) array in memory. Every output value is a sum in a fixed order of
its own window's taps, so the map is the same bits for any block size, on any number of
threads, threaded or serial (`core.kernels`); ``benchmarks/metrics_kernels.py`` times them
against a git revision.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from core.kernels import variants

WIN = 7
R = WIN // 2
COV_NORM = WIN * WIN / (WIN * WIN - 1.0)
K1 = 0.01
K2 = 0.03
TILE = 512  # columns (flat values) per tile of the vertical sums and the formula


@numba.njit(cache=True, inline="always")
def _reflect(j: int, n: int) -> int:
    if j < 0:
        return -j - 1
    if j >= n:
        return 2 * n - j - 1
    return j


@numba.njit(cache=True, inline="always")
def _taps(r, lo, hi, c):
    """The 7 views r[lo + d*c : hi + d*c] of a flat row, d = -3 .. 3 (one per tap)."""
    return (r[lo - 3 * c:hi - 3 * c], r[lo - 2 * c:hi - 2 * c], r[lo - c:hi - c], r[lo:hi],
            r[lo + c:hi + c], r[lo + 2 * c:hi + 2 * c], r[lo + 3 * c:hi + 3 * c])


@numba.njit(cache=True)
def _hsums(yr, xr, s, q, p, w, c, cross):
    """Horizontal window sums of one flat row ``yr`` (w*c,): of y into ``s``, of y^2 into
    ``q`` and (``cross``) of y*x, x the row ``xr``, into ``p``; each the 7 taps -3 to 3
    added in that order to 0, borders reflected. The interior is one loop per sum over
    views from index 0 (no negative-index checks: vectorised)."""
    for b in range(2 * R):  # the reflected columns: the first R, then the last R
        j = b if b < R else w - 2 * R + b
        for ch in range(c):
            sv = 0.0
            qv = 0.0
            pv = 0.0
            for d in range(-R, R + 1):
                jj = _reflect(j + d, w) * c + ch
                v = yr[jj]
                sv += v
                qv += v * v
                pv += v * xr[jj]
            t = j * c + ch
            s[t] = sv
            q[t] = qv
            if cross:
                p[t] = pv
    lo = R * c
    hi = (w - R) * c
    m = hi - lo
    y0, y1, y2, y3, y4, y5, y6 = _taps(yr, lo, hi, c)
    so = s[lo:hi]
    for t in range(m):
        so[t] = ((((((0.0 + y0[t]) + y1[t]) + y2[t]) + y3[t]) + y4[t]) + y5[t]) + y6[t]
    qo = q[lo:hi]
    for t in range(m):
        qo[t] = ((((((0.0 + y0[t] * y0[t]) + y1[t] * y1[t]) + y2[t] * y2[t])
                   + y3[t] * y3[t]) + y4[t] * y4[t]) + y5[t] * y5[t]) + y6[t] * y6[t]
    if cross:
        x0, x1, x2, x3, x4, x5, x6 = _taps(xr, lo, hi, c)
        po = p[lo:hi]
        for t in range(m):
            po[t] = ((((((0.0 + y0[t] * x0[t]) + y1[t] * x1[t]) + y2[t] * x2[t])
                       + y3[t] * x3[t]) + y4[t] * x4[t]) + y5[t] * x5[t]) + y6[t] * x6[t]


@numba.njit(cache=True)
def _vsum(ring, k, i, out, t0, t1):
    """out[:t1 - t0] = the vertical window sums of quantity ``k`` at output row ``i``,
    columns t0:t1: the rows i-3 .. i+3 of the ring (row r in slot r mod 7) added in that
    order to 0."""
    a0 = ring[(i - 3 + WIN) % WIN, k, t0:t1]
    a1 = ring[(i - 2 + WIN) % WIN, k, t0:t1]
    a2 = ring[(i - 1 + WIN) % WIN, k, t0:t1]
    a3 = ring[i % WIN, k, t0:t1]
    a4 = ring[(i + 1) % WIN, k, t0:t1]
    a5 = ring[(i + 2) % WIN, k, t0:t1]
    a6 = ring[(i + 3) % WIN, k, t0:t1]
    for t in range(t1 - t0):
        out[t] = ((((((0.0 + a0[t]) + a1[t]) + a2[t]) + a3[t]) + a4[t]) + a5[t]) + a6[t]


@numba.njit(cache=True, error_model="numpy")  # no zero-divisor branch (d1 >= c1 > 0)
def _formula(sy, syy, sxy, uxr, uxxr, ratio, t0, t1, c1, c2):
    """ratio[t0:t1] = SSIM of the window sums ``sy``, ``syy``, ``sxy`` (the tile's, from 0)
    of y, y^2 and x*y against the truth's window means ``uxr``, ``uxxr`` (the row's), with
    the constants ``c1``, ``c2`` of the data range."""
    n = WIN * WIN
    mxs = uxr[t0:t1]
    mxxs = uxxr[t0:t1]
    out = ratio[t0:t1]
    for t in range(t1 - t0):
        uy = sy[t] / n
        uyy = syy[t] / n
        uxy = sxy[t] / n
        mx = mxs[t]
        vx = COV_NORM * (mxxs[t] - mx * mx)
        vy = COV_NORM * (uyy - uy * uy)
        vxy = COV_NORM * (uxy - mx * uy)
        n1 = 2.0 * mx * uy + c1
        n2 = 2.0 * vxy + c2
        d1 = mx * mx + uy * uy + c1
        d2 = vx + vy + c2
        out[t] = (n1 * n2) / (d1 * d2)


def _box_body(x, rows):
    """(h, w, c) -> window means of x and x^2, (2, h, w, c).

    Blocks of ``rows`` output rows in parallel, the horizontal sums of the 7 rows an output
    row needs kept in a ring (`_hsums`, `_vsum`: the arithmetic of `_ssim_body`'s own means,
    so an image equal to the truth scores exactly 1); the result does not depend on
    ``rows``."""
    h, w, c = x.shape
    n = WIN * WIN
    wc = w * c
    xf = x.reshape(h, wc)
    out = np.empty((2, h, wc))
    for b in numba.prange((h + rows - 1) // rows):
        i0 = b * rows
        i1 = min(h, i0 + rows)
        ring = np.empty((WIN, 2, wc))
        for r in range(i0 - R, i1 + R):
            sl = ring[(r + WIN) % WIN]
            xr = xf[_reflect(r, h)]
            _hsums(xr, xr, sl[0], sl[1], sl[1], w, c, False)
            i = r - R
            if i < i0:
                continue
            for k in range(2):
                o = out[k, i]
                _vsum(ring, k, i, o, 0, wc)
                for t in range(wc):
                    o[t] = o[t] / n
    return out.reshape(2, h, w, c)


def _ssim_body(x, ux, uxx, y, rows, c1, c2, out):
    """SSIM map (h, w), mean over channels, of truth x (with its window means) and y, with
    the constants ``c1``, ``c2`` of the data range.

    Blocks of ``rows`` consecutive output rows in parallel; a block keeps the horizontal
    window sums of y, y^2 and x*y of the 7 rows its next output row needs in a ring (7, 3,
    w*c) (row r in slot r mod 7: one new row per output row), then per output row the
    vertical sums and the formula, a tile of columns at a time, so the work stays in cache.
    The sums are taken in the order `_box_body` takes the truth's (tap by tap, -3 to 3,
    from 0, horizontally then vertically), so an image equal to the truth scores exactly 1;
    the result does not depend on ``rows``."""
    h, w, c = x.shape
    wc = w * c
    xf = x.reshape(h, wc)
    yf = y.reshape(h, wc)
    uxf = ux.reshape(h, wc)
    uxxf = uxx.reshape(h, wc)
    for b in numba.prange((h + rows - 1) // rows):
        i0 = b * rows
        i1 = min(h, i0 + rows)
        ring = np.empty((WIN, 3, wc))
        acc = np.empty((3, TILE))
        ratio = np.empty(wc)
        for r in range(i0 - R, i1 + R):
            sl = ring[(r + WIN) % WIN]
            rr = _reflect(r, h)
            _hsums(yf[rr], xf[rr], sl[0], sl[1], sl[2], w, c, True)
            i = r - R
            if i < i0:
                continue
            uxr = uxf[i]
            uxxr = uxxf[i]
            for t0 in range(0, wc, TILE):
                t1 = min(wc, t0 + TILE)
                for k in range(3):
                    _vsum(ring, k, i, acc[k], t0, t1)
                _formula(acc[0], acc[1], acc[2], uxr, uxxr, ratio, t0, t1, c1, c2)
            for j in range(w):
                tot = 0.0
                for ch in range(c):
                    tot += ratio[j * c + ch]
                out[i, j] = tot / c
    return out


# threads only pay off on big images (a loaded machine makes small parallel calls wait)
PARALLEL_MIN = 256 * 256
_ssim_par, _ssim_ser = variants(_ssim_body)
_box_par, _box_ser = variants(_box_body)


def _rows(h: int, w: int) -> int:
    """Output rows per work item: the whole image serially; in parallel about four blocks
    a thread (each block also sums the 6 rows around it), at least 16 rows."""
    if h * w < PARALLEL_MIN:
        return h
    return max(16, -(-h // (4 * numba.get_num_threads())))


def _ssim(x, ux, uxx, y, data_range, out):
    f = _ssim_par if x.shape[0] * x.shape[1] >= PARALLEL_MIN else _ssim_ser
    f(x, ux, uxx, y, _rows(x.shape[0], x.shape[1]), (K1 * data_range) ** 2,
      (K2 * data_range) ** 2, out)
    return out


def _box_mean(x):
    f = _box_par if x.shape[0] * x.shape[1] >= PARALLEL_MIN else _box_ser
    return f(x, _rows(x.shape[0], x.shape[1]))


def _hwc(img: np.ndarray) -> np.ndarray:
    img = np.asarray(img, dtype=np.float64)
    if img.ndim == 2:
        img = img[..., None]
    if img.ndim != 3 or min(img.shape[:2]) < WIN:
        raise ValueError(f"ssim: expected (h, w[, c]) with h, w >= {WIN}, got {img.shape}")
    return np.ascontiguousarray(img)


@dataclass(frozen=True)
class TruthStats:
    """A truth image (h, w, c) float64 and its window means of x and x^2."""

    x: np.ndarray
    ux: np.ndarray
    uxx: np.ndarray

    @classmethod
    def of(cls, truth: np.ndarray) -> TruthStats:
        x = _hwc(truth)
        m = _box_mean(x)
        return cls(x, np.ascontiguousarray(m[0]), np.ascontiguousarray(m[1]))


def ssim_map(truth: np.ndarray | TruthStats, test: np.ndarray, data_range: float,
             out: np.ndarray | None = None) -> np.ndarray:
    """The (h, w) SSIM map of ``test`` against ``truth`` ((h, w[, c])) for a checked
    ``data_range`` (`core.metrics.ssim_map` checks it); written into ``out`` ((h, w) float64,
    C-contiguous) if given."""
    st = truth if isinstance(truth, TruthStats) else TruthStats.of(truth)
    y = _hwc(test)
    if y.shape != st.x.shape:
        raise ValueError(f"ssim: shape {y.shape} does not match the truth's {st.x.shape}")
    h, w = y.shape[:2]
    if out is None:
        out = np.empty((h, w))
    elif out.shape != (h, w) or out.dtype != np.float64 or not out.flags.c_contiguous:
        raise ValueError(f"out: expected a C-contiguous ({h}, {w}) float64 array")
    return _ssim(st.x, st.ux, st.uxx, y, data_range, out)
