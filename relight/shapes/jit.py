"""Numba options of `relight.shapes`: `relight.jit`'s, with fast math that keeps NaN and
infinity semantics (``nnan``/``ninf`` off), which the bounding-box tests rely on."""

from __future__ import annotations

FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
SCALAR = {"inline": "always", "fastmath": FASTMATH, "error_model": "numpy", "cache": True}
# The per-ray functions (traversals, the shading of a ray) are inlined too: compiled on their
# own they made `exact` 5x slower (measured: 232 against 36 ms at 800x800, one sphere).
CALLED = {"inline": "always", "fastmath": FASTMATH, "error_model": "numpy", "cache": True}
KERNEL = {"parallel": True, "fastmath": FASTMATH, "error_model": "numpy", "cache": True}
