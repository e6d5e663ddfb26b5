"""``python -m relight fit``: the scene file recovered from a NeRF and its RGBA dataset.

    python -m relight fit --ckpt CKPT --data DATA --out FIT.toml [--intensity R G B]
    python -m relight fit --extras --data DATA --out FIT.toml      (a control, see below)

Writes FIT.toml in the DESIGN.md scene schema (``core.scene.load_scene`` reads it): sphere
centre, radius, albedo, specular, shininess; plane height, extent, albedo; the training
light's position for the given intensity; the ambient radiance. Notes on what was assumed go
to stderr (and into the file as comments). ``--extras`` takes the surface points from the
dataset's own depth, normal and label files instead of the NeRF: ground-truth geometry, a
control that separates the fit's error from the NeRF's. Bad input or a capture the fit cannot
trust (no shadow visible, the light behind the camera, a highlight too small to fit the
exponent) exits 2 with one line, and nothing is written.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from core.cli import ArgumentParser, run

PROG = "python -m relight fit"


def parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description="Recover the scene file (shapes, materials, "
                       "training light, ambient) from a NeRF and its RGBA training images.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--ckpt", help="NeRF checkpoint: depth, normals (and labels) per view")
    src.add_argument("--extras", action="store_true",
                     help="control: the dataset's own depth/normal/label files instead")
    p.add_argument("--data", required=True, help="NeRF-synthetic dataset folder (RGBA PNGs)")
    p.add_argument("--out", required=True, help="scene TOML to write")
    p.add_argument("--intensity", type=float, nargs=3, metavar=("R", "G", "B"),
                   help="the training light's intensity (default: the scene default 8 8 8)")
    p.add_argument("--supersample", type=int, default=3, metavar="K",
                   help="K x K sub-samples per sphere pixel in the shading model, "
                        "box-averaged like the renders (default 3)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command; bad input: one line on stderr and 2 (never a traceback)."""
    return run(_main, argv, PROG)


def _main(argv: Sequence[str] | None) -> int:
    from core.atomic import atomic_write_text
    from relight.fit.errors import FitError
    from relight.fit.geometry import provider
    from relight.fit.scene import fit_scene

    args = parser().parse_args(argv)
    out = Path(args.out)
    if out.is_dir():
        raise FitError(f"out: {out} is a folder; expected a .toml file path")
    if not 1 <= args.supersample <= 8:
        raise FitError(f"supersample: expected an integer in [1, 8], got {args.supersample}")
    geo = provider("extras" if args.extras else f"nerf:{args.ckpt}")
    res = fit_scene(args.data, geo, intensity=args.intensity, supersample=args.supersample)
    for n in res.notes:
        print(f"{PROG}: note: {n}", file=sys.stderr)
    head = [f"# recovered by {PROG} from {args.data} (geometry: {geo.name}) in "
            f"{res.stats['seconds']:.1f} s"] + [f"# note: {n}" for n in res.notes]
    atomic_write_text(out, "\n".join(head) + "\n" + res.scene.to_toml())
    s = res.scene
    print(f"wrote {out}: sphere centre {_v(s.sphere.center)} radius {s.sphere.radius:.4f}, "
          f"plane height {s.plane.height:.4f}, light {_v(s.light.position)}, "
          f"{res.stats['seconds']:.1f} s")
    return 0


def _v(x) -> str:
    return "(" + ", ".join(f"{float(a):.3f}" for a in x) + ")"


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
