"""A relighting benchmark on disk: a capture to train on, and the relit truth to score against.

``python -m reference benchmark --scene S.toml --conditions C.toml --train-views N
--test-views M --res R --out BENCH [--seed X]`` writes (docs/DESIGN.md, "Benchmark")::

    BENCH/README.md                  the protocol: what a method may use, how it is scored
    BENCH/transforms_train.json      the capture, NeRF-synthetic, under the scene's light
                                     (its position and intensity under the key "light")
    BENCH/train/r_<i>.png            RGBA PNGs (alpha = coverage), r_<i>_label.png beside
    BENCH/transforms_test.json       evaluation cameras, each >= 5 deg from every training view
    BENCH/conditions.json            [{name, light, colour, light_position, intensity,
                                       ambient, albedo: {object id: rgb}}]
    BENCH/test/<condition>/r_<i>.png                  the relit truth, RGBA, sRGB
    BENCH/test/<condition>/r_<i>/<component>.exr      ambient, diffuse, specular, shadow,
                                                      composite (float32 linear)
    BENCH/test/geometry/r_<i>/{depth,normal,mask,albedo}.exr   pixel-centre geometry and
                                                      the capture's albedo per pixel

A method may use the capture only (transforms_train.json, train/, and the condition it is
asked to render); ``test/`` is the answer. Mitsuba compiles its kernels once: each condition
is a `ReferenceRenderer.set_scene` update, not a new scene.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from core.atomic import atomic_write_bytes, atomic_write_text
from core.cameras import DEFAULT_ANGLE_X, DEFAULT_RADIUS, Camera, cameras_to_dict, hemisphere_views
from core.conditions import Condition
from core.imageio import to_png_bytes, write_exr
from core.scene import Scene
from core.views import held_out_views
from reference.dataset import coverage, rgba_u8

SHADING = ("ambient", "diffuse", "specular", "shadow", "composite")
GEOMETRY = ("depth", "normal", "mask", "albedo")
MIN_ANGLE_DEG = 5.0
MARKER = "conditions.json"  # with transforms_test.json and test/: what makes a benchmark


def benchmark_cameras(train_views: int, test_views: int, res: int, seed: int = 0
                      ) -> tuple[list[Camera], list[Camera]]:
    """(training cameras ``r_<i>``, evaluation cameras ``r_<i>``), ``res`` x ``res``: the
    capture on the hemisphere (seed ``seed``), the evaluation views from their own stream,
    each at least `MIN_ANGLE_DEG` from every training view (`core.views`)."""
    for name, v, lo in (("--train-views", train_views, 1), ("--test-views", test_views, 1),
                        ("--res", res, 8)):
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= 8192:
            raise ValueError(f"{name}: expected an integer in [{lo}, 8192], got {v!r}")
    mats = hemisphere_views(train_views, radius=DEFAULT_RADIUS, seed=seed)
    train = [Camera(m, res, res, DEFAULT_ANGLE_X, f"r_{i}") for i, m in enumerate(mats)]
    test = held_out_views(test_views, res, mats, MIN_ANGLE_DEG, seed, name="r_{}",
                          field="--test-views")
    return train, test


def albedo_map(scene: Scene, mask: np.ndarray) -> np.ndarray:
    """(h, w, 3) float32: each pixel's object's albedo in ``scene`` (``mask`` (h, w) ids),
    0 where nothing is hit."""
    out = np.zeros((*mask.shape, 3), dtype=np.float32)
    ids = np.rint(mask).astype(np.int64)
    for o in scene.objects():
        out[ids == o.id] = o.shape.albedo
    return out


def protocol_text(scene: Scene, conditions: list[Condition], n_train: int, n_test: int,
                  res: int, k: int, command: str) -> str:
    """``BENCH/README.md``: the protocol a method is scored under."""
    conds = "\n".join(f"| `{c.name}` | {tuple(round(x, 4) for x in c.position)} | "
                      f"{tuple(round(x, 4) for x in c.intensity)} | {c.colour} |"
                      for c in conditions)
    return f"""# A relighting benchmark with per-component analytic truth

Written by `{command}`.

A capture of {n_train} views ({res} x {res}) of one scene under one point light, and the truth
of {n_test} evaluation views under {len(conditions)} other conditions (a light and an albedo),
rendered by Mitsuba 3 per shading component ({k} x {k} sub-samples a pixel).

