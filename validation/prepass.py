"""The per-image work of `validation.metrics` before SSIM, fused into one numba pass.

For an image under test ``raw`` (h, w, c) against its truth (linear ``t_lin`` and display
``t_d``, float64, (h, w, c)) one pass gives

- ``x_d`` (h, w, c) float64: the display values (`encode`): non-finite values replaced as
  `validation.metrics.finite` does (NaN 0, +inf 1e30, -inf -1e30), then sRGB-encoded and
  clipped, or as they are (``shadow``);
- ``sq`` (h, w): the squared display error, the mean over channels (``((a + b) + c) / 3``,
  what numpy's ``mean(axis=-1)`` computes);
- ``err`` (h, w): the largest linear absolute error over channels;
- ``bad`` (h, w) bool: a channel of ``raw`` is not finite.

The same arithmetic as the numpy expressions it replaces, operation for operation, but for
the sRGB power: `pow_5_12` (below) computes it within 2 ulp of the C library's ``pow``
(which numpy's ``power`` calls), 4x faster. ``tests/test_validation_units.py`` holds the
rest equal to numpy's bits; it reads the image once instead of eight times.
`validation.metrics.display` takes its display values from `encode` too, so every metric
and every error map sees the same bits.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from core.kernels import variants

PARALLEL_MIN = 256 * 256  # threads only pay off on big images


# -- the sRGB encode of one value, its power done without libm -------------------------------
# The metrics compare display values, 1.055 x^(1/2.4) - 0.055 (above 0.0031308), and the C
# library's ``pow`` was most of their cost: 14.8 ns a value, about 14 of the 18 ms this pass
# spent on an 800x800 RGB image, some 45 images a cell of the full matrix. `pow_5_12`
# computes x^(5/12) = sqrt(x) x^(-1/12) for x in (0.0031308, 1] instead:
#
# 1. x = m 2^-e with m in [0.5, 1), by four compares (no ``frexp``, which numba calls in libm);
# 2. ``x^(-1/12) ~ p(m) 2^(e/12)``, p a degree-5 fit (relative error 2.2e-6 on [0.5, 1]);
# 3. two Newton steps for ``z^-12 = x``, ``z += z (1 - x z^12) / 12`` (no division; the error
#    goes 2.2e-6 -> 3e-11 -> below rounding);
# 4. y = sqrt(x) z (sqrt is exact to half an ulp), then one correction of y itself,
#    ``y -= y (y^12 / x^5 - 1) / 12``, which leaves only the rounding of its last add.
#
# Against ``x ** (5/12)`` in long double over 2 M values of (0.0031308, 1]
# (`tests/test_metrics_kernels.py`): at most 1.2 ulp, as the C library's ``pow`` itself
# (1.3 ulp by the same count); the two differ by at most 2 ulp, on about 20 % of values. A
# display value of 0.5 is then off by at most 2e-16, which moves a PSNR of 150 dB by under
# 1e-6 dB. Speed (2 threads, 1.92 M values): 5.1 ms against 22.3 ms for ``**``.

SRGB_KNEE = 0.0031308  # linear below, power above

# x^(-1/12) on [0.5, 1], least squares on 20,001 points (numpy.polyfit, degree 5),
# highest power first
_P = (-0.09775498349840107, 0.45383206159763495, -0.887359204942316, 0.9592785827476453,
      -0.666499023089598, 1.238500912253338)
# 2^(e/12) for the scalings by 2^8, 2^4, 2^2, 2^1
_S8, _S4, _S2, _S1 = 2.0 ** (8 / 12), 2.0 ** (4 / 12), 2.0 ** (2 / 12), 2.0 ** (1 / 12)


@numba.njit(cache=True, inline="always")
def pow_5_12(x: float) -> float:
    """``x ** (5 / 12)`` (= ``x ** (1 / 2.4)``) for x in (0.0031308, 1], within 1.2 ulp."""
    m = x
    s = 1.0
    if m < 2.0 ** -8:
        m *= 256.0
        s *= _S8
    if m < 2.0 ** -4:
        m *= 16.0
        s *= _S4
    if m < 0.25:
        m *= 4.0
        s *= _S2
    if m < 0.5:
        m *= 2.0
        s *= _S1
    z = (((((_P[0] * m + _P[1]) * m + _P[2]) * m + _P[3]) * m + _P[4]) * m + _P[5]) * s
    for _ in range(2):
        z2 = z * z
        z4 = z2 * z2
        z = z + z * ((1.0 - x * (z4 * z4 * z4)) * (1.0 / 12.0))
    y = math.sqrt(x) * z
    x2 = x * x
    y2 = y * y
    y4 = y2 * y2
    return y - y * ((y4 * y4 * y4 / (x2 * x2 * x) - 1.0) * (1.0 / 12.0))


@numba.njit(cache=True, inline="always")
def srgb1(v: float) -> float:
    """One linear value -> its display value: clipped to [0, 1], then sRGB-encoded."""
    x = min(max(v, 0.0), 1.0)
    if x <= SRGB_KNEE:
        return 12.92 * x
    return 1.055 * pow_5_12(x) - 0.055


@numba.njit(cache=True, inline="always")
def _clean(v: float) -> float:
    if np.isnan(v):
        return 0.0
    if np.isinf(v):
        return 1e30 if v > 0 else -1e30
    return v


@numba.njit(cache=True, inline="always")
def _display_row(src, dst, shadow):
    """dst[k] = the display value of src[k] (1-D rows; non-finite values as `_clean` sets
    them): one flat loop with no branch LLVM cannot turn into a select, so it runs on SIMD
    lanes (the power is a few dozen flops a value; scalar, it would cost what ``pow`` did)."""
    if shadow:
        for k in range(src.size):
            dst[k] = _clean(np.float64(src[k]))
    else:
        for k in range(src.size):
            dst[k] = srgb1(_clean(np.float64(src[k])))


def _encode_body(x, shadow):
    """(h, w, c) float64 linear -> display values (h, w, c) float64, a row at a time."""
    h, w, c = x.shape
    x2 = x.reshape((h, w * c))
    out = np.empty((h, w * c))
    for i in numba.prange(h):
        _display_row(x2[i], out[i], shadow)
    return out.reshape((h, w, c))


def _prepass_body(raw, t_lin, t_d, shadow, x_d, sq, err, bad):
    h, w, c = raw.shape
    r2 = raw.reshape((h, w * c))
    d2 = x_d.reshape((h, w * c))
    for i in numba.prange(h):
        _display_row(r2[i], d2[i], shadow)  # the row's display values first
        for j in range(w):
            b = False
            s = 0.0
            e = 0.0
            for ch in range(c):
                v = np.float64(raw[i, j, ch])
                if not np.isfinite(v):
                    b = True
                    v = _clean(v)
                d = x_d[i, j, ch]
                diff = t_d[i, j, ch] - d
                q = diff * diff
                a = abs(t_lin[i, j, ch] - v)
                if ch == 0:
                    s = q
                    e = a
                else:
                    s += q
                    e = max(e, a)
            sq[i, j] = s / c if c > 1 else s
            err[i, j] = e
            bad[i, j] = b
    return x_d, sq, err, bad


_encode_par, _encode_ser = variants(_encode_body)
_prepass_par, _prepass_ser = variants(_prepass_body)


def _hwc(img: np.ndarray) -> np.ndarray:
    return img[..., None] if img.ndim == 2 else img


def encode(lin: np.ndarray, shadow: bool) -> np.ndarray:
    """Display values (same shape as ``lin``, float64) of finite linear values: sRGB-encoded
    and clipped, or ``lin`` as it is for ``shadow``."""
    x = np.ascontiguousarray(_hwc(np.asarray(lin, np.float64)))
    f = _encode_par if x.shape[0] * x.shape[1] >= PARALLEL_MIN else _encode_ser
    return f(x, shadow).reshape(np.shape(lin))


def outputs(h: int, w: int, c: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Uninitialised (x_d (h, w, c), sq, err (h, w) float64, bad (h, w) bool)."""
    return (np.empty((h, w, c)), np.empty((h, w)), np.empty((h, w)),
            np.empty((h, w), np.bool_))


