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

The same arithmetic as the numpy expressions it replaces, operation for operation (numba's
``**`` is the C library's ``pow``, which numpy's ``power`` calls on this machine:
``tests/test_validation_units.py`` holds the two equal), so the metrics do not change; it
reads the image once instead of eight times.
"""

from __future__ import annotations

import numba
import numpy as np

from validation.kernels import variants

SRGB_EXP = 1.0 / 2.4
PARALLEL_MIN = 256 * 256  # threads only pay off on big images


@numba.njit(cache=True, inline="always")
def _srgb1(v: float) -> float:
    x = min(max(v, 0.0), 1.0)
    if x <= 0.0031308:
        return 12.92 * x
    return 1.055 * x ** SRGB_EXP - 0.055


@numba.njit(cache=True, inline="always")
def _clean(v: float) -> float:
    if np.isnan(v):
        return 0.0
    if np.isinf(v):
        return 1e30 if v > 0 else -1e30
    return v


def _encode_body(x, shadow):
    """(h, w, c) float64 linear -> display values (h, w, c) float64."""
    h, w, c = x.shape
    out = np.empty((h, w, c))
    for i in numba.prange(h):
        for j in range(w):
            for ch in range(c):
                v = x[i, j, ch]
                out[i, j, ch] = v if shadow else _srgb1(v)
    return out


def _prepass_body(raw, t_lin, t_d, shadow, x_d, sq, err, bad):
    h, w, c = raw.shape
    for i in numba.prange(h):
        for j in range(w):
            b = False
            s = 0.0
            e = 0.0
            for ch in range(c):
                v = np.float64(raw[i, j, ch])
                if not np.isfinite(v):
                    b = True
                    v = _clean(v)
                d = v if shadow else _srgb1(v)
                x_d[i, j, ch] = d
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
    ``x_d`` always has the channel axis (what `validation.ssim` takes). ``out``: arrays of
    `outputs` for this shape to write into (a caller measuring many images reuses them:
    fresh 25 MB a call at 800x800 costs the page faults of new memory, 10-15 ms), else
    new ones."""
    raw = np.asarray(raw)
    if raw.dtype not in (np.float32, np.float64):
        raw = raw.astype(np.float64)
    r3 = np.ascontiguousarray(_hwc(raw))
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
