"""A NeRF-synthetic (Blender) loader written the way nerfacc's and nerfstudio's are.

`blender_load` is written from their published logic (nerfacc's
``examples/datasets/nerf_synthetic.py``, nerfstudio's Blender parser): ``file_path + ".png"``
read with imageio as four 8-bit channels, ``focal = 0.5 * w / tan(0.5 * camera_angle_x)``,
principal point (w/2, h/2), pixel centres at +0.5, an OpenGL camera (y up, looking along -z),
directions rotated by the ``transform_matrix`` and normalised; `composite` is their
``rgb * alpha + background * (1 - alpha)``. The tests read what the project writes through it.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import imageio.v2 as imageio
import numpy as np


def blender_load(root: Path, split: str, *, pixel_offset: float = 0.5) -> dict:
    """images (n, h, w, 4) uint8, c2w (n, 4, 4), focal, and rays (n, h, w, 3) float32
    origins and unit directions, as the Blender loaders compute them."""
    meta = json.loads((root / f"transforms_{split}.json").read_text())
    images, c2ws = [], []
    for frame in meta["frames"]:
        rgba = imageio.imread(os.path.join(root, frame["file_path"] + ".png"))
        h, w = rgba.shape[:2]
        # the loaders view every pixel as 4 values (nerfacc reshapes to [h, w, 4])
        images.append(np.asarray(rgba).reshape(h, w, 4))
        c2ws.append(frame["transform_matrix"])
    images = np.stack(images)
    c2w = np.asarray(c2ws, dtype=np.float32)
    h, w = images.shape[1:3]
    focal = 0.5 * w / np.tan(0.5 * float(meta["camera_angle_x"]))
    x, y = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32),
                       indexing="xy")
    cam = np.stack([(x - 0.5 * w + pixel_offset) / focal,
                    -(y - 0.5 * h + pixel_offset) / focal, -np.ones_like(x)], -1)
    dirs = (cam[None, :, :, None, :] * c2w[:, None, None, :3, :3]).sum(-1)
    dirs = dirs / np.linalg.norm(dirs, axis=-1, keepdims=True)
    origins = np.broadcast_to(c2w[:, None, None, :3, 3], dirs.shape)
    return {"images": images, "c2w": c2w, "focal": focal, "origins": origins,
            "viewdirs": dirs.astype(np.float32)}


def composite(images: np.ndarray, background) -> np.ndarray:
    """The loaders' ``rgb * alpha + bg * (1 - alpha)`` on [0, 1] values: (..., 3)."""
    rgba = images.astype(np.float32) / 255.0
    return rgba[..., :3] * rgba[..., 3:] + np.asarray(background) * (1.0 - rgba[..., 3:])
