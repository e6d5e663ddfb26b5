"""The metrics are the same bits on any number of threads, threaded or serial.

A matrix measures an image in the main process (numba's threads), in a Dask worker (one
thread, or the host's share) or below the threads' threshold (the serial twins of
`core.kernels`); the numbers it writes must not depend on which. Every kernel of the metric
path (the prepass, the SSIM map and the truth's window means, the region statistics, the
digest) and `validation.metrics.measure` itself are run threaded on 1 and 2 threads and
serially, on fixed images, and compared to the bit. The images hold near-zero errors (a
truth of 1e-30 and a copy off by an ulp: PSNRs of several hundred dB, where any change in
the order of a sum shows), a region over several of `region_stats.BLOCK`'s blocks and
non-finite values.

The twins: a float sum over ``prange`` (numba's reduction, one partial sum per thread) and a
serial sum in pixel order (no blocks) both differ from the blocked sum, and the comparison
tells them apart.
"""

from __future__ import annotations

from collections import OrderedDict

import numba
import numpy as np
import pytest

import core.ssim_kernel as sk
import validation.metrics as dg
import validation.metrics as vm
import validation.prepass as pp
import validation.region_stats as rs

THREADS = sorted({1, min(2, numba.config.NUMBA_NUM_THREADS)})
MODULES = (sk, pp, rs, dg)  # each picks threaded or serial by its PARALLEL_MIN
H, W = 120, 100  # 12,000 pixels: 3 blocks of region_stats, 8 blocks of SSIM rows


def _bits(x) -> bytes:
    """Every value of ``x`` (arrays, numbers, nested tuples and lists) as bytes."""
    if isinstance(x, (tuple, list)):
        return b"|".join(_bits(v) for v in x)
    if isinstance(x, vm.Measurement):
        return _bits([x.component, x.region, x.psnr, x.ssim, x.mse, x.max_abs_err,
                      x.nonfinite])
    if isinstance(x, str):
        return x.encode()
    a = np.asarray(x)
    return str(a.dtype).encode() + str(a.shape).encode() + a.tobytes()


def _on_threads(n: int, f):
    old = numba.get_num_threads()
    numba.set_num_threads(n)
    try:
        return f()
    finally:
        numba.set_num_threads(old)


def every_way(f, monkeypatch) -> dict[str, bytes]:
    """{"threaded/<n>" for n in THREADS, "serial": the bits of ``f()``}: the metric
    modules' threaded kernels forced on (every size), then their serial twins."""
    out = {}
    for mod in MODULES:
        monkeypatch.setattr(mod, "PARALLEL_MIN", 0)
    for n in THREADS:
        out[f"threaded/{n}"] = _on_threads(n, lambda: _bits(f()))
    for mod in MODULES:
        monkeypatch.setattr(mod, "PARALLEL_MIN", 1 << 62)
    out["serial"] = _bits(f())
    return out


def _differ(runs: dict[str, bytes]) -> list[str]:
    first = next(iter(runs.values()))
    return [k for k, v in runs.items() if v != first]


@pytest.fixture(scope="module")
def images():
    """(truth, test, mask): {component: (H, W, 3) or (H, W) linear} and a 0/1/2 mask; the
    test image is the truth with noise on the sphere, an ulp off on near-zero values (the
    plane's specular: errors of 1e-46) and a NaN and an inf."""
    rng = np.random.default_rng(30)
    mask = np.zeros((H, W))
    yy, xx = np.mgrid[:H, :W]
    mask[(yy - 50) ** 2 + (xx - 45) ** 2 < 35 ** 2] = 1
    mask[(mask == 0) & (yy > 70)] = 2
    truth, test = {}, {}
    for c in vm.COMPONENTS:
        shape = (H, W) if c == "shadow" else (H, W, 3)
        t = rng.uniform(0, 1, shape)
        tiny = np.broadcast_to((mask == 2)[..., None] if t.ndim == 3 else mask == 2, shape)
        t = np.where(tiny, 1e-30 * rng.uniform(0.5, 1, shape), t)
        x = np.where(tiny, np.nextafter(t, 1.0), t + rng.normal(0, 0.02, shape) *
                     np.broadcast_to(((mask == 1)[..., None] if t.ndim == 3 else mask == 1),
                                     shape))
        truth[c], test[c] = t, x.astype(np.float32) if c == "composite" else x
    test["diffuse"][3, 4, 1] = np.nan
    test["diffuse"][60, 50, 0] = np.inf
    return truth, test, mask


