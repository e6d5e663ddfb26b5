"""The training views of a NeRF-synthetic dataset: cameras and linear radiance from RGBA PNGs.

``load_views(data)`` reads ``transforms_train.json`` and each ``file_path + ".png"`` (8-bit
RGBA, colour stored straight, alpha = coverage). Radiance is the sRGB colour composited over
black and decoded to linear. Only pixels with alpha = 255 (fully covered) are used by the fit;
``View.full`` marks them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.cameras import Camera, CameraError, load_cameras
from core.imageio import srgb_decode
from relight.fit.errors import FitError


@dataclass(frozen=True, eq=False)
class View:
    """One training view. ``radiance`` (h, w, 3) float32 linear; ``alpha`` (h, w) float32 in
    [0, 1]; ``stem`` the frame's path without extension (extras sit beside it)."""

    camera: Camera
    radiance: np.ndarray
    alpha: np.ndarray
    stem: Path

    @property
    def full(self) -> np.ndarray:
        """(h, w) bool: fully covered pixels (alpha 255 of 255)."""
        return self.alpha >= 254.5 / 255.0

    @property
    def empty(self) -> np.ndarray:
        """(h, w) bool: pixels where nothing was hit (alpha 0)."""
        return self.alpha <= 0.5 / 255.0


def _read_png(path: Path, cam: Camera) -> tuple[np.ndarray, np.ndarray]:
    import imageio.v3 as iio

    if not path.is_file():
        raise FitError(f"data: image not found: {path}")
    img = np.asarray(iio.imread(path))
    if img.ndim != 3 or img.shape[2] != 4:
        raise FitError(f"data: {path} has no alpha channel; expected an RGBA PNG "
                       "(alpha = coverage, as NeRF-synthetic datasets store it)")
    if img.shape[:2] != (cam.h, cam.w):
        raise FitError(f"data: {path} is {img.shape[1]}x{img.shape[0]}, the cameras file "
                       f"says {cam.w}x{cam.h}")
    scale = 65535.0 if img.dtype == np.uint16 else 255.0
    x = img.astype(np.float64) / scale
    alpha = x[..., 3]
    rad = srgb_decode(x[..., :3] * alpha[..., None])
    return rad.astype(np.float32), alpha.astype(np.float32)


def load_views(data: str | Path, split: str = "train") -> list[View]:
    """The views of ``split``. Raises `FitError` naming the file for a missing or bad input."""
    root = Path(data)
    if not root.is_dir():
        raise FitError(f"data: folder not found: {root}")
    tf = root / f"transforms_{split}.json"
    if not tf.is_file():
        raise FitError(f"data: {tf} not found; expected a NeRF-synthetic dataset folder")
    try:
        cams = load_cameras(tf)
    except CameraError as e:
        raise FitError(f"data: {tf}: {e}") from None
    import json

    frames = json.loads(tf.read_text())["frames"]
    views = []
    for cam, fr in zip(cams, frames, strict=True):
        stem = (root / fr["file_path"]).resolve()
        png = stem.with_name(stem.name + ".png") if stem.suffix != ".png" else stem
        rad, alpha = _read_png(png, cam)
        views.append(View(cam, rad, alpha, png.with_suffix("")))
    return views
