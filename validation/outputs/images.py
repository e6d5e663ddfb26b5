"""Image files for the report: sRGB previews and error heat maps, written atomically.

Error heat maps show |display(truth) - display(test)| (the values PSNR compares), the
maximum over channels, on a fixed scale ``ERR_SCALE`` so that maps are comparable.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from core.atomic import atomic_write_bytes
from core.cameras import box_downsample
from core.imageio import to_png_bytes
from validation.metrics import display, finite
from validation.prepass import encode

ERR_SCALE = 0.1  # display-value error shown as the top of the colour map


def _u8(x: np.ndarray) -> np.ndarray:
    return np.round(np.clip(x, 0.0, 1.0) * 255.0).astype(np.uint8)


def write_preview(path: Path, img: np.ndarray, component: str = "composite") -> None:
    """sRGB preview of a linear component ((h, w, 3)) or a grey shadow map ((h, w))."""
    img, _ = finite(img)
    d = display(img, component)
    atomic_write_bytes(path, to_png_bytes(_u8(d)))


def error_map(truth: np.ndarray, test: np.ndarray, component: str = "composite") -> np.ndarray:
    """(h, w) display-value absolute error, max over channels (the display values by
    `validation.prepass.encode`, the same bits as `display` in one compiled pass)."""
    shadow = component == "shadow"
    e = np.abs(encode(finite(truth)[0], shadow) - encode(finite(test)[0], shadow))
    if e.ndim == 3:  # the max over channels, pairwise (numpy's axis=-1 reduction is slow)
        m = e[..., 0].copy()
        for ch in range(1, e.shape[-1]):
            np.maximum(m, e[..., ch], out=m)
        return m
    return e


def write_heat(path: Path, err: np.ndarray, scale: float = ERR_SCALE) -> None:
    """An (h, w) error as an inferno-coloured PNG, 0 -> black, ``scale`` and above -> yellow."""
    from matplotlib import colormaps

    rgba = colormaps["inferno"](np.clip(err / scale, 0.0, 1.0))
    atomic_write_bytes(path, to_png_bytes(_u8(rgba[..., :3])))


PREVIEW_MAX = 256  # report images are at most this many pixels a side


def preview_size(img: np.ndarray) -> np.ndarray:
    """Box-average (h, w[, c]) down by the smallest integer factor that brings its longer
    side to at most `PREVIEW_MAX` (the image itself if it already fits or none divides)."""
    h, w = img.shape[:2]
    for f in range(1, max(h, w) + 1):
        if max(h, w) / f <= PREVIEW_MAX and h % f == 0 and w % f == 0:
            return box_downsample(np.asarray(img, np.float64), f) if f > 1 else img
    return img


def save_cell_images(folder: Path, truth: dict[str, np.ndarray],
                     relit: dict[tuple[str, str, str], dict[str, np.ndarray]],
                     nerf_rgb: dict[str, np.ndarray] | None = None) -> None:
    """truth_<component>.png, <method>_<geometry>_<prior>_<component>.png and ..._err.png
    for the composite, shadow, diffuse and specular of every case, and each NeRF's own
    colour (<source>_rgb.png), at preview size (the error is taken at full size first)."""
    comps = ("composite", "shadow", "diffuse", "specular")
    for comp in comps:
        write_preview(folder / f"truth_{comp}.png", preview_size(finite(truth[comp])[0]), comp)
    for (method, geometry, prior), imgs in relit.items():
        for comp in comps:
            stem = f"{method}_{geometry}_{prior}_{comp}".replace("+", "_")
            write_preview(folder / f"{stem}.png", preview_size(finite(imgs[comp])[0]), comp)
            write_heat(folder / f"{stem}_err.png",
                       preview_size(error_map(truth[comp], imgs[comp], comp)))
    for src, rgb in (nerf_rgb or {}).items():  # NeRF colour is linear radiance
        write_preview(folder / f"{src.replace('+', '_')}_rgb.png", preview_size(rgb))
