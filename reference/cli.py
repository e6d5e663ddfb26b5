"""``python -m reference render|dataset|benchmark``: Mitsuba 3 ground truth on disk.

Bad input (an invalid scene or camera file, a bad option) exits 2 with one line naming the
problem, and nothing is written to ``--out``: outputs are built in a staging folder and
merged in only when complete (`core.atomic.staged_dir`).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from core.cli import ArgumentParser, UserError, run

PROG = "python -m reference"
DEFAULT_K = 3


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description="Mitsuba 3 ground truth of the sphere-on-a-plane "
                       "scene: every shading component and the pixel-centre geometry.")
    sub = p.add_subparsers(dest="command", required=True, parser_class=ArgumentParser)
    r = sub.add_parser(
        "render", help="render the components of every camera of a transforms JSON",
        description="Writes OUT/<frame>/<component>.exr (float32 linear) for ambient, diffuse, "
        "specular, shadow, composite, depth, normal, mask, and OUT/<frame>/composite.png "
        "(sRGB preview). Shading is box-averaged over K x K unjittered stratified "
        "sub-samples (spp = K*K); geometry is that of the pixel-centre ray.")
    r.add_argument("--scene", required=True, help="scene TOML file")
    r.add_argument("--cameras", required=True, help="NeRF-synthetic transforms JSON")
    r.add_argument("--out", required=True, help="output folder")
    r.add_argument("--supersample", type=int, default=DEFAULT_K, metavar="K",
                   help=f"K x K sub-samples per pixel (default {DEFAULT_K})")
    d = sub.add_parser(
        "dataset", help="write a NeRF-synthetic dataset as Blender writes one (RGBA PNGs)",
        description="N views on the upper hemisphere (radius 4.03, camera_angle_x "
        "0.7494921684265137, R x R pixels), split in order: 10% val and 10% test (rounded, "
        "at least 1 each), the rest train (N >= 3). Writes transforms_{train,val,test}.json "
        "and <split>/r_<i>.png: 8-bit RGBA, alpha = coverage of the K x K sub-samples, colour "
        "straight so that compositing over black gives the sRGB composite. Extras (no reader "
        "needs them; --no-extras leaves them out): <split>/r_<i>.exr (linear composite), "
        "r_<i>_depth.exr, r_<i>_normal.exr, r_<i>_mask.exr (pixel-centre geometry), "
        "r_<i>_label.png (8-bit object ids: 0 none, 1 sphere, 2 plane) and scene.toml.")
    d.add_argument("--scene", required=True, help="scene TOML file")
    d.add_argument("--views", type=int, required=True, metavar="N", help="number of views")
    d.add_argument("--res", type=int, required=True, metavar="R", help="image side in pixels")
    d.add_argument("--out", required=True, help="output folder")
    d.add_argument("--seed", type=int, default=0, metavar="X",
                   help="seed of the view directions (default 0)")
    d.add_argument("--supersample", type=int, default=DEFAULT_K, metavar="K",
                   help=f"K x K sub-samples per pixel (default {DEFAULT_K})")
    d.add_argument("--no-extras", action="store_true",
                   help="write only the transforms and the RGBA PNGs")
    b = sub.add_parser(
        "benchmark", help="write a relighting benchmark: a capture and the relit truth",
        description="Writes BENCH/transforms_train.json and train/r_<i>.png (+ _label.png): "
        "the capture under the scene's light; BENCH/transforms_test.json: evaluation views, "
        "each at least 5 deg from every training view; BENCH/conditions.json: each light x "
        "colour of the conditions file; BENCH/test/<condition>/r_<i>.png and "
        "r_<i>/<component>.exr: the relit truth; BENCH/test/geometry/r_<i>/{depth,normal,"
        "mask,albedo}.exr; BENCH/README.md: the protocol (docs/DESIGN.md, Benchmark).")
    b.add_argument("--scene", required=True, help="scene TOML file (the capture's)")
    b.add_argument("--conditions", required=True, metavar="C.toml",
                   help="[[lights]] and [[colours]] tables (a matrix config works)")
    b.add_argument("--train-views", type=int, required=True, metavar="N")
    b.add_argument("--test-views", type=int, required=True, metavar="M")
    b.add_argument("--res", type=int, required=True, metavar="R", help="image side in pixels")
    b.add_argument("--out", required=True, metavar="BENCH", help="output folder")
    b.add_argument("--seed", type=int, default=0, metavar="X",
                   help="seed of the capture's views (default 0)")
    b.add_argument("--supersample", type=int, default=DEFAULT_K, metavar="K",
                   help=f"K x K sub-samples per pixel (default {DEFAULT_K})")
    return p


def _check_out(out: str) -> str:
    from pathlib import Path

    if Path(out).exists() and not Path(out).is_dir():
        raise UserError(f"--out: {out} exists and is not a folder; expected a folder path")
    return out


def _progress(total: int, what: str):
    """A tqdm bar on stderr when it is a terminal, else None (quiet in logs and tests)."""
    if not sys.stderr.isatty():
        return None
    from tqdm import tqdm

    bar = tqdm(total=total, unit=what, file=sys.stderr)
    return lambda *_: bar.update(1)


def _check_k(k: int) -> int:
    if not 1 <= k <= 16:
        raise UserError(f"--supersample: expected an integer in [1, 16], got {k}")
    return k


def _render(args) -> int:
    from core.atomic import staged_dir
    from core.cameras import load_cameras
    from core.scene import load_scene

    scene = load_scene(args.scene)
    cameras = load_cameras(args.cameras)
    k = _check_k(args.supersample)
    _check_out(args.out)
    from reference.renderer import ReferenceRenderer
    from reference.writers import write_components

    r = ReferenceRenderer(scene)
    step = _progress(len(cameras), "frame")
    with staged_dir(args.out) as stage:
        for cam in cameras:
            write_components(stage / cam.name, r.render(cam, k=k))
            if step:
                step()
    print(f"wrote {len(cameras)} frame(s) to {args.out}")
    return 0


def _dataset(args) -> int:
    from core.atomic import staged_dir
    from core.scene import load_scene
    from reference.dataset import dataset_cameras

    scene = load_scene(args.scene)
    k = _check_k(args.supersample)
    dataset_cameras(args.views, args.res, args.seed)  # validates before anything is written
    _check_out(args.out)
    from reference.dataset import write_dataset

    with staged_dir(args.out) as stage:
        counts = write_dataset(scene, stage, views=args.views, res=args.res, seed=args.seed, k=k,
                               extras=not args.no_extras, progress=_progress(args.views, "view"))
    print(f"wrote {sum(counts.values())} views ({counts['train']} train, {counts['val']} val, "
          f"{counts['test']} test) to {args.out}")
    return 0


def _benchmark(args) -> int:
    from core.atomic import staged_dir
    from core.conditions import ConditionsError, load_conditions
    from core.scene import load_scene
    from reference.benchmark import benchmark_cameras

    scene = load_scene(args.scene)
    try:
        conditions = load_conditions(args.conditions, scene)
    except ConditionsError as e:
        raise UserError(f"--conditions: {e}") from None
    k = _check_k(args.supersample)
    try:  # validates the counts and the held-out views before anything is written
        benchmark_cameras(args.train_views, args.test_views, args.res, args.seed)
    except ValueError as e:
        raise UserError(str(e)) from None
    _check_out(args.out)
    from reference.benchmark import write_benchmark

    command = " ".join(["python -m reference benchmark", "--scene", args.scene, "--conditions",
                        args.conditions, "--train-views", str(args.train_views),
                        "--test-views", str(args.test_views), "--res", str(args.res),
                        "--out", args.out, "--seed", str(args.seed)]
                       + (["--supersample", str(k)] if k != DEFAULT_K else []))
    total = args.train_views + args.test_views * len(conditions)
    with staged_dir(args.out) as stage:
        counts = write_benchmark(scene, conditions, stage, train_views=args.train_views,
                                 test_views=args.test_views, res=args.res, seed=args.seed, k=k,
                                 command=command, progress=_progress(total, "image"))
    print(f"wrote a benchmark of {counts['train']} training views, {counts['test']} evaluation "
          f"views x {counts['conditions']} conditions to {args.out}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    return {"render": _render, "dataset": _dataset, "benchmark": _benchmark}[args.command](args)


def entry(argv: Sequence[str] | None = None) -> int:
    return run(main, argv, prog=PROG)


if __name__ == "__main__":
    sys.exit(entry())
