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
    order `_box_body` takes the truth's, so an image equal to the truth scores exactly 1."""
    h, w, c = x.shape
    hs = np.empty((3, h, w, c))
    for i in numba.prange(h):
        for j in range(w):
            for ch in range(c):
                s = 0.0
                q = 0.0
                p = 0.0
                for d in range(-R, R + 1):  # the same sums, in the same order, as _box_body
                    jj = _reflect(j + d, w)
                    v = y[i, jj, ch]
                    s += v
                    q += v * v
                    p += v * x[i, jj, ch]
                hs[0, i, j, ch] = s
                hs[1, i, j, ch] = q
                hs[2, i, j, ch] = p
    out = np.empty((h, w))
    n = WIN * WIN
    for i in numba.prange(h):
        acc = np.zeros((3, w, c))
        for d in range(-R, R + 1):
            ii = _reflect(i + d, h)
            for k in range(3):
                for j in range(w):
                    for ch in range(c):
                        acc[k, j, ch] += hs[k, ii, j, ch]
        for j in range(w):
            tot = 0.0
            for ch in range(c):
                uy = acc[0, j, ch] / n
                uyy = acc[1, j, ch] / n
                uxy = acc[2, j, ch] / n
                mx = ux[i, j, ch]
                vx = COV_NORM * (uxx[i, j, ch] - mx * mx)
                vy = COV_NORM * (uyy - uy * uy)
                vxy = COV_NORM * (uxy - mx * uy)
                a1 = 2.0 * mx * uy + C1
                a2 = 2.0 * vxy + C2
                b1 = mx * mx + uy * uy + C1
                b2 = vx + vy + C2
                tot += (a1 * a2) / (b1 * b2)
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
