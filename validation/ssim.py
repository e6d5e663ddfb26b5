"""scikit-image's SSIM map, fused into one numba kernel, with the truth's half kept.

`structural_similarity(..., data_range=1, full=True)` with its defaults (7 x 7 uniform
window, ``reflect`` borders, sample covariance, K1 = 0.01, K2 = 0.03), per channel, then
averaged over channels. Here the window sums of the truth (mean and mean of squares) are
computed once per truth image (`TruthStats`) and each test image needs one fused pass for its
own mean, mean of squares, the cross term and the SSIM formula, in float64.
``tests/test_validation_units.py`` holds it equal to scikit-image (float64) to 1e-6.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

WIN = 7
R = WIN // 2
COV_NORM = WIN * WIN / (WIN * WIN - 1.0)
C1 = 0.01 ** 2
C2 = 0.03 ** 2


@numba.njit(cache=True, inline="always")
def _reflect(j: int, n: int) -> int:
    if j < 0:
        return -j - 1
    if j >= n:
        return 2 * n - j - 1
    return j


def _box_body(x):
    """(h, w, c) -> window means of x and x^2, (h, w, c) each."""
    h, w, c = x.shape
    hs = np.empty((2, h, w, c))
    for i in numba.prange(h):
        for j in range(w):
            for ch in range(c):
                s = 0.0
                q = 0.0
                for d in range(-R, R + 1):
                    v = x[i, _reflect(j + d, w), ch]
                    s += v
                    q += v * v
                hs[0, i, j, ch] = s
                hs[1, i, j, ch] = q
    out = np.empty((2, h, w, c))
    for i in numba.prange(h):
        acc = np.zeros((2, w, c))
        for d in range(-R, R + 1):
            ii = _reflect(i + d, h)
            for k in range(2):
                for j in range(w):
                    for ch in range(c):
                        acc[k, j, ch] += hs[k, ii, j, ch]
        for k in range(2):
            for j in range(w):
                for ch in range(c):
                    out[k, i, j, ch] = acc[k, j, ch] / (WIN * WIN)
    return out


def _ssim_body(x, ux, uxx, y):
    """SSIM map (h, w), mean over channels, of truth x (with its window means) and y.

    Rows in parallel: first the horizontal window sums of y, y^2 and x*y per row, then per
    output row the sum of its 7 rows of those, and the formula. The sums are taken in the
    order `_box_body` takes the truth's (tap by tap, -3 to 3, from 0), so an image equal to
    the truth scores exactly 1. Each row is one flat run of w*c values, and a tap adds the
    row shifted by its offset to the sums (the reflected border columns apart), so the inner
    loops run over contiguous memory (vectorised); every value is the same sum as tap by
    tap per pixel."""
    h, w, c = x.shape
    n = WIN * WIN
    wc = w * c
    hs = np.empty((3, h, wc))
    xf = x.reshape(h, wc)
    yf = y.reshape(h, wc)
    lo = R * c
    hi = (w - R) * c
    for i in numba.prange(h):
        s = hs[0, i]
        q = hs[1, i]
        p = hs[2, i]
        yr = yf[i]
        xr = xf[i]
        for t in range(wc):
            s[t] = 0.0
            q[t] = 0.0
            p[t] = 0.0
        for d in range(-R, R + 1):
            off = d * c
            # borders: reflected columns (the first R, then the last R)
            for b in range(2 * R):
                j = b if b < R else w - 2 * R + b
                jj = _reflect(j + d, w)
                for ch in range(c):
                    v = yr[jj * c + ch]
                    t = j * c + ch
                    s[t] += v
                    q[t] += v * v
                    p[t] += v * xr[jj * c + ch]
            for t in range(lo, hi):
                v = yr[t + off]
                s[t] += v
                q[t] += v * v
                p[t] += v * xr[t + off]
    out = np.empty((h, w))
    uxf = ux.reshape(h, wc)
    uxxf = uxx.reshape(h, wc)
    for i in numba.prange(h):
        acc = np.zeros((3, wc))
        ratio = np.empty(wc)
        for d in range(-R, R + 1):
            ii = _reflect(i + d, h)
            for k in range(3):
                a = acc[k]
                src = hs[k, ii]
                for t in range(wc):
                    a[t] += src[t]
        uxr = uxf[i]
        uxxr = uxxf[i]
        a0 = acc[0]
        a1r = acc[1]
        a2r = acc[2]
        for t in range(wc):
            uy = a0[t] / n
            uyy = a1r[t] / n
            uxy = a2r[t] / n
            mx = uxr[t]
            vx = COV_NORM * (uxxr[t] - mx * mx)
            vy = COV_NORM * (uyy - uy * uy)
            vxy = COV_NORM * (uxy - mx * uy)
            n1 = 2.0 * mx * uy + C1
            n2 = 2.0 * vxy + C2
            d1 = mx * mx + uy * uy + C1
            d2 = vx + vy + C2
            ratio[t] = (n1 * n2) / (d1 * d2)
        for j in range(w):
            tot = 0.0
            for ch in range(c):
                tot += ratio[j * c + ch]
            out[i, j] = tot / c
    return out


# threads only pay off on big images (a loaded machine makes small parallel calls wait)
PARALLEL_MIN = 256 * 256
_ssim_par = numba.njit(cache=True, parallel=True)(_ssim_body)
_ssim_ser = numba.njit(cache=True)(_ssim_body)
_box_par = numba.njit(cache=True, parallel=True)(_box_body)
_box_ser = numba.njit(cache=True)(_box_body)


def _ssim(x, ux, uxx, y):
    return (_ssim_par if x.shape[0] * x.shape[1] >= PARALLEL_MIN else _ssim_ser)(x, ux, uxx, y)


def _box_mean(x):
    return (_box_par if x.shape[0] * x.shape[1] >= PARALLEL_MIN else _box_ser)(x)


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


def ssim_map(truth: np.ndarray | TruthStats, test: np.ndarray) -> np.ndarray:
    """The (h, w) SSIM map of ``test`` against ``truth`` (display values, data range 1)."""
    st = truth if isinstance(truth, TruthStats) else TruthStats.of(truth)
    y = _hwc(test)
    if y.shape != st.x.shape:
        raise ValueError(f"ssim: shape {y.shape} does not match the truth's {st.x.shape}")
    return _ssim(st.x, st.ux, st.uxx, y)
