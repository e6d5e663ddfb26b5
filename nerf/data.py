"""Read and check a NeRF-synthetic dataset (``transforms_{train,val,test}.json``).

What training reads is what a capture gives: the transforms and ``<file_path>.png``, 8-bit
RGBA as Blender writes it (alpha = coverage, colour straight: ``rgb * alpha`` is the sRGB
image over black). Nothing else is needed; two extras are read when present or asked for:

- labels: ``<file_path>_label.png``, 8-bit object ids (0 none, 1, 2, ... objects), used when
  every frame of the split has one;
- depths (only with ``depth=True``, for opt-in depth supervision):
  ``<file_path>_depth.exr``, Euclidean distance along the unit ray, 0 on background.

No scene file is read; the bounds come from the cameras (`nerf.bounds`) or a configured
box. Every problem is a `DatasetError` naming the file and the fix.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.cameras import Camera, CameraError, cameras_from_dict
from core.imageio import read_exr, srgb_decode
from nerf.bounds import Box, camera_bounds, configured_box

SPLITS = ("train", "val", "test")


class DatasetError(ValueError):
    """A broken dataset; the message names the file and what was expected."""


@dataclass
class Split:
    """One split. ``display``: (n, h, w, 3) float32 sRGB over black (``rgb * alpha`` of the
    PNGs); ``images``: (n, h, w, 3) float32 its linear decoding; ``alpha``: (n, h, w)
    float32 coverage; ``labels``: (n, h, w) uint8 object ids or None; ``depths``:
    (n, h, w) float32 ray distance (0 on background) or None."""

    cameras: list[Camera]
    display: np.ndarray
    images: np.ndarray
    alpha: np.ndarray
    labels: np.ndarray | None = None
    depths: np.ndarray | None = None


@dataclass
class Dataset:
    root: Path
    splits: dict[str, Split]
    bounds: Box
    bounds_source: str  # "cameras" or "config"

    @property
    def held_out(self) -> Split:
        """The split the training curve is scored on: val, else test, else train."""
        for name in ("val", "test", "train"):
            if name in self.splits:
                return self.splits[name]
        raise AssertionError("unreachable: load_dataset requires a train split")

    @property
    def has_labels(self) -> bool:
        return self.splits["train"].labels is not None


def _read_png(path: Path):
    import imageio.v3 as iio

    try:
        return iio.imread(path)
    except Exception as e:  # noqa: BLE001 - any decoder failure is a broken file
        raise DatasetError(f"image: cannot read {path}: {e}") from None


def _read_rgba(stem: Path, w: int, h: int) -> np.ndarray:
    """(h, w, 4) float32 in [0, 1], straight colour and alpha."""
    png = stem.with_suffix(".png")
    if not png.is_file():
        raise DatasetError(f"image: missing {png.name} in {stem.parent}")
    raw = _read_png(png)
    if raw.dtype != np.uint8:
        raise DatasetError(f"image: {png} is {raw.dtype}; expected 8-bit RGBA")
    if raw.ndim != 3 or raw.shape[2] != 4:
        raise DatasetError(f"image: {png} has no alpha channel (shape {raw.shape}); expected "
                           f"8-bit RGBA with alpha = coverage, as Blender writes it")
    if raw.shape[:2] != (h, w):
        raise DatasetError(f"image: {png} is {raw.shape[1]}x{raw.shape[0]}; the transforms "
                           f"file says {w}x{h}")
    return raw.astype(np.float32) / 255.0


def _read_labels(stem: Path, w: int, h: int) -> np.ndarray | None:
    path = stem.parent / f"{stem.name}_label.png"
    if not path.is_file():
        return None
    lab = _read_png(path)
    if lab.dtype != np.uint8 or lab.ndim != 2:
        raise DatasetError(f"labels: {path} is {lab.dtype} {lab.shape}; expected an 8-bit "
                           f"single-channel PNG of object ids")
    if lab.shape != (h, w):
        raise DatasetError(f"labels: {path} is {lab.shape[1]}x{lab.shape[0]}; expected {w}x{h}")
    return lab


def _read_depth(stem: Path, w: int, h: int) -> np.ndarray:
    path = stem.parent / f"{stem.name}_depth.exr"
    if not path.is_file():
        raise DatasetError(f"depth: missing {path.name} in {stem.parent}; depth supervision "
                           f"(depth_weight > 0) needs a depth EXR beside every training PNG")
    try:
        depth = read_exr(path)
    except Exception as e:  # noqa: BLE001
        raise DatasetError(f"depth: cannot read {path}: {e}") from None
    if depth.ndim == 3:
        depth = depth[..., 0]
    if depth.shape != (h, w):
        raise DatasetError(f"depth: {path} is {depth.shape[1]}x{depth.shape[0]}; expected "
                           f"{w}x{h}")
    # non-finite (a miss written as inf) counts as background, like 0
    return np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)


def load_split(root: Path, name: str, depth: bool = False) -> Split | None:
    """The split ``name`` (None without its transforms file); depths only if ``depth``."""
    path = root / f"transforms_{name}.json"
    if not path.is_file():
        return None
    try:
        meta = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise DatasetError(f"dataset: malformed JSON in {path}: {e}") from None
    try:
        cams = cameras_from_dict(meta)
    except CameraError as e:
        raise DatasetError(f"dataset: {path.name}: {e}") from None
    rgba, labels, depths = [], [], []
    for cam, frame in zip(cams, meta["frames"], strict=True):
        stem = root / str(frame["file_path"])
        stem = stem.with_suffix("") if stem.suffix in (".png", ".exr") else stem
        rgba.append(_read_rgba(stem, cam.w, cam.h))
        labels.append(_read_labels(stem, cam.w, cam.h))
        if depth:
            depths.append(_read_depth(stem, cam.w, cam.h))
    rgba_arr = np.stack(rgba)
    alpha = rgba_arr[..., 3]
    display = rgba_arr[..., :3] * alpha[..., None]
    lab = np.stack(labels) if all(x is not None for x in labels) else None
    return Split(cams, display.astype(np.float32), srgb_decode(display).astype(np.float32),
                 alpha.astype(np.float32), lab, np.stack(depths) if depth else None)


def load_dataset(root: str | Path, *, depth: bool = False, box=(), margin: float = 0.02,
                 near_fraction: float = 0.5) -> Dataset:
    """Load every split present (train required) and derive the bounds: ``box`` (6 numbers,
    lo then hi) when given, else `nerf.bounds.camera_bounds` of the training cameras.
    ``depth``: also read the training split's depth maps (required then)."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"data: not a folder: {root}")
    splits = {}
    for name in SPLITS:
        s = load_split(root, name, depth=depth and name == "train")
        if s is not None:
            splits[name] = s
    if "train" not in splits:
        raise DatasetError(f"dataset: missing transforms_train.json in {root}")
    cams = splits["train"].cameras
    if len(box):
        return Dataset(root, splits, configured_box(box, cams, near_fraction), "config")
    return Dataset(root, splits, camera_bounds(cams, margin, near_fraction), "cameras")
