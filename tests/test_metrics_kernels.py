"""The metrics' helper kernels: the sRGB power, the image digest and the per-region statistics."""

from __future__ import annotations

import hashlib

import numba
import numpy as np
import pytest

from validation.metrics import digest
from validation.prepass import encode
from validation.region_stats import BLOCK, region_stats


def _ulps(got: np.ndarray, want) -> np.ndarray:
    """|got - want| in units of the last place of ``got`` (want in long double)."""
    return np.abs(got.astype(np.longdouble) - want) / np.spacing(got).astype(np.longdouble)


@pytest.mark.slow
def test_srgb_power_is_within_two_ulps_of_the_true_value():
    from validation.prepass import pow_5_12

    @numba.njit
    def powers(x):
        out = np.empty_like(x)
        for i in range(x.size):
            out[i] = pow_5_12(x[i])
        return out

    # every value of the power's range (0.0031308, 1]: dense, log-spaced, the ends and the
    # points where the range reduction switches scale
    rng = np.random.default_rng(5)
    edges = [np.nextafter(0.0031308, 1.0), 2.0 ** -8, 2.0 ** -4, 0.25, 0.5, 1.0]
    x = np.concatenate([rng.uniform(0.0031308, 1.0, 400_000),
                        np.geomspace(0.0031308, 1.0, 100_000), edges,
                        np.nextafter(edges[1:], 0.0)])
    x = x[x > 0.0031308]
    want = x.astype(np.longdouble) ** (np.longdouble(5) / np.longdouble(12))
    got = powers(x)
    libm = x ** (1 / 2.4)
    assert _ulps(got, want).max() <= 1.5  # the C library's pow: 1.33 by this count
    assert (np.abs(got - libm) <= 2 * np.spacing(libm)).all()
    assert powers(np.array([1.0]))[0] == 1.0
    # the encode built on it: within 4e-16 of numpy's pow-based one, equal below the knee
    from core.imageio import srgb_encode
    ref = srgb_encode(x)
    assert np.abs(encode(x.reshape(-1, 1, 1), False).ravel() - ref).max() <= 4e-16
    low = np.linspace(-0.5, 0.0031308, 1001)
    assert np.array_equal(encode(low.reshape(-1, 1, 1), False).ravel(), srgb_encode(low))
    # the twin: a power two ulps off is told apart
    assert _ulps(got + 2 * np.spacing(got), want).max() > 1.5


def test_digest_is_the_bytes_and_only_the_bytes():
    rng = np.random.default_rng(3)
    x = rng.random((300, 260, 3))  # 234,000 words: the parallel path
    d = digest(x)
    assert digest(x.copy()) == d
    assert digest(np.asfortranarray(x)) == d  # C order of the values, not the memory's
    n = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        assert digest(x) == d  # the same on one thread as on all
    finally:
        numba.set_num_threads(n)
    # the twins: one ulp in one value, two values swapped, one byte more, all told apart
    y = x.copy()
    y[150, 130, 1] = np.nextafter(y[150, 130, 1], 2.0)
    z = x.copy().reshape(-1)
    z[[10, 11]] = z[[11, 10]]
    small = rng.random(7).astype(np.float32)  # 28 bytes: 3 words and a 4-byte tail
    other = small.copy()
    other[-1] = np.nextafter(other[-1], np.float32(2.0))
    got = {d, digest(y), digest(z), digest(x.reshape(-1)[:-1]), digest(small),
           digest(other), digest(np.zeros(0))}
    assert len(got) == 7
    # serial and parallel paths are one function of the words
    w = rng.integers(0, 2 ** 63, 100, dtype=np.int64).view(np.uint64)
    from validation.metrics import _sums_par, _sums_ser
    assert _sums_par(w) == _sums_ser(w)
    assert hashlib.sha1(small.tobytes()[24:]).hexdigest()[:8] in digest(small)


@pytest.mark.parametrize("n_pixels", [1, BLOCK - 1, BLOCK + 1, 300 * 260])
def test_region_stats_are_the_numpy_reductions(n_pixels):
    rng = np.random.default_rng(n_pixels)
    h, w = 300, 260
    sq, smap, err = rng.random((h, w)), rng.uniform(-1, 1, (h, w)), rng.random((h, w))
    bad = rng.random((h, w)) < 0.01
    idx = np.sort(rng.choice(h * w, n_pixels, replace=False))
    for region in (idx, None):
        ix = np.arange(h * w) if region is None else region
        e, s, mx, nb = region_stats(sq, smap, err, bad, region)
        assert e == pytest.approx(sq.ravel()[ix].mean(), rel=1e-13)
        assert s == pytest.approx(smap.ravel()[ix].mean(), rel=1e-12, abs=1e-15)
        assert mx == err.ravel()[ix].max() and nb == int(bad.ravel()[ix].sum())
        n = numba.get_num_threads()
        try:
            numba.set_num_threads(1)
            assert region_stats(sq, smap, err, bad, region) == (e, s, mx, nb)
        finally:
            numba.set_num_threads(n)
    # the twin: a pixel of the region changes its statistics, a pixel outside does not
    inside, outside = idx[0], np.setdiff1d(np.arange(h * w), idx)
    base = region_stats(sq, smap, err, bad, idx)
    for flat, changes in ((inside, True), (outside[0] if outside.size else None, False)):
        if flat is None:
            continue
        e2 = err.copy()
        e2.ravel()[flat] = 5.0
        assert (region_stats(sq, smap, e2, bad, idx) != base) == changes


def test_region_stats_refuse_an_empty_region():
    a = np.zeros((8, 8))
    with pytest.raises(ValueError, match="region"):
        region_stats(a, a, a, a.astype(bool), np.zeros(0, np.int64))


def test_threaded_and_serial_builds_have_caches_of_their_own():
    """numba names a disk cache after the function, not its ``parallel`` flag: one body
    compiled both ways shared one cache file, and a serial build compiled first (a small
    image) was loaded for big images too, on one thread. Each build has its own now."""
    import core.ssim_kernel as ss
    import validation.metrics as dg
    import validation.prepass as pp
    import validation.region_stats as rs

    pairs = [(pp._prepass_par, pp._prepass_ser), (pp._encode_par, pp._encode_ser),
             (ss._ssim_par, ss._ssim_ser), (ss._box_par, ss._box_ser),
             (dg._sums_par, dg._sums_ser), (rs._stats_par, rs._stats_ser)]
    names = [d._cache._cache_file._index_name for pair in pairs for d in pair]
    assert len(set(names)) == len(names)
    for par, ser in pairs:
        assert par.targetoptions.get("parallel") and not ser.targetoptions.get("parallel")
    # the twin: two builds of one function, as before, share their cache file
    import numba

    from validation.prepass import _prepass_body
    a = numba.njit(cache=True, parallel=True)(_prepass_body)
    b = numba.njit(cache=True)(_prepass_body)
    assert a._cache._cache_file._index_name == b._cache._cache_file._index_name
