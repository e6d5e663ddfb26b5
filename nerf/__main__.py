"""``python -m nerf train|render``: train a radiance field, render cameras from it.

    python -m nerf train --data DIR --out CKPT [--budget-s S] [--seed X] [--config C.toml]
    python -m nerf render --ckpt CKPT --cameras C.json --out DIR

``render`` writes ``DIR/<frame>/rgb.exr`` (linear), ``depth.exr`` (Euclidean distance along
the unit ray, 0 on background), ``opacity.exr``, ``normal.exr`` (world, from the density
gradient) and an ``rgb.png`` preview, all built in a staging folder and moved in at the end.
Bad input: one line on stderr, exit 2.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Sequence

from core.cli import ArgumentParser, UserError, run
from core.tomlfile import read_toml

PROG = "python -m nerf"


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description="Train and render the project's radiance field.")
    sub = p.add_subparsers(dest="cmd", required=True, parser_class=ArgumentParser)
    t = sub.add_parser("train", help="train on a NeRF-synthetic dataset")
    t.add_argument("--data", required=True, help="dataset folder (transforms_*.json)")
    t.add_argument("--out", required=True, help="checkpoint file to write")
    t.add_argument("--budget-s", type=float, default=180.0,
                   help="training wall-clock budget in seconds (default 180)")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--config", help="TOML file of NerfConfig overrides")
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    r = sub.add_parser("render", help="render cameras from a checkpoint")
    r.add_argument("--ckpt", required=True, help="checkpoint from `train`")
    r.add_argument("--cameras", required=True, help="transforms*.json with the cameras")
    r.add_argument("--out", required=True, help="output folder")
    return p


def _config(path: str | None) -> dict | None:
    if path is None:
        return None
    return read_toml(path, what="config", error=UserError)


def _train(args) -> int:
    from nerf.train import train

    stats = train(args.data, args.out, budget_s=args.budget_s, seed=args.seed,
                  config=_config(args.config), progress=not args.quiet)
    print(f"trained {stats['steps']} steps in {stats['seconds']:.1f} s, held-out PSNR "
          f"{stats['psnr']:.2f} dB; wrote {args.out}")
    return 0


def _render(args) -> int:
    from core.atomic import staged_dir
    from core.cameras import load_cameras
    from core.imageio import write_exr, write_png
    from nerf.checkpoint import load_checkpoint
    from nerf.render import render_camera

    cams = load_cameras(args.cameras)
    field = load_checkpoint(args.ckpt)
    t0 = time.perf_counter()
    with staged_dir(args.out) as stage:
        for cam in cams:
            maps = render_camera(field, cam)
            for key in ("rgb", "depth", "opacity", "normal"):
                write_exr(stage / cam.name / f"{key}.exr", maps[key])
            write_png(stage / cam.name / "rgb.png", maps["rgb"])
    print(f"rendered {len(cams)} views in {time.perf_counter() - t0:.1f} s to {args.out}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    return _train(args) if args.cmd == "train" else _render(args)


if __name__ == "__main__":
    sys.exit(run(main, prog=PROG))
