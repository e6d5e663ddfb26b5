"""A stand-in for ``python -m reference dataset``: a tiny numpy ray tracer of the contract's
scene (Lambert + normalised Phong sphere on a square Lambertian plane, one point light, hard
shadow, ambient, black background), written as a NeRF-synthetic dataset: RGBA PNGs (2 x 2
sub-samples: alpha = coverage) and, as extras, label PNGs and depth EXRs; no scene file.
The NeRF tests train on it so they need neither Mitsuba nor minutes; its own closed-form
checks are in tests/test_nerf_toyscene.py.
"""


from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from core.atomic import atomic_write_bytes
from core.cameras import Camera, box_downsample, hemisphere_views, write_cameras
from core.imageio import to_png_bytes, write_exr
from core.scene import Scene


def _sphere_t(o: np.ndarray, d: np.ndarray, c, r: float) -> np.ndarray:
    """Nearest positive hit distance of unit rays on a sphere, inf on a miss. [...]"""
    oc = o - np.asarray(c)
    b = np.sum(oc * d, -1)
    disc = b * b - (np.sum(oc * oc, -1) - r * r)
    sq = np.sqrt(np.maximum(disc, 0.0))
    t = np.where(-b - sq > 1e-9, -b - sq, -b + sq)
    return np.where((disc > 0) & (t > 1e-9), t, np.inf)


def trace(scene: Scene, o: np.ndarray, d: np.ndarray) -> dict[str, np.ndarray]:
    """Composite radiance [..., 3], Euclidean depth [...] (0 on background) and object ids
    [...] (0 none, 1 sphere, 2 plane)."""
    sp, pl, li = scene.sphere, scene.plane, scene.light
    ts = _sphere_t(o, d, sp.center, sp.radius)
    with np.errstate(divide="ignore", invalid="ignore"):
        tp = (pl.height - o[..., 2]) / d[..., 2]
    hit_p = o + tp[..., None] * d
    tp = np.where((tp > 1e-9) & (np.abs(hit_p[..., 0]) <= pl.extent)
                  & (np.abs(hit_p[..., 1]) <= pl.extent), tp, np.inf)
    on_sphere = ts < tp
    t = np.minimum(ts, tp)
    hit = np.isfinite(t)
    t0 = np.where(hit, t, 0.0)
    x = o + t0[..., None] * d
    n = np.where(on_sphere[..., None], (x - np.asarray(sp.center)) / sp.radius,
                 np.array([0.0, 0.0, 1.0]))
    rho = np.where(on_sphere[..., None], np.asarray(sp.albedo), np.asarray(pl.albedo))
    to_l = np.asarray(li.position) - x
    dist = np.linalg.norm(to_l, axis=-1)
    l = to_l / dist[..., None]
    nl = np.sum(n * l, -1)
    blocked = _sphere_t(x + 1e-6 * n, l, sp.center, sp.radius) < dist
    e = np.asarray(li.intensity) * (np.maximum(nl, 0.0) * ~blocked / dist ** 2)[..., None]
    r = 2.0 * nl[..., None] * n - l
    rv = np.maximum(np.sum(r * -d, -1), 0.0)
    lobe = sp.specular * (sp.shininess + 2) / (2 * math.pi) * rv ** sp.shininess
    spec = np.where(on_sphere, lobe, 0.0)[..., None] * e
    rgb = rho * np.asarray(scene.ambient.radiance) + rho / math.pi * e + spec
    ids = np.where(hit, np.where(on_sphere, 1, 2), 0)
    return {"rgb": np.where(hit[..., None], rgb, 0.0), "depth": t0, "ids": ids}


def write_toy_dataset(out: str | Path, *, scene: Scene | None = None, res: int = 32,
                      views: int = 16, seed: int = 0, extras: bool = True) -> Path:
    """A NeRF-synthetic dataset like the reference's: 2 val and 2 test views, the rest train.
    ``extras``: also ``<frame>_label.png`` and ``<frame>_depth.exr`` (pixel centres)."""
    from reference.dataset import rgba_u8

    out = Path(out)
    scene = scene or Scene()
    mats = hemisphere_views(views, seed=seed)
    splits = {"train": mats[:views - 4], "val": mats[views - 4:views - 2],
              "test": mats[views - 2:]}
    for split, ms in splits.items():
        cams = [Camera(m, res, res, name=f"r_{i}") for i, m in enumerate(ms)]
        for cam in cams:
            sub = trace(scene, *cam.rays(2))
            rgba = rgba_u8(box_downsample(sub["rgb"], 2),
                           box_downsample((sub["ids"] > 0).astype(np.float64), 2))
            stem = out / split / cam.name
            atomic_write_bytes(stem.with_suffix(".png"), to_png_bytes(rgba))
            if extras:
                img = trace(scene, *cam.rays())
                atomic_write_bytes(stem.parent / f"{cam.name}_label.png",
                                   to_png_bytes(img["ids"].astype(np.uint8)))
                write_exr(stem.parent / f"{cam.name}_depth.exr", img["depth"])
        write_cameras(out / f"transforms_{split}.json", cams,
                      [f"./{split}/{c.name}" for c in cams])
    return out
