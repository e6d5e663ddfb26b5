"""Image metrics per shading component and region, as the contract defines them.

PSNR and SSIM are scikit-image's (both computed by `core.metrics`, each equal to it) on
display values: linear radiance sRGB-encoded and clipped to [0, 1], ``data_range = 1``;
``shadow`` is compared as it is. A region is a boolean pixel mask from the reference's
``mask`` AOV (``all``, ``sphere`` = 1, ``plane`` = 2). PSNR is taken over the region's
pixels; SSIM is the mean of the full-image SSIM map over the region.
The linear max-abs error and the count of non-finite pixels come beside them.

`digest` is a 128-bit digest of an array's bytes, for recognising an image met before:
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

`compile_kernels` compiles (or loads from numba's disk cache) every kernel `measure` runs,
ahead of the cells.
"""

from __future__ import annotations

import hashlib
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass

import numba
import numpy as np

from core.kernels import variants
from core.metrics import TruthStats, psnr_from_mse, ssim_map
from validation.prepass import encode, outputs, prepass
from validation.region_stats import region_stats

COMPONENTS = ("ambient", "diffuse", "specular", "composite", "shadow")
REGIONS = ("all", "sphere", "plane")
_MASK_VALUE = {"sphere": 1, "plane": 2}


def region_masks(mask: np.ndarray) -> dict[str, np.ndarray]:
    """``mask``: (h, w) with 0 none, 1 sphere, 2 plane -> {region: (h, w) bool}."""
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise ValueError(f"mask: expected shape (h, w), got {mask.shape}")
    m = np.rint(mask).astype(np.int64)
    return {"all": np.ones(m.shape, dtype=bool),
            **{r: m == v for r, v in _MASK_VALUE.items()}}


def object_masks(mask: np.ndarray, ids) -> dict[str, np.ndarray]:
    """``object_<id>`` regions: {f"object_{i}": mask == i} for each id of ``ids`` (mask
    (h, w) object ids, as float or int)."""
    m = np.rint(np.asarray(mask)).astype(np.int64)
    return {f"object_{int(i)}": m == int(i) for i in ids}


def finite(img: np.ndarray) -> tuple[np.ndarray, int]:
    """(image with non-finite values set to 0 (+inf to a large value), count of bad pixels).

    A pixel is counted once however many of its channels are bad. ``img``: (h, w[, 3]).
    """
    img = np.asarray(img, dtype=np.float64)
    bad = ~np.isfinite(img)
    if not bad.any():  # the common case, without numpy's slow reduction over a 3-long axis
        return img, 0
    if img.ndim == 3:
        bad = bad.any(axis=-1)
    n = int(bad.sum())
    if n:
        img = np.nan_to_num(img, nan=0.0, posinf=1e30, neginf=-1e30)
    return img, n


def display(img: np.ndarray, component: str) -> np.ndarray:
    """The values the metrics compare: sRGB-encoded clipped radiance; shadow as it is.

    ``img``: finite values, any shape. The encode is `validation.prepass.encode`'s, the bits
    the metrics measure (within 2 ulp of `core.imageio.srgb_encode`)."""
    img = np.asarray(img, dtype=np.float64)
    if component == "shadow" or img.size == 0:
        return img
    rows = img.shape[0] if img.ndim >= 2 else 1  # rows in parallel, each one SIMD loop
    return encode(img.reshape(rows, -1, 1), False).reshape(img.shape)


@dataclass(frozen=True)
class Measurement:
    component: str
    region: str
    psnr: float
    ssim: float
    mse: float
    max_abs_err: float
    nonfinite: int


def measure(truth: dict[str, np.ndarray], test: dict[str, np.ndarray], mask: np.ndarray,
            components: tuple[str, ...] = COMPONENTS, cache: dict | None = None
            ) -> list[Measurement]:
    """One `Measurement` per component x region.

    ``truth``/``test``: {component: (h, w, 3) linear RGB or (h, w) shadow}; ``mask``: (h, w).
    ``cache``: a dict kept across calls with the same ``truth`` and ``mask`` (one cell's
    cases), so the truth's display values, SSIM window means and regions are computed once.
    One SSIM map and one squared error map per component; the region values are means over
    them. The measurements of a (truth, regions, image) met before, in this cell or an
    earlier one, are taken from `_MEASURED` (keyed by the three's digests,
    `digest`: the same bytes give the same numbers), so the components that do
    not change with the sphere's colour (the specular and the shadow) are measured once per
    light and view.
    """
    cache = {} if cache is None else cache
    if "regions" not in cache:
        cache["regions"] = region_masks(mask)
    regions = cache["regions"]
    if "region_index" not in cache:
        cache["region_index"] = _region_index(regions)
    rix, rdigest = cache["region_index"]
    out = []
    for c in components:
        if c not in truth or c not in test:
            raise ValueError(f"component {c!r}: missing from the "
                             f"{'truth' if c not in truth else 'image under test'}")
        raw = np.asarray(test[c])
        if c not in cache:
            t_raw = np.asarray(truth[c])
            if raw.shape != t_raw.shape:
                raise ValueError(f"component {c!r}: shape {raw.shape} does not match the "
                                 f"truth's {t_raw.shape}")
            t_lin, _ = finite(t_raw)
            t_d = encode(t_lin, c == "shadow")
            cache[c] = (t_lin, t_d, None, digest(t_lin))
        t_lin, t_d, t_stats, t_key = cache[c]
        if raw.shape != t_lin.shape:
            raise ValueError(f"component {c!r}: shape {raw.shape} does not match the "
                             f"truth's {t_lin.shape}")
        key = (c, t_key, rdigest, raw.dtype.str, raw.shape, digest(raw))
        got = _MEASURED.get(key)
        if got is None:
            if t_stats is None:  # the truth's SSIM window means, once per cell
                t_stats = TruthStats.of(t_d)
                cache[c] = (t_lin, t_d, t_stats, t_key)
            got = _measure_one(c, t_lin, t_d, t_stats, raw, rix)
            _remember(key, got)
        else:
            _MEASURED.move_to_end(key)
        out += got
    return out


