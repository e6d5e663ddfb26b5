"""A NeRF-synthetic dataset of reference renders, as Blender writes one.

Layout under the output folder::

    transforms_train.json, transforms_val.json, transforms_test.json
        camera_angle_x, w, h, frames[] {file_path: "./train/r_0", transform_matrix}
    train/r_0.png          8-bit RGBA: alpha = coverage (the fraction of the k x k
                           sub-samples that hit the scene), colour straight (see `rgba_u8`)
    extras (no reader needs them; ``extras=False`` leaves them out):
    train/r_0.exr          linear float32 composite (k x k box-averaged)
    train/r_0_depth.exr    pixel-centre Euclidean depth, 0 where nothing is hit
    train/r_0_normal.exr   pixel-centre world normal (0 where nothing is hit)
    train/r_0_mask.exr     pixel-centre object id as float (0 none, 1 sphere, 2 plane, ...)
    train/r_0_label.png    the same object ids as an 8-bit single-channel PNG
    scene.toml             the scene rendered

Views: `core.cameras.hemisphere_views` (radius 4.03, seed ``seed``), split in order as
`split_counts` says: 10% validation and 10% test (at least one each), the rest training.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from core.atomic import atomic_write_bytes, atomic_write_text
from core.cameras import (
    DEFAULT_ANGLE_X,
    DEFAULT_RADIUS,
    Camera,
    box_downsample,
    hemisphere_views,
    write_cameras,
)
from core.imageio import srgb_encode, to_png_bytes, write_exr
from core.scene import Scene

SPLITS = ("train", "val", "test")
MIN_VIEWS = 3
EXTRAS = ("exr", "depth", "normal", "mask", "label")  # what ``extras`` adds per frame


def split_counts(n: int) -> dict[str, int]:
    """Views per split: val and test 10% of n each (rounded, at least 1), train the rest.

    >>> split_counts(100)
    {'train': 80, 'val': 10, 'test': 10}
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < MIN_VIEWS:
        raise ValueError(f"views: expected an integer >= {MIN_VIEWS} (one view each for "
                         f"train, val and test), got {n!r}")
    held = max(1, round(0.1 * n))
    return {"train": n - 2 * held, "val": held, "test": held}


def dataset_cameras(n: int, res: int, seed: int = 0) -> dict[str, list[Camera]]:
    """The cameras of each split: ``res`` x ``res``, camera_angle_x = 0.7494921684265137."""
    if isinstance(res, bool) or not isinstance(res, int) or not 1 <= res <= 8192:
        raise ValueError(f"res: expected an integer in [1, 8192], got {res!r}")
    counts = split_counts(n)
    mats = hemisphere_views(n, radius=DEFAULT_RADIUS, seed=seed)
    out, start = {}, 0
    for split in SPLITS:
        out[split] = [Camera(m, res, res, DEFAULT_ANGLE_X, f"r_{i}")
                      for i, m in enumerate(mats[start:start + counts[split]])]
        start += counts[split]
    return out


def rgba_u8(composite: np.ndarray, coverage: np.ndarray) -> np.ndarray:
    """(h, w, 4) uint8 RGBA of a linear composite (h, w, 3) over black and its coverage
    (h, w) in [0, 1].

    Alpha is the coverage rounded to 8 bits; the colour is stored straight, chosen for that
    8-bit alpha so that a loader's ``rgb * a + 0 * (1 - a)`` gives the sRGB-encoded
    composite to within half a step (0.5/255) wherever that is representable, i.e. where the
    sRGB value is at most the alpha (every fully covered pixel; at a partly covered pixel
    brighter than its coverage the colour saturates at 255). Empty pixels are (0, 0, 0, 0).
    """
    s = srgb_encode(composite)  # (h, w, 3) in [0, 1]
    a8 = np.round(np.clip(coverage, 0.0, 1.0) * 255.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        straight = np.where(a8[..., None] > 0, s * 255.0 * 255.0 / a8[..., None], 0.0)
    rgb8 = np.clip(np.round(straight), 0, 255)
    return np.concatenate([rgb8, a8[..., None]], -1).astype(np.uint8)


def render_frame(renderer, camera: Camera, k: int) -> dict[str, np.ndarray]:
    """The images of one frame: ``rgba`` (h, w, 4) uint8, ``composite`` (h, w, 3) linear,
    ``depth`` (h, w), ``normal`` (h, w, 3), ``mask`` (h, w) float ids of the pixel-centre ray.

    Coverage comes from the object ids at the k x k sub-samples (the pixel-centre rays of
    ``camera.scaled(k)``), box-averaged: the same sub-samples the composite averages.
    """
    img = renderer.render(camera, k=k, components=("composite", "depth", "normal", "mask"))
    return img | {"rgba": rgba_u8(img["composite"], coverage(renderer, camera, k, img["mask"]))}


def coverage(renderer, camera: Camera, k: int, mask: np.ndarray) -> np.ndarray:
    """(h, w) in [0, 1]: the fraction of each pixel's k x k sub-samples that hit the scene,
    from the object ids at the pixel-centre rays of ``camera.scaled(k)`` (``mask``, the
    pixel-centre ids, serves for k = 1)."""
    sub = mask if k == 1 else renderer.render(camera.scaled(k), k=1,
                                              components=("mask",))["mask"]
    return box_downsample((sub > 0).astype(np.float64), k)


def write_dataset(scene: Scene, out_dir: str | Path, *, views: int, res: int, seed: int = 0,
                  k: int = 3, extras: bool = True, renderer=None,
                  progress=None) -> dict[str, int]:
    """Render and write the dataset into ``out_dir`` (which should be a fresh staging
    folder: see `core.atomic.staged_dir`). Returns the split counts. Without ``extras``
    only the transforms and the RGBA PNGs are written (what a capture gives)."""
    from reference.renderer import ReferenceRenderer

    cams = dataset_cameras(views, res, seed)
    r = renderer or ReferenceRenderer(scene)
    r.set_scene(scene)
    out_dir = Path(out_dir)
    for split in SPLITS:
        for cam in cams[split]:
            img = render_frame(r, cam, k)
            stem = out_dir / split / cam.name
            atomic_write_bytes(stem.with_suffix(".png"), to_png_bytes(img["rgba"]))
            if extras:
                write_exr(stem.with_suffix(".exr"), img["composite"])
                for g in ("depth", "normal", "mask"):
                    write_exr(stem.parent / f"{cam.name}_{g}.exr", img[g])
                labels = np.rint(img["mask"]).astype(np.uint8)
                atomic_write_bytes(stem.parent / f"{cam.name}_label.png", to_png_bytes(labels))
            if progress is not None:
                progress(split, cam.name)
        write_cameras(out_dir / f"transforms_{split}.json", cams[split],
                      [f"./{split}/{c.name}" for c in cams[split]])
    if extras:
        atomic_write_text(out_dir / "scene.toml", scene.to_toml())
    return {s: len(c) for s, c in cams.items()}
