"""PSNR: the one definition nerf/, relight/ and validation/ measure with.

    >>> psnr(truth, test, data_range=1.0)                  # dB; inf if equal
    >>> psnr(truth, test, data_range=1.0, mask=region)     # over a region's pixels
    >>> psnr_from_mse(mse, data_range=1.0)                 # from a mean squared error
    >>> psnr_from_sse(sse, n, data_range=1.0)              # from n values' summed error

It is scikit-image's `peak_signal_noise_ratio` on float64 images, 10 log10(data_range**2 /
mse) with the mean taken in float64, to the last bit or two: the logarithm is ``math.log10``
(the matrix's metrics have always used it, so they stay bit-identical), where scikit-image
takes numpy's, which rounds differently in a few percent of inputs (by 1-2 ulp). Inputs
are converted to float64 before they are subtracted. ``data_range`` is keyword-only and
required, as scikit-image requires it for float images: the PSNR of display values
(sRGB-encoded, clipped to [0, 1]; ``docs/DESIGN.md``, Metrics) takes 1, and a PSNR taken
with the wrong range is off by 20 log10 of the ratio without any other sign, so there is
no default. Missing, non-finite or non-positive, it is a ValueError naming it.
Equal images give inf; no pixels (an empty mask, ``n = 0``) give NaN.

It lives in core, the ground floor, so that every package shares it without importing
upwards. SSIM has one definition too, `validation.ssim` (a fused numba kernel equal to
scikit-image's): only validation measures SSIM, so it stays there.
"""

from __future__ import annotations

import math
import numbers

import numpy as np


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


def psnr_from_sse(sse: float, n: int, *, data_range: float | None = None) -> float:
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


def psnr_from_mse(mse: float, *, data_range: float | None = None) -> float:
    """PSNR (dB) of a mean squared error: 10 log10(data_range**2 / mse). inf if ``mse`` is 0,
    NaN if it is NaN (the mean over no pixel)."""
    return psnr_from_sse(mse, 1, data_range=data_range)


def psnr(truth: np.ndarray, test: np.ndarray, *, data_range: float | None = None,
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
        m = np.asarray(mask)
        if m.dtype != bool or m.shape != a.shape[:m.ndim]:
            raise ValueError(f"mask: expected a boolean array of the images' leading "
                             f"dimensions (of {a.shape}), got {m.dtype} {m.shape}")
        a, b = a[m], b[m]
    if a.size == 0:
        return math.nan
    return psnr_from_mse(np.mean((a - b) ** 2, dtype=np.float64), data_range=dr)