# (component, truth digest, regions sha1, dtype, shape, image digest) -> its measurements; the
# most recently used kept (a few cells' worth)
_MEASURED: OrderedDict[tuple, list[Measurement]] = OrderedDict()
MEASURED_MAX = 4096


def _remember(key: tuple, got: list[Measurement]) -> None:
    _MEASURED[key] = got
    while len(_MEASURED) > MEASURED_MAX:
        _MEASURED.popitem(last=False)


# per thread (a Dask worker may run tasks in several), the prepass's and SSIM's outputs of
# the last image shape, reused: new memory costs its page faults on every call
_WORK = threading.local()


def _workspace(h: int, w: int, c: int) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    got = getattr(_WORK, "arrays", None)
    if got is None or got[0][0].shape != (h, w, c):
        got = _WORK.arrays = (outputs(h, w, c), np.empty((h, w)))
    return got


def _region_index(regions: dict[str, np.ndarray]
                  ) -> tuple[list[tuple[str, np.ndarray | None, bool]], str]:
    """([(region, flat pixel indices or None for every pixel, non-empty)], sha1 of the
    regions): a region's pixels taken with ``take`` are the boolean index's, in its order."""
    h = hashlib.sha1()
    out = []
    for r, m in regions.items():
        m = np.asarray(m, dtype=bool)
        h.update(r.encode() + b"\0" + str(m.shape).encode())
        h.update(np.packbits(m).tobytes())
        out.append((r, None if m.all() else np.flatnonzero(m), bool(m.any())))
    return out, h.hexdigest()


def _measure_one(c: str, t_lin: np.ndarray, t_d: np.ndarray, t_stats: TruthStats,
                 raw: np.ndarray, rix: list[tuple[str, np.ndarray | None, bool]]
                 ) -> list[Measurement]:
    h, w = raw.shape[:2]
    pre, smap = _workspace(h, w, 1 if raw.ndim == 2 else raw.shape[2])
    x_d, sq, err, bad_px = prepass(raw, t_lin, t_d, c == "shadow", pre)
    ssim_map(t_stats, x_d, data_range=1.0, out=smap)
    out = []
    for r, idx, nonempty in rix:
        if nonempty:
            e, s, mx, nb = region_stats(sq, smap, err, bad_px, idx)
            out.append(Measurement(c, r, psnr_from_mse(e, data_range=1.0), s, e, mx, nb))
        else:
            out.append(Measurement(c, r, math.nan, math.nan, math.nan, math.nan, 0))
    return out


def pooled_psnr(mses: list[float]) -> float:
    """PSNR of the mean MSE of several images (how the summary aggregates); NaNs ignored."""
    vals = [m for m in mses if not math.isnan(m)]
    if not vals:
        return math.nan
    return psnr_from_mse(sum(vals) / len(vals), data_range=1.0)


# -- recognising an image met before ---------------------------------------------------------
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


def compile_kernels(resolution: int | None = None) -> None:
    """`measure` once at a size below and one above its kernels' threshold for threads (each
    has a serial and a threaded variant); only below it when every image is at most
    ``resolution`` pixels a side, so that every kernel's input is under its threshold: the
    image's pixels, and the 64-bit words of an RGB float64 image's digest (at the quick
    preset's 100 px the threaded variants would be compiled for nothing)."""
    from core import ssim_kernel
    from validation import prepass, region_stats

    rng = np.random.default_rng(0)
    pixels = min(prepass.PARALLEL_MIN, ssim_kernel.PARALLEL_MIN, region_stats.PARALLEL_MIN)
    small = (resolution is not None and resolution ** 2 < pixels
             and 3 * resolution ** 2 < PARALLEL_MIN)
    sizes = (16,) if small else (16, 256)
    for n in sizes:
        truth = {"composite": rng.random((n, n, 3)), "shadow": rng.random((n, n))}
        test = {c: v + 0.01 for c, v in truth.items()}
        measure(truth, test, np.ones((n, n)), ("composite", "shadow"), {})
