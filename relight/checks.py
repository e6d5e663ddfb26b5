"""One compiled pass over a per-ray input: are all its values finite, and their range.

`relight.api` checks every per-ray input it is given (finite; depth >= 0; visibility in
[0, 1]). numpy takes a pass per question and a temporary array for ``isfinite``: 12 ms for
the depth and opacity of an 800x800 view at k = 3 (5.76 M values each), 32 ms with prior
``none``'s normal and visibility too, against a kernel of about 100 ms. `finite_range`
answers all three questions in one pass over the values, on every thread (one serial
kernel on bands, `core.threads.over_rows`; one thread under ``PARALLEL_MIN`` values, where
threads give nothing). Its min and max are exact (no rounding), so the answer is the same
on any number of threads.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from core.threads import over_rows

PARALLEL_MIN = 1 << 18  # values: a smaller input is scanned on one thread


@njit(nogil=True, cache=True, _nrt=False)
def _scan(x):  # pragma: no cover - compiled
    """(number of non-finite values, min, max of the finite ones) of a 1-D float array."""
    nb, mn, mx = 0, np.inf, -np.inf
    for i in range(x.size):
        v = np.float64(x[i])
        if np.isfinite(v):
            mn = min(mn, v)
            mx = max(mx, v)
        else:
            nb += 1
    return nb, mn, mx


def finite_range(a: np.ndarray) -> tuple[bool, float, float]:
    """(every value finite, smallest, largest) of a float array (any shape); the range is
    (inf, -inf) for an empty one, and covers the finite values only."""
    flat = np.ascontiguousarray(a).reshape(-1)
    if flat.dtype not in (np.float32, np.float64):
        flat = flat.astype(np.float64)
    parts = over_rows(_scan, flat.size, (flat,), (1,),
                      threads=None if flat.size >= PARALLEL_MIN else 1)
    return (sum(p[0] for p in parts) == 0, float(min(p[1] for p in parts)),
            float(max(p[2] for p in parts)))
