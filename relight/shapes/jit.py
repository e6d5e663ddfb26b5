"""Numba options of `relight.shapes`: `relight.jit`'s, with fast math that keeps NaN and
infinity semantics (``nnan``/``ninf`` off), which the bounding-box tests rely on."""

from __future__ import annotations

FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
SCALAR = {"inline": "always", "fastmath": FASTMATH, "error_model": "numpy", "cache": True}
# Larger per-ray functions (traversals, the shading of a ray) are compiled on their own:
# inlining them at numba's level makes compiling take minutes for little speed.
CALLED = {"fastmath": FASTMATH, "error_model": "numpy", "cache": True}
KERNEL = {"parallel": True, "fastmath": FASTMATH, "error_model": "numpy", "cache": True}
