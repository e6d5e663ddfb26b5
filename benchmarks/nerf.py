"""NeRF benchmark: held-out PSNR against training seconds, and model size against accuracy.

    python -m benchmarks.nerf                 # main model, 180 s, on the benchmark scene
    python -m benchmarks.nerf --sweep         # + grid resolution x feature width sweep
    python -m benchmarks.nerf --data DIR      # on an existing dataset instead

The dataset is ``python -m reference dataset --scene benchmarks/nerf_scene.toml --views 60
--res 100`` (a scene the NeRF was not tuned on), cached under ``.cache/benchmarks/nerf``.
Scores: PSNR on display values (sRGB-encoded, clipped, data_range 1) over the test split;
median foreground depth error (|depth - reference depth| where the reference hits
something) over the test split; render seconds of one 800 x 800 view (a test camera at 8x).
Times are wall clock on whatever else the machine is doing: say so when you quote them.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

import nerf  # noqa: E402
from core.imageio import read_exr  # noqa: E402
from core.scene import load_scene  # noqa: E402
from nerf.data import load_dataset  # noqa: E402
from nerf.metrics import depth_error, psnr_display  # noqa: E402

SCENE = ROOT / "benchmarks" / "nerf_scene.toml"
SWEEP = [(res, feat) for res in (96, 160, 224) for feat in (4, 8)]


def dataset(views: int, res: int) -> Path:
    key = load_scene(SCENE).key
    out = ROOT / ".cache" / "benchmarks" / "nerf" / f"{key}_{views}_{res}"
    if not (out / "transforms_test.json").is_file():
        subprocess.run([sys.executable, "-m", "reference", "dataset", "--scene", str(SCENE),
                        "--views", str(views), "--res", str(res), "--out", str(out)],
                       check=True, cwd=ROOT)
    return out


def score(ckpt: Path, data_dir: Path, big_render: bool = True) -> dict:
    field = nerf.load_checkpoint(ckpt)
    split = load_dataset(data_dir).splits["test"]
    psnrs, derr = [], []
    for cam, img in zip(split.cameras, split.images, strict=True):
        maps = nerf.render_camera(field, cam)
        gt_depth = read_exr(data_dir / "test" / f"{cam.name}_depth.exr")
        psnrs.append(psnr_display(maps["rgb"], img))
        derr.append(depth_error(maps["depth"], gt_depth))
    big = split.cameras[0].scaled(max(1, 800 // split.cameras[0].w))
    render_s = float("nan")
    if big_render:
        t0 = time.perf_counter()
        nerf.render_camera(field, big)
        render_s = time.perf_counter() - t0
    return {"psnr": float(np.mean(psnrs)), "depth": float(np.median(derr)),
            "render_s": render_s, "render_px": f"{big.w}x{big.h}"}


def run_one(data_dir: Path, out: Path, budget: float, config: dict | None,
            big_render: bool = True) -> dict:
    stats = nerf.train(data_dir, out, budget_s=budget, seed=0, config=config, progress=False)
    return stats | score(out, data_dir, big_render)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, help="dataset folder (default: the benchmark scene)")
    ap.add_argument("--budget-s", type=float, default=180.0)
    ap.add_argument("--sweep", action="store_true", help="also sweep grid size x features")
    ap.add_argument("--sweep-budget-s", type=float, default=60.0)
    ap.add_argument("--out", type=Path, default=ROOT / ".cache" / "benchmarks" / "nerf")
    args = ap.parse_args(argv)
    data_dir = args.data or dataset(60, 100)
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"dataset: {data_dir}")

    r = run_one(data_dir, args.out / "main.pt", args.budget_s, None)
    print(f"\nmain model: res {r['res']} {r['shape']}, {r['params']:,} parameters, "
          f"{r['steps']} steps in {r['seconds']:.0f} s ({r['threads']} threads, {r['device']})")
    print("\n| train s | step | held-out (val) PSNR dB |")
    print("|--------:|-----:|----------------------:|")
    for c in r["curve"]:
        print(f"| {c['seconds']:7.1f} | {c['step']:4d} | {c['psnr']:21.2f} |")
    print(f"\ntest PSNR {r['psnr']:.2f} dB, median depth error {r['depth']:.4f} "
          f"({100 * r['depth'] / 4.03:.2f}% of 4.03), render {r['render_px']} "
          f"{r['render_s']:.2f} s")

    if args.sweep:
        print(f"\nsweep, {args.sweep_budget_s:.0f} s each:")
        print("\n| res | features | params | steps | train s | test PSNR dB | depth err |")
        print("|----:|---------:|-------:|------:|--------:|-------------:|----------:|")
        for res, feat in SWEEP:
            s = run_one(data_dir, args.out / f"sweep_{res}_{feat}.pt", args.sweep_budget_s,
                        {"res": res, "features": feat}, big_render=False)
            print(f"| {res} | {feat} | {s['params']:,} | {s['steps']} | {s['seconds']:.0f} | "
                  f"{s['psnr']:.2f} | {s['depth']:.4f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
