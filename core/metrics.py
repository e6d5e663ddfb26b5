"""PSNR and SSIM: the one definition of each, which nerf/, relight/ and validation/ (the
matrix and the scorer) measure with.

    >>> psnr(truth, test, data_range=1.0)                  # dB; inf if equal
    >>> psnr(truth, test, data_range=1.0, mask=region)     # over a region's pixels
    >>> psnr_from_mse(mse, data_range=1.0)                 # from a mean squared error
    >>> psnr_from_sse(sse, n, data_range=1.0)              # from n values' summed error
    >>> ssim(truth, test, data_range=1.0, mask=region)     # mean of the SSIM map there
    >>> ssim_map(TruthStats.of(truth), test, data_range=1.0)   # (h, w), truth's half kept

PSNR is scikit-image's `peak_signal_noise_ratio` on float64 images, 10 log10(data_range**2
/ mse) with the mean taken in float64, to the last bit or two: the logarithm is
``math.log10`` (the matrix's metrics have always used it, so they stay bit-identical), where
scikit-image takes numpy's, which rounds differently in a few percent of inputs (by 1-2
ulp). Inputs are converted to float64 before they are subtracted. Equal images give inf;
no pixels (an empty mask, ``n = 0``) give NaN.

The SSIM map is scikit-image's `structural_similarity(..., full=True)` with its defaults
(7 x 7 uniform window, reflected borders, sample covariance, K1 = 0.01, K2 = 0.03), the mean
over channels of an (h, w, c) image, computed by one fused numba kernel (`core.ssim_kernel`)
equal to it to 1e-14; a truth measured against many images keeps its window means
(`TruthStats`). `ssim` is the mean of that map over every pixel or a region's
(``docs/DESIGN.md``, Metrics): scikit-image's own scalar leaves out the 3-pixel border
instead, which a region mean cannot. The map and its means are the same bits threaded or
serial, on any number of threads (`core.kernels`).

``data_range`` is keyword-only and required everywhere, as scikit-image requires it for
float images: the metrics of display values (sRGB-encoded, clipped to [0, 1]) take 1, and a
PSNR taken with the wrong range is off by 20 log10 of the ratio without any other sign, so
there is no default. Non-finite or non-positive, it is a ValueError naming it.

It lives in core, the ground floor, so that every package shares it without importing
upwards.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from core.ssim_kernel import TruthStats
from core.ssim_kernel import ssim_map as _ssim_map

__all__ = ["TruthStats", "psnr", "psnr_from_mse", "psnr_from_sse", "ssim", "ssim_map"]


def _data_range(data_range) -> float:
    if data_range is None:
        raise ValueError("data_range: required (the peak-to-peak range of the values, 1 for "
                         "display values); got none")
    if isinstance(data_range, bool) or not isinstance(data_range, numbers.Real):
        raise ValueError(f"data_range: expected a positive number, got {data_range!r}")
    dr = float(data_range)
    if not math.isfinite(dr) or dr <= 0.0:
        raise ValueError(f"data_range: expected a positive finite number, got {dr!r}")
    return dr


def psnr_from_sse(sse: float, n: int, *, data_range: float) -> float:
    """PSNR (dB) of ``n`` values whose squared errors sum to ``sse``:
    10 log10(data_range**2 n / sse). inf if ``sse`` is 0, NaN if ``n`` is 0 or ``sse`` NaN."""
    dr = _data_range(data_range)
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 0:
        raise ValueError(f"n: expected a count >= 0, got {n!r}")
    sse = np.float64(sse)
    if n == 0 or math.isnan(sse):
        return math.nan
    if sse < 0.0:
        raise ValueError(f"sse: expected a sum of squared errors >= 0, got {float(sse)!r}")
    if sse == 0.0:
        return math.inf
    return 10.0 * math.log10(dr**2 * n / sse)


def psnr_from_mse(mse: float, *, data_range: float) -> float:
    """PSNR (dB) of a mean squared error: 10 log10(data_range**2 / mse). inf if ``mse`` is 0,
    NaN if it is NaN (the mean over no pixel)."""
    return psnr_from_sse(mse, 1, data_range=data_range)


def psnr(truth: np.ndarray, test: np.ndarray, *, data_range: float,
         mask: np.ndarray | None = None) -> float:
    """PSNR (dB) of ``test`` against ``truth`` (same shape), over every value, or over the
    pixels where ``mask`` (a boolean array of the leading dimensions, e.g. (h, w) for
    (h, w, 3) images) is true. inf if equal there, NaN if the mask is empty."""
    dr = _data_range(data_range)
    a = np.asarray(truth, dtype=np.float64)
    b = np.asarray(test, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"test: shape {b.shape} does not match the truth's {a.shape}")
    if mask is not None:
        m = _mask(mask, a.shape)
        a, b = a[m], b[m]
    if a.size == 0:
        return math.nan
    return psnr_from_mse(np.mean((a - b) ** 2, dtype=np.float64), data_range=dr)


def _mask(mask, shape: tuple[int, ...]) -> np.ndarray:
    m = np.asarray(mask)
    if m.dtype != bool or m.ndim < 1 or m.shape != shape[:m.ndim]:
        raise ValueError(f"mask: expected a boolean array of the images' leading "
                         f"dimensions (of {shape}), got {m.dtype} {m.shape}")
    return m


def ssim_map(truth: np.ndarray | TruthStats, test: np.ndarray, *, data_range: float,
             out: np.ndarray | None = None) -> np.ndarray:
    """The (h, w) SSIM map of ``test`` against ``truth`` (both (h, w[, c]), h, w >= 7, or
    the truth's `TruthStats`), the mean over channels; written into ``out`` ((h, w)
    float64, C-contiguous) if given."""
    return _ssim_map(truth, test, _data_range(data_range), out)


def ssim(truth: np.ndarray | TruthStats, test: np.ndarray, *, data_range: float,
         mask: np.ndarray | None = None) -> float:
    """SSIM of ``test`` against ``truth``: the mean of `ssim_map` over every pixel, or over
    the pixels where ``mask`` ((h, w) bool) is true; NaN if the mask is empty. 1 exactly
    for an image equal to the truth."""
    smap = ssim_map(truth, test, data_range=data_range)
    if mask is not None:
        smap = smap[_mask(mask, smap.shape)]
    if smap.size == 0:
        return math.nan
    return float(np.mean(smap, dtype=np.float64))
