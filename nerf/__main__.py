"""``python -m nerf train|render``: train a radiance field, render cameras from it.

    python -m nerf train --data DIR --out CKPT [--budget-s S] [--steps N] [--depth-weight W]
                         [--seed X] [--config C.toml]
    python -m nerf render --ckpt CKPT --cameras C.json --out DIR

``train`` reads the transforms and the RGBA PNGs (and the label PNGs when present); the
depth EXRs only with ``--depth-weight`` > 0. ``render`` writes ``DIR/<frame>/rgb.exr``
(linear), ``depth.exr`` (Euclidean distance along the unit ray to where the ray's opacity
reaches `nerf.render.SURFACE_OPACITY`, 0 on background),
``opacity.exr``, ``normal.exr`` (unit, world space), ``labels.png`` (8-bit object ids, for a
model with a label head) and an ``rgb.png`` preview, all built in a staging folder and
moved in at the end.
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
                   help="training wall-clock budget in seconds (default 180); with --steps "
                   "only a cap")
    t.add_argument("--steps", type=int, default=None, metavar="N",
                   help="a fixed number of steps (reproducible; default: the config's "
                   "steps, 0 = the budget drives the schedule)")
    t.add_argument("--depth-weight", type=float, default=None, metavar="W",
                   help="weight of depth supervision from the dataset's depth EXRs "
                   "(default: the config's, 0 = photometric RGBA only)")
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

    if args.steps is not None and args.steps < 1:
        raise UserError(f"--steps: expected an integer >= 1, got {args.steps}")
    if args.depth_weight is not None and not args.depth_weight >= 0:
        raise UserError(f"--depth-weight: expected a number >= 0, got {args.depth_weight}")
    stats = train(args.data, args.out, budget_s=args.budget_s, steps=args.steps,
                  depth_weight=args.depth_weight, seed=args.seed,
                  config=_config(args.config), progress=not args.quiet)
    used = ", ".join(k for k, v in stats["inputs"].items() if v)
    cap = " (stopped by the time budget)" if stats["budget_hit"] and stats[
        "steps_planned"] else ""
    print(f"trained {stats['steps']} steps in {stats['seconds']:.1f} s{cap} on {used}, "
          f"held-out PSNR {stats['psnr']:.2f} dB; wrote {args.out}")
    return 0


def _render(args) -> int:
    from core.atomic import atomic_write_bytes, staged_dir
    from core.cameras import load_cameras
    from core.imageio import to_png_bytes, write_exr, write_png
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
            if "labels" in maps:
                atomic_write_bytes(stage / cam.name / "labels.png", to_png_bytes(maps["labels"]))
    print(f"rendered {len(cams)} views in {time.perf_counter() - t0:.1f} s to {args.out}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    return _train(args) if args.cmd == "train" else _render(args)


def entry(argv: Sequence[str] | None = None) -> int:
    """The ``relight-nerf`` console script: `main` with bad input as one line, exit 2."""
    return run(main, argv, prog=PROG)


if __name__ == "__main__":
    sys.exit(entry())
