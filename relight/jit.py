"""Numba options shared by every compiled function of `relight`, set in one place.

Scalar helpers are inlined (at Numba's level: LLVM does not inline across separately
compiled functions, and without it the kernels run 6x slower) into per-pixel kernels that
loop over image rows serially; `core.threads.over_rows` runs a kernel on bands of rows in
as many threads as numba's thread count (``nogil``: the kernels release the GIL; ``_nrt``
off: no reference counting of the arrays a pixel touches, and no allocation, so scratch
such as a BVH stack comes in as an argument). A serial kernel compiles in about half the
CPU seconds of the same ``prange`` kernel (numba compiles a ``prange`` body as a gufunc, then
links a copy into the kernel and optimises it again; ``python -m benchmarks.compile``) and
computes the same bits. Everything is compiled with ``fastmath`` and ``error_model =
"numpy"`` (no zero-division checks) and cached on disk, in each package folder's
``__pycache__``: compiling costs seconds once per kernel and dtype, later processes load it
in well under a second. Two sets: ``SCALAR``/``KERNEL`` with every fast-math flag (the
one-sphere kernels), and ``TRACE_SCALAR``/``TRACE_KERNEL`` whose fast math keeps NaN and
infinity semantics (``nnan``/``ninf`` off): the BVH's bounding-box tests rely on them, so
the any-scene kernel and the ray casting of `relight.shapes.bvh` use these. Flags are the
kernel's: an inlined helper is compiled with its caller's.

A third set, ``SHADE_KERNEL`` (`SHADE_FASTMATH`: every flag but ``nsz``), compiles the
``approx`` and ``stylized`` kernels, keeping their images to the bits the matrix's results
were computed with (every flag moves them by float32 ulps in a few per cent of their
pixels; docs/decisions.md). A kernel loaded from the cache computes the bits it compiled to
under every set (``tests/test_relight_cache.py``).

Numba keys a cached kernel on its own file only, not on the helpers inlined into it, so
`invalidate_stale_cache` (run on import) drops `relight`'s cached kernels whenever any of its
source files changed since they were written.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

from core.source_digest import source_digest as _code_digest

SCALAR = {"inline": "always", "fastmath": True, "error_model": "numpy", "cache": True}
KERNEL = {"nogil": True, "fastmath": True, "error_model": "numpy", "cache": True, "_nrt": False}
TRACE_FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
SHADE_FASTMATH = {"nnan", "ninf", "arcp", "contract", "afn", "reassoc"}
SHADE_KERNEL = {**KERNEL, "fastmath": SHADE_FASTMATH}
TRACE_SCALAR = {**SCALAR, "fastmath": TRACE_FASTMATH}
TRACE_KERNEL = {**KERNEL, "fastmath": TRACE_FASTMATH}

_ROOT = Path(__file__).resolve().parent


def source_digest() -> str:
    """`core.source_digest.source_digest` of every ``relight`` module (names and code)."""
    return _code_digest([_ROOT], _ROOT)


def invalidate_stale_cache() -> None:
    """Delete relight's numba cache files if the sources changed since they were made."""
    digest = source_digest()
    stamp = _ROOT / "__pycache__" / "numba_sources.txt"
    with contextlib.suppress(OSError):
        if stamp.read_text() == digest:
            return
    for p in _ROOT.rglob("__pycache__/*.nb[ic]"):
        with contextlib.suppress(OSError):
            p.unlink()
    with contextlib.suppress(OSError):
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(digest)


invalidate_stale_cache()
