"""A NeRF-synthetic dataset of reference renders (nerfstudio / instant-ngp readable).

Layout under the output folder::

    transforms_train.json, transforms_val.json, transforms_test.json
        camera_angle_x, w, h, frames[] {file_path: "./train/r_0", transform_matrix}
    train/r_0.png          sRGB 8-bit composite (black background, RGB)
    train/r_0.exr          linear float32 composite (to train on linear values)
    train/r_0_depth.exr    pixel-centre Euclidean depth, 0 where nothing is hit
    train/r_0_normal.exr   pixel-centre world normal
    train/r_0_mask.exr     0 none, 1 sphere, 2 plane
    scene.toml             the scene rendered

Views: `core.cameras.hemisphere_views` (radius 4.03, seed ``seed``), split in order as
`split_counts` says: 10% validation and 10% test (at least one each), the rest training.
"""

from __future__ import annotations

from pathlib import Path

from core.atomic import atomic_write_text
from core.cameras import DEFAULT_ANGLE_X, DEFAULT_RADIUS, Camera, hemisphere_views, write_cameras
from core.imageio import write_exr, write_png
from core.scene import Scene

SPLITS = ("train", "val", "test")
MIN_VIEWS = 3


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


def write_dataset(scene: Scene, out_dir: str | Path, *, views: int, res: int, seed: int = 0,
                  k: int = 3, renderer=None, progress=None) -> dict[str, int]:
    """Render and write the dataset into ``out_dir`` (which should be a fresh staging
    folder: see `core.atomic.staged_dir`). Returns the split counts."""
    from reference.renderer import ReferenceRenderer

    cams = dataset_cameras(views, res, seed)
    r = renderer or ReferenceRenderer(scene)
    r.set_scene(scene)
    out_dir = Path(out_dir)
    for split in SPLITS:
        for cam in cams[split]:
            img = r.render(cam, k=k, components=("composite", "depth", "normal", "mask"))
            stem = out_dir / split / cam.name
            write_png(stem.with_suffix(".png"), img["composite"])
            write_exr(stem.with_suffix(".exr"), img["composite"])
            for g in ("depth", "normal", "mask"):
                write_exr(stem.parent / f"{cam.name}_{g}.exr", img[g])
            if progress is not None:
                progress(split, cam.name)
        write_cameras(out_dir / f"transforms_{split}.json", cams[split],
                      [f"./{split}/{c.name}" for c in cams[split]])
    atomic_write_text(out_dir / "scene.toml", scene.to_toml())
    return {s: len(c) for s, c in cams.items()}
