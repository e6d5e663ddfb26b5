"""Recovery errors and time of ``relight fit`` on scenes it was not tuned on.

    python -m benchmarks.fit [--scenes S.toml ...] [--views 30] [--res 100]
                             [--data DIR --ckpt CKPT [--truth SCENE.toml]]

For each scene (default: benchmarks/nerf_scene.toml, scenes/test_moved_sphere.toml,
scenes/test_raised_plane.toml, scenes/test_low_light.toml) renders an RGBA dataset with
`reference` (``--views`` views at ``--res``, seed 0), fits it with the dataset's extras as
the geometry (the control: ground-truth depth, normals and labels) and prints the errors of
every parameter, the composite PSNR of 3 unseen views relit with a new light and sphere
colour (closed form on the fitted scene against Mitsuba on the true one), and the fit's time.
With ``--data DIR --ckpt CKPT`` it also fits DIR from the NeRF's maps (depth and its label
head's ids; the fit never reads a scene file), scored against ``--truth`` (default
DIR/scene.toml); the extras control runs too when DIR has them. ``--scenes`` with no file
skips the rendered scenes. Timings are wall clock on this machine; the load average is
printed with them.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

from core.cameras import DEFAULT_ANGLE_X, Camera, hemisphere_views
from core.scene import load_scene

ROOT = Path(__file__).resolve().parent.parent

SCENES = ["benchmarks/nerf_scene.toml", "scenes/test_moved_sphere.toml",
          "scenes/test_raised_plane.toml", "scenes/test_low_light.toml"]
EDIT = {"light_position": (-1.6, 0.8, 3.2), "sphere_albedo": (0.9, 0.3, 0.1)}
TARGETS = {"centre": 0.01, "radius": 0.01, "height": 0.01, "albedo": 0.02, "light": 0.05,
           "ambient_rel": 0.10, "specular_rel": 0.20, "shininess_rel": 0.25}


def run_one(label: str, data: Path, geometry, truth, renderer) -> dict:
    from relight.fit import FitError, fit_scene
    from relight.fit.compare import recovery_errors, relit_psnr

    t0 = time.perf_counter()
    try:
        res = fit_scene(data, geometry, intensity=truth.light.intensity)
    except FitError as e:
        print(f"{label}: refused: {e}")
        return {}
    secs = time.perf_counter() - t0
    err = recovery_errors(res.scene, truth)
    cams = [Camera(m, 100, 100, DEFAULT_ANGLE_X, f"h_{i}")
            for i, m in enumerate(hemisphere_views(3, seed=11))]
    ps = relit_psnr(res.scene, truth, cams, EDIT, renderer=renderer)
    return {"label": label, "err": err, "psnr": ps, "seconds": secs, "notes": res.notes,
            "cpu": res.stats["cpu_seconds"],
            "load": os.getloadavg()[0]}


def show(rows: list[dict]) -> None:
    rows = [r for r in rows if r]
    if not rows:
        return
    keys = list(rows[0]["err"])
    print("\n| error | target | " + " | ".join(r["label"] for r in rows) + " |")
    print("|---|---|" + "---|" * len(rows))
    for k in keys:
        tk = TARGETS.get(k, TARGETS["albedo"] if k.startswith("albedo") else None)
        cells = []
        for r in rows:
            v = r["err"][k]
            cells.append(f"{v:.4f}" + (" (miss)" if tk is not None and v > tk else ""))
        print(f"| {k} | {tk if tk is not None else '-'} | " + " | ".join(cells) + " |")
    print("| relit composite, worst / mean dB | >= 35 | " + " | ".join(
        f"{min(r['psnr']):.1f} / {sum(r['psnr']) / len(r['psnr']):.1f}" for r in rows) + " |")
    print("| fit wall s (CPU s, load avg) | <= 60 | " + " | ".join(
        f"{r['seconds']:.1f} ({r['cpu']:.1f}, {r['load']:.1f})" for r in rows) + " |")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", nargs="*", default=SCENES)
    p.add_argument("--views", type=int, default=30)
    p.add_argument("--res", type=int, default=100)
    p.add_argument("--data", help="a dataset with scene.toml, fitted from --ckpt too")
    p.add_argument("--ckpt", help="NeRF checkpoint trained on --data")
    p.add_argument("--truth", help="the true scene of --data, for scoring only "
                   "(default DIR/scene.toml)")
    a = p.parse_args()
    from reference.dataset import dataset_cameras
    from reference.renderer import ReferenceRenderer
    from relight.fit import DatasetExtras, NerfMaps
    from relight.fit.synthetic import write_rgba_dataset

    rows = []
    renderer = None
    with tempfile.TemporaryDirectory() as tmp:
        for s in a.scenes:
            truth = load_scene(ROOT / s)
            renderer = renderer or ReferenceRenderer(truth)
            data = write_rgba_dataset(truth, Path(tmp) / Path(s).stem,
                                      dataset_cameras(a.views, a.res), renderer=renderer)
            rows.append(run_one(f"{Path(s).stem} (extras)", data, DatasetExtras(), truth,
                                renderer))
    if a.data and a.ckpt:
        truth = load_scene(Path(a.truth) if a.truth else Path(a.data) / "scene.toml")
        renderer = renderer or ReferenceRenderer(truth)
        if next(Path(a.data).glob("train/*_depth.exr"), None) is not None:
            rows.append(run_one(f"{Path(a.data).name} (extras)", Path(a.data),
                                DatasetExtras(), truth, renderer))
        rows.append(run_one(f"{Path(a.data).name} (nerf)", Path(a.data), NerfMaps(Path(a.ckpt)),
                            truth, renderer))
    print(f"\nrendered scenes: {a.views} views at {a.res} px; intensity given; relit: light "
          f"{EDIT['light_position']}, sphere albedo {EDIT['sphere_albedo']}, 3 unseen views "
          "100 px k=3")
    show(rows)
    for r in rows:
        for n in r.get("notes", []):
            print(f"note ({r['label']}): {n}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
