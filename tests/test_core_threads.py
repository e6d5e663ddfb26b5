"""`core.threads.over_rows`: a serial kernel on bands of rows gives the same values on any
number of threads and bands, and the relight kernels it drives give the same bits on one
thread as on two."""

from __future__ import annotations

from pathlib import Path

import numba
import numpy as np
import pytest
from numba import njit

from core.threads import over_rows


@njit(nogil=True)
def _row_sums(x, k, out):
    """out[i] = sum of rows i*k .. i*k + k - 1 of x (k rows of x a row of out); returns
    the band's first row sum (row order of the bands' results)."""
    for i in range(out.shape[0]):
        s = 0.0
        for r in range(i * k, (i + 1) * k):
            for j in range(x.shape[1]):
                s += x[r, j]
        out[i] = s
    return out[0] if out.shape[0] else 0.0


@njit(nogil=True)
def _band_local(out):
    """The twin: writes each row's index within its band, which depends on the split."""
    for i in range(out.shape[0]):
        out[i] = i


def _run(kernel_args, threads, bands):
    x, k, h = kernel_args
    out = np.zeros(h)
    firsts = over_rows(_row_sums, h, (x, k, out), (k, 0, 1), threads=threads, bands=bands)
    return out, firsts


def test_every_split_gives_the_same_values_and_band_results_in_row_order():
    rng = np.random.default_rng(0)
    h, k = 37, 3
    x = rng.standard_normal((h * k, 11))
    one, firsts = _run((x, k, h), 1, None)
    assert len(firsts) == 1
    want = x.reshape(h, k, 11).sum(axis=(1, 2))
    assert np.allclose(one, want, rtol=0, atol=1e-12)
    for threads, bands in ((2, None), (3, None), (2, 7), (2, h), (4, 50)):
        out, firsts = _run((x, k, h), threads, bands)
        assert np.array_equal(out, one), (threads, bands)
        n = min(bands or threads * 2, h)
        edges = np.linspace(0, h, n + 1).astype(int)
        assert firsts == [one[e] for e in edges[:-1]], (threads, bands)


def test_the_twin_that_depends_on_its_band_differs():
    """The comparison above can fail: a kernel whose values depend on where a band starts
    gives other values on another split."""
    a, b = np.zeros(20), np.zeros(20)
    over_rows(_band_local, 20, (a,), (1,), threads=1)
    over_rows(_band_local, 20, (b,), (1,), threads=2)
    assert not np.array_equal(a, b)


def test_rows_must_name_every_argument():
    with pytest.raises(ValueError, match="rows: 1 entries for 2 arguments"):
        over_rows(_row_sums, 3, (np.zeros((3, 1)), 1), (1,))


def test_relight_gives_the_same_bits_on_one_thread_and_on_two():
    import relight
    from core.cameras import Camera, look_at
    from core.scene import Scene, load_scene

    # k = 1 float32 camera rays: the kernels most tests compile (one-sphere `_pixels1`)
    o, d = Camera(look_at((2.8, -2.0, 2.2)), 80, 60).rays(1, dtype=np.float32)
    root = Path(__file__).resolve().parents[1]
    scenes = {"default": Scene(), "two_spheres": load_scene(root / "scenes" / "two_spheres.toml")}
    was = numba.get_num_threads()
    runs = []
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            runs.append({(name, m): relight.relight(sc, o, d, method=m)
                         for name, sc in scenes.items()
                         for m in (("exact", "approx", "stylized") if name == "default"
                                   else ("exact",))})
    finally:
        numba.set_num_threads(was)
    for key, out in runs[0].items():
        for c, v in out.items():
            assert np.array_equal(v, runs[1][key][c]), (key, c)
