"""Numba options shared by every compiled function of `relight`, set in one place.

Scalar helpers are compiled with ``fastmath`` and cached on disk (``__pycache__``), and
left to LLVM to inline into the per-pixel kernels; kernels add ``parallel`` (one ``prange``
over image rows). Compiling a kernel costs seconds once per dtype; later processes load it.
"""

SCALAR = {"inline": "always", "fastmath": True, "error_model": "numpy", "cache": True}
KERNEL = {"parallel": True, "fastmath": True, "error_model": "numpy", "cache": True}
