"""Image metrics per shading component and region, as the contract defines them.

PSNR and SSIM are scikit-image's (SSIM computed by `validation.ssim`, equal to it) on
display values: linear radiance sRGB-encoded and clipped to [0, 1], ``data_range = 1``;
``shadow`` is compared as it is. A region is a boolean pixel mask from the reference's
``mask`` AOV (``all``, ``sphere`` = 1, ``plane`` = 2). PSNR is taken over the region's
pixels; SSIM is the mean of the full-image SSIM map over the region.
The linear max-abs error and the count of non-finite pixels come beside them.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np

from core.imageio import srgb_encode
from validation.ssim import TruthStats
from validation.ssim import ssim_map as fast_ssim_map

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
    if img.ndim == 3:
        bad = bad.any(axis=-1)
    n = int(bad.sum())
    if n:
        img = np.nan_to_num(img, nan=0.0, posinf=1e30, neginf=-1e30)
    return img, n


def display(img: np.ndarray, component: str) -> np.ndarray:
    """The values the metrics compare: sRGB-encoded clipped radiance; shadow as it is."""
    img = np.asarray(img, dtype=np.float64)
    if component == "shadow":
        return img
    return srgb_encode(img)


def psnr(truth: np.ndarray, test: np.ndarray, region: np.ndarray) -> float:
    """PSNR (dB, data_range 1) over the pixels of ``region`` ((h, w) bool); inf if equal.

    NaN if the region is empty.
    """
    return _psnr(mse(truth, test, region))


def _psnr(m: float) -> float:
    if math.isnan(m):
        return math.nan
    return math.inf if m == 0.0 else 10.0 * math.log10(1.0 / m)


def mse(truth: np.ndarray, test: np.ndarray, region: np.ndarray) -> float:
    if not region.any():
        return math.nan
    return float(np.mean((truth[region] - test[region]) ** 2))


def ssim_map(truth: np.ndarray, test: np.ndarray) -> np.ndarray:
    """scikit-image's SSIM map (h, w), averaged over channels; images (h, w[, 3]) >= 7x7
    (`validation.ssim`: the same numbers, fused, float64)."""
    return fast_ssim_map(truth, test)


@dataclass(frozen=True)
class Measurement:
    component: str
    region: str
    psnr: float
    ssim: float
    mse: float
    max_abs_err: float
    nonfinite: int


def _region_mean(img: np.ndarray, m: np.ndarray) -> float:
    return float(img[m].mean())


def measure(truth: dict[str, np.ndarray], test: dict[str, np.ndarray], mask: np.ndarray,
            components: tuple[str, ...] = COMPONENTS, cache: dict | None = None
            ) -> list[Measurement]:
    """One `Measurement` per component x region.

    ``truth``/``test``: {component: (h, w, 3) linear RGB or (h, w) shadow}; ``mask``: (h, w).
    ``cache``: a dict kept across calls with the same ``truth`` and ``mask`` (one cell's
    cases), so the truth's display values, SSIM window means and regions are computed once,
    and an image met before (the same bytes) is measured once. One SSIM map and one squared
    error map per component; the region values are means over them.
    """
    cache = {} if cache is None else cache
    if "regions" not in cache:
        cache["regions"] = region_masks(mask)
    regions = cache["regions"]
    out = []
    for c in components:
        if c not in truth or c not in test:
            raise ValueError(f"component {c!r}: missing from the "
                             f"{'truth' if c not in truth else 'image under test'}")
        if c not in cache:
            t_lin, _ = finite(truth[c])
            t_d = display(t_lin, c)
            cache[c] = (t_lin, t_d, TruthStats.of(t_d))
        t_lin, t_d, t_stats = cache[c]
        raw = np.asarray(test[c])
        if raw.shape != t_lin.shape:
            raise ValueError(f"component {c!r}: shape {raw.shape} does not match the "
                             f"truth's {t_lin.shape}")
        seen = cache.setdefault("seen", {})
        key = (c, raw.dtype.str, hashlib.sha1(np.ascontiguousarray(raw).view(np.uint8)
                                              ).hexdigest())
        if key not in seen:
            seen[key] = _measure_one(c, t_lin, t_d, t_stats, raw, regions)
        out += seen[key]
    return out


def _measure_one(c: str, t_lin: np.ndarray, t_d: np.ndarray, t_stats: TruthStats,
                 raw: np.ndarray, regions: dict[str, np.ndarray]) -> list[Measurement]:
    x_lin, _ = finite(raw)
    x_d = display(x_lin, c)
    smap = fast_ssim_map(t_stats, x_d)
    sq = (t_d - x_d) ** 2
    err = np.abs(t_lin - x_lin)
    if sq.ndim == 3:
        sq = sq.mean(axis=-1)  # the mean over pixels and channels, as skimage's MSE
        err = err.max(axis=-1)
    bad_px = ~np.isfinite(np.asarray(raw, dtype=np.float64))
    if bad_px.ndim == 3:
        bad_px = bad_px.any(axis=-1)
    out = []
    for r, m in regions.items():
        if m.any():
            e = _region_mean(sq, m)
            out.append(Measurement(c, r, _psnr(e), _region_mean(smap, m), e,
                                   float(err[m].max()), int(bad_px[m].sum())))
        else:
            out.append(Measurement(c, r, math.nan, math.nan, math.nan, math.nan, 0))
    return out


def pooled_psnr(mses: list[float]) -> float:
    """PSNR of the mean MSE of several images (how the summary aggregates); NaNs ignored."""
    vals = [m for m in mses if not math.isnan(m)]
    if not vals:
        return math.nan
    m = sum(vals) / len(vals)
    return math.inf if m == 0.0 else 10.0 * math.log10(1.0 / m)
