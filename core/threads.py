"""Serial compiled kernels run on every thread: bands of rows, one Python thread each.

numba's ``parallel=True`` compiles a ``prange`` body as a gufunc, loads it, then links a copy
into the kernel and optimises it again: a pixel kernel compiles in about twice the CPU
seconds of the same kernel built serially (``python -m benchmarks.compile``). A serial kernel
compiled with ``nogil=True`` and ``_nrt=False`` (no reference counting of the arrays it
touches, and no allocation: scratch comes in as arguments) runs as fast on one thread, and
`over_rows` runs it on bands of the output rows in a pool of threads, as many at a time as
``numba.get_num_threads()`` says (so `numba.set_num_threads` still decides). Bands are taken
in turn by whichever thread is free (``BANDS_PER_THREAD`` each: rows of sky and rows of
sphere cost differently). A row's values do not depend on the band it falls in, so every
thread count gives the same bits.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numba
import numpy as np

BANDS_PER_THREAD = 2
_POOL: ThreadPoolExecutor | None = None
_POOL_LOCK = threading.Lock()


def _pool() -> ThreadPoolExecutor:
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(max(1, numba.config.NUMBA_NUM_THREADS),
                                       thread_name_prefix="kernel-rows")
        return _POOL


def over_rows(kernel: Callable[..., Any], h: int, args: Sequence, rows: Sequence[int],
              threads: int | None = None, bands: int | None = None) -> list[Any]:
    """``kernel(*args)`` over ``bands`` bands of ``h`` rows (default ``BANDS_PER_THREAD`` a
    thread) on ``threads`` threads (default ``numba.get_num_threads()``); returns each band's
    return value, in row order.
    ``rows[i]`` = s slices ``args[i]`` to the band's rows times s along its first axis (1: an
    array of h rows, k: a grid of k sub-samples a row), 0 passes it whole."""
    if len(rows) != len(args):
        raise ValueError(f"rows: {len(rows)} entries for {len(args)} arguments")
    n = min(numba.get_num_threads() if threads is None else threads, h)
    if n <= 1:
        return [kernel(*args)]
    edges = np.linspace(0, h, min(h, bands or n * BANDS_PER_THREAD) + 1).astype(int).tolist()
    todo = iter(range(len(edges) - 1))
    out: list[Any] = [None] * (len(edges) - 1)
    lock = threading.Lock()

    def work() -> None:  # the next band, until none is left
        while True:
            with lock:
                b = next(todo, None)
            if b is None:
                return
            i0, i1 = edges[b], edges[b + 1]
            out[b] = kernel(*[a[i0 * s:i1 * s] if s else a
                              for a, s in zip(args, rows, strict=True)])

    jobs = [_pool().submit(work) for _ in range(n - 1)]
    try:
        work()
    finally:
        for job in jobs:
            job.result()
    return out
