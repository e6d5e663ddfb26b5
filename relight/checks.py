"""One compiled pass over a per-ray input: are all its values finite, and their range.

`relight.api` checks every per-ray input it is given (finite; depth >= 0; visibility in
[0, 1]). numpy takes a pass per question and a temporary array for ``isfinite``: 12 ms for
the depth and opacity of an 800x800 view at k = 3 (5.76 M values each), 32 ms with prior
``none``'s normal and visibility too, against a kernel of about 100 ms. `finite_range`
answers all three questions in one pass over the values, on every thread. Its min and max
are exact (no rounding), so the answer is the same on any number of threads, and on the
serial build (`core.kernels.variants`) that scans inputs under ``PARALLEL_MIN`` values, where
threads give nothing and would cost a second, slower compile.
"""

from __future__ import annotations

import numpy as np
from numba import prange

from core.kernels import variants

_BLOCKS = 64  # work items (each a contiguous run of values)
PARALLEL_MIN = 1 << 18  # values: a smaller input is scanned on one thread


def _scan_body(x):  # pragma: no cover - compiled
    """(number of non-finite values, min, max of the finite ones) of a 1-D float array."""
    n = x.size
    step = (n + _BLOCKS - 1) // _BLOCKS
    bad = np.zeros(_BLOCKS, np.int64)
    lo = np.full(_BLOCKS, np.inf)
    hi = np.full(_BLOCKS, -np.inf)
    for b in prange(_BLOCKS):
        nb, mn, mx = 0, np.inf, -np.inf
        for i in range(b * step, min((b + 1) * step, n)):
            v = np.float64(x[i])
            if np.isfinite(v):
                mn = min(mn, v)
                mx = max(mx, v)
            else:
                nb += 1
        bad[b], lo[b], hi[b] = nb, mn, mx
    return bad.sum(), lo.min(), hi.max()


_scan_par, _scan_ser = variants(_scan_body)


def finite_range(a: np.ndarray) -> tuple[bool, float, float]:
    """(every value finite, smallest, largest) of a float array (any shape); the range is
    (inf, -inf) for an empty one, and covers the finite values only."""
    flat = np.ascontiguousarray(a).reshape(-1)
    if flat.dtype not in (np.float32, np.float64):
        flat = flat.astype(np.float64)
    nbad, lo, hi = (_scan_par if flat.size >= PARALLEL_MIN else _scan_ser)(flat)
    return nbad == 0, float(lo), float(hi)
