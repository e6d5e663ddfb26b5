"""Read and check a NeRF-synthetic dataset (``transforms_{train,val,test}.json``).

Images: the linear composite ``<file_path>.exr`` when present (what the reference writes),
else the sRGB ``<file_path>.png`` decoded to linear. Foreground masks and depth maps come
from ``<file_path>_depth.exr`` (Euclidean distance along the unit ray, 0 on background; the
mask is depth > 0, the alpha channel NeRF-synthetic PNGs carry); without one for every
frame, a split has no masks and no depths. These are the renders' own depth maps, like the
Blender depth maps of the 2022 report; training uses them for depth supervision. Every
problem is a `DatasetError` naming the file and the fix.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from core.cameras import Camera, CameraError, cameras_from_dict
from core.imageio import read_exr, srgb_decode
from core.scene import load_scene
from nerf.bounds import Box, camera_bounds, scene_bounds

SPLITS = ("train", "val", "test")


class DatasetError(ValueError):
    """A broken dataset; the message names the file and what was expected."""


@dataclass
class Split:
    """One split. ``images``: (n, h, w, 3) float32 linear; ``masks``: (n, h, w) bool or None;
    ``depths``: (n, h, w) float32 ray distance (0 on background) or None, with the masks."""

    cameras: list[Camera]
    images: np.ndarray
    masks: np.ndarray | None
    depths: np.ndarray | None = None


@dataclass
class Dataset:
    root: Path
    splits: dict[str, Split]
    bounds: Box
    bounds_source: str  # "scene.toml" or "cameras"

    @property
    def held_out(self) -> Split:
        """The split the training curve is scored on: val, else test, else train."""
        for name in ("val", "test", "train"):
            if name in self.splits:
                return self.splits[name]
        raise AssertionError("unreachable: load_dataset requires a train split")


def _read_image(stem: Path, w: int, h: int) -> np.ndarray:
    exr, png = stem.with_suffix(".exr"), stem.with_suffix(".png")
    if exr.is_file():
        try:
            img = read_exr(exr)
        except Exception as e:  # noqa: BLE001 - any decoder failure is a broken file
            raise DatasetError(f"image: cannot read {exr}: {e}") from None
    elif png.is_file():
        import imageio.v3 as iio

        try:
            raw = iio.imread(png)
        except Exception as e:  # noqa: BLE001
            raise DatasetError(f"image: cannot read {png}: {e}") from None
        if raw.dtype != np.uint8:
            raise DatasetError(f"image: {png} is {raw.dtype}; expected 8-bit RGB")
        img = srgb_decode(raw[..., :3] / 255.0).astype(np.float32) if raw.ndim == 3 else raw
    else:
        raise DatasetError(f"image: missing {exr.name} or {png.name} in {stem.parent}")
    if img.ndim != 3 or img.shape[2] != 3:
        raise DatasetError(f"image: {stem} has shape {img.shape}; expected ({h}, {w}, 3)")
    if img.shape[:2] != (h, w):
        raise DatasetError(f"image: {stem} is {img.shape[1]}x{img.shape[0]}; the transforms "
                           f"file says {w}x{h}")
    if not np.all(np.isfinite(img)):
        raise DatasetError(f"image: {stem} has non-finite values")
    return img


def _read_depth(stem: Path, w: int, h: int) -> np.ndarray | None:
    path = stem.parent / f"{stem.name}_depth.exr"
    if not path.is_file():
        return None
    depth = read_exr(path)
    if depth.ndim == 3:
        depth = depth[..., 0]
    if depth.shape != (h, w):
        raise DatasetError(f"depth: {path} is {depth.shape[1]}x{depth.shape[0]}; expected "
                           f"{w}x{h}")
    # non-finite (a miss written as inf) counts as background, like 0
    return np.where(np.isfinite(depth) & (depth > 0), depth, 0.0).astype(np.float32)


def load_split(root: Path, name: str) -> Split | None:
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
    images, depths = [], []
    for cam, frame in zip(cams, meta["frames"], strict=True):
        stem = root / str(frame["file_path"])
        stem = stem.with_suffix("") if stem.suffix in (".png", ".exr") else stem
        images.append(_read_image(stem, cam.w, cam.h))
        depths.append(_read_depth(stem, cam.w, cam.h))
    depth_arr = np.stack(depths) if all(d is not None for d in depths) else None
    mask_arr = depth_arr > 0 if depth_arr is not None else None
    return Split(cams, np.stack(images).astype(np.float32), mask_arr, depth_arr)


def load_dataset(root: str | Path, *, margin: float = 0.02, below: float = 0.0) -> Dataset:
    """Load every split present (train required) and derive the scene bounds."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"data: not a folder: {root}")
    splits = {}
    for name in SPLITS:
        s = load_split(root, name)
        if s is not None:
            splits[name] = s
    if "train" not in splits:
        raise DatasetError(f"dataset: missing transforms_train.json in {root}")
    scene_file = root / "scene.toml"
    if scene_file.is_file():
        bounds, source = scene_bounds(load_scene(scene_file), margin, below), "scene.toml"
    else:
        cams = [c for s in splits.values() for c in s.cameras]
        bounds, source = camera_bounds(cams), "cameras"
    return Dataset(root, splits, bounds, source)
