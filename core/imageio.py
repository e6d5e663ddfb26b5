"""Image files: float32 linear EXR (one per component) and sRGB PNG previews.

Arrays are (h, w) for one channel or (h, w, 3) for RGB. EXR channels are ``Y`` or
``R``, ``G``, ``B``. All writes are atomic.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from core.atomic import atomic_write_bytes


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 sRGB transfer function of linear values clipped to [0, 1]."""
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    x = np.asarray(encoded, dtype=np.float64)
    return np.where(x <= 0.04045, x / 12.92, np.power((x + 0.055) / 1.055, 2.4))


def write_exr(path: str | Path, img: np.ndarray) -> None:
    """Write a float32 EXR, atomically. ``img``: (h, w) or (h, w, 3)."""
    import OpenEXR

    img = np.ascontiguousarray(img, dtype=np.float32)
    if img.ndim == 2:
        channels = {"Y": img}
    elif img.ndim == 3 and img.shape[2] == 3:
        channels = {"RGB": img}
    else:
        raise ValueError(f"image: expected shape (h, w) or (h, w, 3), got {img.shape}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".exr")
    os.close(fd)
    try:
        header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
        with OpenEXR.File(header, channels) as f:
            f.write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_exr(path: str | Path) -> np.ndarray:
    """Read an EXR written by `write_exr` (or any RGB / single-channel EXR) as float32."""
    import OpenEXR

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"image: file not found: {path}")
    with OpenEXR.File(str(path), separate_channels=True) as f:
        ch = f.channels()
        if all(c in ch for c in "RGB"):
            return np.stack([ch[c].pixels for c in "RGB"], axis=-1).astype(np.float32)
        if "Y" in ch:
            return ch["Y"].pixels.astype(np.float32)
        if len(ch) == 1:
            return next(iter(ch.values())).pixels.astype(np.float32)
        raise ValueError(f"image: {path} has channels {sorted(ch)}; expected RGB or Y")


def to_png_bytes(img: np.ndarray) -> bytes:
    import imageio.v3 as iio

    return iio.imwrite("<bytes>", img, extension=".png")


def write_png(path: str | Path, linear: np.ndarray) -> None:
    """Write an 8-bit sRGB PNG preview of linear radiance, atomically."""
    u8 = np.round(srgb_encode(linear) * 255.0).astype(np.uint8)
    atomic_write_bytes(path, to_png_bytes(u8))
