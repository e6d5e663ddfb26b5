"""A 128-bit digest of an array's bytes, for recognising an image met before.

`validation.metrics` keys the measurements it has made by the digests of the truth and the
image under test, so an image that does not change with the sphere's colour (the specular,
the shadow) is measured once per light and view. sha1 reads 15 MB (an 800x800 RGB float64
image) in 9 ms on one core; this reads it in about 1 ms on two, 8 bytes a step.

The digest is two independent sums, modulo 2**64, of a strong 64-bit mix (splitmix64's
finaliser) of each word with its position: the sum makes the parallel reduction's order
irrelevant (the same bytes give the same digest on any number of threads) and the position
makes it depend on the order of the words. It is not cryptographic. Two different images
share it with probability about 2**-128 unless someone built them to (nothing here does);
the byte length is part of the digest, and the trailing bytes that do not fill a word are
hashed with sha1.
"""

from __future__ import annotations

import hashlib

import numba
import numpy as np

from core.kernels import variants

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_K1 = np.uint64(0x9E3779B97F4A7C15)  # the golden-ratio increment of splitmix64
_K2 = np.uint64(0xD1B54A32D192ED03)
_S30, _S27, _S31 = np.uint64(30), np.uint64(27), np.uint64(31)
PARALLEL_MIN = 1 << 16  # words: threads only pay off on big arrays


@numba.njit(cache=True, inline="always")
def _mix(z):
    """splitmix64's finaliser: a bijection of uint64 whose every output bit depends on
    every input bit."""
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    return z ^ (z >> _S31)


def _sums_body(words):
    """(sum of mix(w_i + (i+1) K1), sum of mix(w_i ^ mix((i+1) K2))) mod 2**64, over
    ``words`` (n,) uint64."""
    a = np.uint64(0)
    b = np.uint64(0)
    for i in numba.prange(words.shape[0]):
        p = np.uint64(i) + np.uint64(1)
        w = words[i]
        a += _mix(w + p * _K1)
        b += _mix(w ^ _mix(p * _K2))
    return a, b


_sums_par, _sums_ser = variants(_sums_body)


def digest(a: np.ndarray) -> str:
    """Hex digest of the bytes of ``a`` (C order) and their count; any dtype and shape."""
    raw = np.ascontiguousarray(a).reshape(-1).view(np.uint8)
    n = raw.shape[0] // 8 * 8
    words = raw[:n].view(np.uint64)
    f = _sums_par if words.shape[0] >= PARALLEL_MIN else _sums_ser
    s1, s2 = f(words)
    tail = hashlib.sha1(raw[n:].tobytes()).hexdigest()[:8] if n < raw.shape[0] else ""
    return f"{int(s1):016x}{int(s2):016x}-{raw.shape[0]:x}{tail}"
