"""Lengths of 3-vectors, as ``np.linalg.norm(a, axis=-1)`` computes them, without its cost.

``np.linalg.norm`` along a last axis of length 3 reduces each (x, y, z) with a generic
ufunc reduction: 0.69 s for the (2400, 2400, 3) sub-sample rays of an 800 x 800, k = 3 view,
most of a `core.cameras.rays` call. `norm3` adds the same three squares in the same order
(x^2 + y^2, then + z^2) and takes the square root: the same bits in 0.05 s
(``tests/test_vectors.py``).
"""

from __future__ import annotations

import numpy as np


def norm3(a: np.ndarray) -> np.ndarray:
    """(...) lengths of the (..., 3) vectors ``a``, in ``a``'s float dtype; bit-equal to
    ``np.linalg.norm(a, axis=-1)``."""
    a = np.asarray(a)
    if a.ndim < 1 or a.shape[-1] != 3:
        raise ValueError(f"a: expected shape (..., 3), got {a.shape}")
    x, y, z = a[..., 0], a[..., 1], a[..., 2]
    s = x * x
    s += y * y
    s += z * z
    return np.sqrt(s, out=s)
