"""Image metrics per shading component and region, as the contract defines them.

PSNR and SSIM come from scikit-image on display values: linear radiance sRGB-encoded and
clipped to [0, 1], ``data_range = 1``; ``shadow`` is compared as it is. A region is a boolean
pixel mask from the reference's ``mask`` AOV (``all``, ``sphere`` = 1, ``plane`` = 2). PSNR is
taken over the region's pixels; SSIM is the mean of the full-image SSIM map over the region.
The linear max-abs error and the count of non-finite pixels come beside them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.imageio import srgb_encode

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
    from skimage.metrics import mean_squared_error

    if not region.any():
        return math.nan
    mse = float(mean_squared_error(truth[region], test[region]))
    return math.inf if mse == 0.0 else 10.0 * math.log10(1.0 / mse)


def mse(truth: np.ndarray, test: np.ndarray, region: np.ndarray) -> float:
    if not region.any():
        return math.nan
    return float(np.mean((truth[region] - test[region]) ** 2))


def ssim_map(truth: np.ndarray, test: np.ndarray) -> np.ndarray:
    """scikit-image's SSIM map (h, w), averaged over channels; images (h, w[, 3]) >= 7x7.

    Computed in float32 (twice as fast; SSIM moves by ~1e-8), reduced in float64.
    """
    from skimage.metrics import structural_similarity

    channel_axis = -1 if truth.ndim == 3 else None
    _, s = structural_similarity(truth.astype(np.float32), test.astype(np.float32),
                                 data_range=1.0, channel_axis=channel_axis, full=True)
    s = s.astype(np.float64)
    return s.mean(axis=-1) if s.ndim == 3 else s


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
    methods x geometries), so the truth's display values and regions are computed once.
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
            cache[c] = (t_lin, display(t_lin, c))
        t_lin, t_d = cache[c]
        x_lin, _ = finite(test[c])
        if t_lin.shape != x_lin.shape:
            raise ValueError(f"component {c!r}: shape {x_lin.shape} does not match the "
                             f"truth's {t_lin.shape}")
        x_d = display(x_lin, c)
        smap = ssim_map(t_d, x_d)
        err = np.abs(t_lin - x_lin)
        if err.ndim == 3:
            err = err.max(axis=-1)
        bad_px = ~np.isfinite(np.asarray(test[c], dtype=np.float64))
        if bad_px.ndim == 3:
            bad_px = bad_px.any(axis=-1)
        for r, m in regions.items():
            if m.any():
                out.append(Measurement(c, r, psnr(t_d, x_d, m), float(smap[m].mean()),
                                       mse(t_d, x_d, m), float(err[m].max()),
                                       int(bad_px[m].sum())))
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