def test_measure_is_the_same_bits_threaded_on_any_threads_and_serial(images, monkeypatch):
    truth, test, mask = images

    def measure():
        monkeypatch.setattr(vm, "_MEASURED", OrderedDict())  # measured anew every time
        return vm.measure(truth, test, mask)

    runs = every_way(measure, monkeypatch)
    assert not _differ(runs), _differ(runs)
    got = {(m.component, m.region): m for m in measure()}
    # the fixture does what it says: near-zero errors (PSNR of hundreds of dB) on the plane,
    # a blurred but finite sphere, the bad values counted
    assert got[("specular", "plane")].psnr > 600 and got[("specular", "plane")].mse > 0
    assert 20 < got[("ambient", "sphere")].psnr < 60 and got[("ambient", "sphere")].ssim < 1
    assert got[("diffuse", "all")].nonfinite == 2


def test_each_metric_kernel_is_the_same_bits_on_any_threads_and_serial(images, monkeypatch):
    truth, test, mask = images
    t_lin, raw = truth["ambient"], test["composite"]
    t_d = pp.encode(t_lin, False)
    st = sk.TruthStats.of(t_d)
    x_d = pp.prepass(raw, t_lin, t_d, False)[0]
    sq, smap, err = (np.random.default_rng(k).random((H, W)) for k in range(3))
    bad = np.random.default_rng(3).random((H, W)) < 0.01
    idx = np.flatnonzero(mask.ravel() != 1)
    m = idx.shape[0]
    kernels = {
        "encode": lambda: pp.encode(t_lin, False),
        "prepass": lambda: pp.prepass(raw, t_lin, t_d, False),
        "prepass shadow": lambda: pp.prepass(raw[..., 0], t_lin[..., 0], t_lin[..., 0], True),
        "window means": lambda: (lambda s: (s.ux, s.uxx))(sk.TruthStats.of(t_d)),
        "ssim map": lambda: sk.ssim_map(st, x_d, 1.0),
        "region sums": lambda: (rs._stats_par if rs.PARALLEL_MIN <= m else rs._stats_ser)(
            sq.ravel(), smap.ravel(), err.ravel(), bad.ravel(), idx, False),
        "region stats": lambda: [rs.region_stats(sq, smap, err, bad, i) for i in (idx, None)],
        "digest": lambda: dg.digest(x_d),
    }
    for name, f in kernels.items():
        runs = every_way(f, monkeypatch)
        assert not _differ(runs), (name, _differ(runs))


# -- the twins: orders that do depend on the threads, or differ from the blocked sum ---------
def _prange_sum_body(x):
    a = 0.0
    for t in numba.prange(x.shape[0]):
        a += x[t]
    return a


def _flat_sum_body(x):
    a = 0.0
    for t in range(x.shape[0]):
        a += x[t]
    return a


def _blocked_sum_body(x):
    """The order of `region_stats`: blocks of BLOCK values, their sums added in order."""
    nb = (x.shape[0] + rs.BLOCK - 1) // rs.BLOCK
    part = np.zeros(nb)
    for b in numba.prange(nb):
        a = 0.0
        for t in range(b * rs.BLOCK, min(x.shape[0], (b + 1) * rs.BLOCK)):
            a += x[t]
        part[b] = a
    a = 0.0
    for b in range(nb):
        a += part[b]
    return a


def test_the_comparison_tells_a_thread_dependent_or_reordered_sum_apart(monkeypatch):
    from core.kernels import variants

    x = np.random.default_rng(7).lognormal(0, 3, H * W)  # values over many binades
    blocked_par, blocked_ser = variants(_blocked_sum_body)
    prange_par, _ = variants(_prange_sum_body)
    _, flat_ser = variants(_flat_sum_body)

    def pick(par, ser):
        return lambda: (par if rs.PARALLEL_MIN == 0 else ser)(x)

    assert not _differ(every_way(pick(blocked_par, blocked_ser), monkeypatch))
    # the serial twin summing in pixel order, not by blocks: not the threaded build's bits
    assert _differ(every_way(pick(blocked_par, flat_ser), monkeypatch)) == ["serial"]
    if len(THREADS) > 1:
        # numba's prange reduction: one partial sum per thread, so 2 threads round apart
        # from 1 (and the serial build of the same body is 1 thread's order)
        runs = every_way(pick(prange_par, variants(_prange_sum_body)[1]), monkeypatch)
        assert _differ(runs) == ["threaded/2"]
    with pytest.raises(ValueError, match="fastmath"):
        variants(_flat_sum_body, fastmath=True)
