"""A kernel body compiled twice, threaded and serial, each cached on disk under its own name.

The metrics' kernels (`core.ssim_kernel`, `validation.prepass`, `validation.metrics`'s
digest, `validation.region_stats`) and relight's input scan (`relight.checks`) run threaded
on big images and serially on small ones (threads cost more than they give there). numba
names a function's disk cache after its module, qualified name and first line only, not its
``parallel`` flag, so two ``njit`` builds of one function share one cache file: whichever
compiled first is loaded for both (a serial build cached from a small image runs every later
800x800 prepass on one thread, about 2x the wall time; docs/decisions.md). `variants` gives
each build a function object of its own over the same code, named ``<body>_par`` and
``<body>_ser``, so each is cached and loaded apart (the way `relight.methods.base.bind`
names each method's pixel loop).

The two builds of a body return the same bits, on any number of threads, when the body
keeps to what the metrics' kernels keep to: no ``fastmath`` (LLVM may then neither
reassociate nor contract a sum), and no float accumulated across ``prange`` iterations
(numba splits such a reduction into one partial sum per thread); a sum over many pixels is
taken in fixed blocks written to an array, then added in index order.
``tests/test_metrics_determinism.py`` holds every metric kernel to it.
"""

from __future__ import annotations

import types
from collections.abc import Callable

import numba


def _named(body: Callable, suffix: str) -> Callable:
    fn = types.FunctionType(body.__code__, body.__globals__, f"{body.__name__}{suffix}",
                            body.__defaults__, body.__closure__)
    fn.__qualname__ = f"{body.__qualname__}{suffix}"
    fn.__doc__ = body.__doc__
    return fn


def variants(body: Callable, **options) -> tuple[Callable, Callable]:
    """(threaded, serial) ``numba.njit(cache=True, **options)`` builds of ``body``, cached
    apart (module docstring). ``fastmath`` is refused: it would let the two builds round
    differently."""
    if options.get("fastmath"):
        raise ValueError("fastmath: the metrics' kernels keep IEEE order (module docstring)")
    par = numba.njit(cache=True, parallel=True, **options)(_named(body, "_par"))
    ser = numba.njit(cache=True, **options)(_named(body, "_ser"))
    return par, ser