def prepass(raw: np.ndarray, t_lin: np.ndarray, t_d: np.ndarray, shadow: bool,
            out: tuple[np.ndarray, ...] | None = None
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(x_d (h, w, c), sq, err, bad (h, w)) of ``raw`` (h, w[, c]) float against the
    truth's ``t_lin`` and ``t_d`` (the same shape, float64); see the module docstring.
    ``x_d`` always has the channel axis (what `core.metrics.ssim_map` takes). ``out``: arrays of
    `outputs` for this shape to write into (a caller measuring many images reuses them:
    fresh 25 MB a call at 800x800 costs the page faults of new memory, 10 to 15 ms), else
    new ones."""
    # float64 whatever it came as: the kernel reads every value as float64 anyway, so one
    # compiled signature serves a NeRF's float32 colour and the relit float64 images alike
    r3 = np.ascontiguousarray(_hwc(np.asarray(raw, np.float64)))
    t3 = np.ascontiguousarray(_hwc(np.asarray(t_lin, np.float64)))
    d3 = np.ascontiguousarray(_hwc(np.asarray(t_d, np.float64)))
    h, w, c = r3.shape
    if out is None:
        out = outputs(h, w, c)
    elif (out[0].shape != (h, w, c) or any(a.shape != (h, w) for a in out[1:])
          or out[3].dtype != np.bool_):
        raise ValueError(f"out: expected prepass.outputs({h}, {w}, {c}) arrays")
    f = _prepass_par if h * w >= PARALLEL_MIN else _prepass_ser
    f(r3, t3, d3, shadow, *out)
    return out
