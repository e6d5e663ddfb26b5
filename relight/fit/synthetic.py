"""A small RGBA dataset of a known scene, rendered with `reference` (for checks of the fit).

`write_rgba_dataset(scene, out, cameras)` writes the NeRF-synthetic layout the fit reads:
``transforms_<split>.json`` and ``<split>/<name>.png`` 8-bit RGBA (sRGB colour stored
straight, alpha = the fraction of the k x k sub-samples that hit the scene), plus the extras
``<name>_depth.exr``, ``<name>_normal.exr`` and ``<name>_mask.exr`` (pixel-centre ray).
Mitsuba is imported only here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from core.cameras import Camera, box_downsample, write_cameras
from core.imageio import srgb_encode, to_png_bytes, write_exr
from core.scene import Scene
from relight.intersect import first_hit_np


def coverage(scene: Scene, camera: Camera, k: int) -> np.ndarray:
    """(h, w) float: the fraction of each pixel's k x k sub-sample rays that hit the scene."""
    o, d = camera.rays(k)
    sp, pl = scene.sphere, scene.plane
    _, lab = first_hit_np(o, d, sp.center, sp.radius, pl.height, pl.extent)
    return box_downsample((lab > 0).astype(np.float64), k)


def rgba(composite: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """(h, w, 4) uint8: straight sRGB colour and alpha, so that colour * alpha (over black)
    is the sRGB encoding of ``composite`` (h, w, 3) linear."""
    enc = srgb_encode(composite)
    straight = np.where(alpha[..., None] > 0, enc / np.maximum(alpha[..., None], 1e-12), 0.0)
    out = np.concatenate([np.clip(straight, 0, 1), alpha[..., None]], axis=-1)
    return np.round(out * 255.0).astype(np.uint8)


def write_rgba_dataset(scene: Scene, out: str | Path, cameras: dict[str, list[Camera]],
                       k: int = 3, renderer=None) -> Path:
    """Render every split's cameras and write the dataset into ``out`` (module docstring)."""
    from core.atomic import atomic_write_bytes, atomic_write_text
    from reference.renderer import ReferenceRenderer

    out = Path(out)
    r = renderer or ReferenceRenderer(scene)
    r.set_scene(scene)
    for split, cams in cameras.items():
        for cam in cams:
            img = r.render(cam, k=k, components=("composite", "depth", "normal", "mask"))
            a = coverage(scene, cam, k)
            stem = out / split / cam.name
            atomic_write_bytes(stem.with_suffix(".png"), to_png_bytes(rgba(img["composite"], a)))
            for g in ("depth", "normal", "mask"):
                write_exr(stem.parent / f"{cam.name}_{g}.exr", img[g])
        write_cameras(out / f"transforms_{split}.json", cams, [f"./{split}/{c.name}" for c in cams])
    atomic_write_text(out / "scene.toml", scene.to_toml())
    return out