## What a method may use
- `transforms_train.json` (NeRF-synthetic; the capture's light under the key `light`) and
  `train/r_<i>.png` (RGBA, alpha = pixel coverage) with `train/r_<i>_label.png` (object ids:
  0 nothing, 1 the first sphere, 2 the plane, 3.. other objects);
- `transforms_test.json`: the cameras to render;
- `conditions.json`: for each condition, the light's position and intensity, the ambient
  radiance and the albedo of every object id.

Nothing under `test/` (the answer). A method that uses it, or the scene file, is a control.

## What to hand in
`PRED/<condition>/r_<i>.png` (an sRGB composite, alpha composited over black) or `.exr`
(linear composite), or `PRED/<condition>/r_<i>/<component>.exr` for any of `ambient`,
`diffuse`, `specular`, `shadow`, `composite`.

## How it is scored
```sh
python -m validation.score --benchmark BENCH --pred PRED --out OUT \\
    [--align none,scale,channel,median] [--erode PX]
```
PSNR and SSIM (scikit-image definitions, `data_range = 1`) on display values (linear radiance
sRGB-encoded, clipped to [0, 1]; `shadow` as it is), per condition, view, component and region
(`all`, `fg` = the truth's mask > 0, `sphere`, `plane`, `object_<id>`, and `fg_eroded` with
`--erode`). Alignments act on linear values before display encoding: `none` (raw), `scale`
(one least-squares factor), `channel` (one least-squares factor per channel over `fg`, as
Stanford-ORB), `median` (per channel, the median of truth / prediction over `fg` pixels where
the prediction > 1e-4, as TensoIR and NeRFactor align albedo). Report raw (`none`) beside any
aligned figure, and say which alignment a number used.

## Conditions
| name | light position | intensity | colour |
|---|---|---|---|
{conds}
"""


def write_benchmark(scene: Scene, conditions: list[Condition], out: Path, *, train_views: int,
                    test_views: int, res: int, seed: int = 0, k: int = 3, command: str = "",
                    progress: Callable[[], None] | None = None) -> dict[str, int]:
    """Render and write the benchmark into ``out`` (a fresh staging folder, see
    `core.atomic.staged_dir`). Returns the counts written."""
    from reference.renderer import ReferenceRenderer

    train, test = benchmark_cameras(train_views, test_views, res, seed)
    r = ReferenceRenderer(scene)
    capture = cameras_to_dict(train, [f"./train/{c.name}" for c in train])
    capture["light"] = {"position": list(scene.light.position),
                        "intensity": list(scene.light.intensity)}
    for cam in train:
        img = r.render(cam, k=k, components=("composite", "mask"))
        stem = out / "train" / cam.name
        atomic_write_bytes(stem.with_suffix(".png"),
                           to_png_bytes(rgba_u8(img["composite"],
                                                coverage(r, cam, k, img["mask"]))))
        atomic_write_bytes(stem.parent / f"{cam.name}_label.png",
                           to_png_bytes(np.rint(img["mask"]).astype(np.uint8)))
        if progress:
            progress()
    atomic_write_text(out / "transforms_train.json", json.dumps(capture, indent=2))
    atomic_write_text(out / "transforms_test.json", json.dumps(
        cameras_to_dict(test, [f"./test/{c.name}" for c in test]), indent=2))
    atomic_write_text(out / MARKER, json.dumps([c.to_json() for c in conditions], indent=2))

    covered = {}
    for cam in test:
        g = r.render(cam, k=k, components=("depth", "normal", "mask"))
        folder = out / "test" / "geometry" / cam.name
        for name in ("depth", "normal", "mask"):
            write_exr(folder / f"{name}.exr", g[name])
        write_exr(folder / "albedo.exr", albedo_map(scene, g["mask"]))
        covered[cam.name] = coverage(r, cam, k, g["mask"])
    for cond in conditions:
        r.set_scene(cond.apply(scene))
        for cam in test:
            img = r.render(cam, k=k, components=SHADING)
            folder = out / "test" / cond.name
            for name in SHADING:
                write_exr(folder / cam.name / f"{name}.exr", img[name])
            atomic_write_bytes(folder / f"{cam.name}.png",
                               to_png_bytes(rgba_u8(img["composite"], covered[cam.name])))
            if progress:
                progress()
    atomic_write_text(out / "README.md", protocol_text(scene, conditions, len(train), len(test),
                                                       res, k, command))
    return {"train": len(train), "test": len(test), "conditions": len(conditions)}
