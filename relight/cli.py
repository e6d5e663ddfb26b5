"""``python -m relight``: relight every camera of a cameras file and write the components.

    python -m relight --scene S.toml --cameras C.json --method M --geometry G --out DIR
                      [--supersample K] [--prior shapes|centre|none]
    python -m relight fit --ckpt CKPT --data DATA --out FIT.toml [--intensity R G B]
    python -m relight check --ckpt CKPT --data DATA --capture CAPTURE.toml [--split train]

``--prior`` (geometry from depth only; default ``shapes``) says what the method takes from the
scene file's shapes (DESIGN.md "Methods"); ``none`` needs ``nerf:CKPT`` (a field to march for
the shadow rays) with a label head.

Writes ``DIR/<frame>/<component>.exr`` (float32 linear: ambient, diffuse, specular, shadow,
composite, and the informative region mask) and ``composite.png`` (sRGB preview). The whole
output is staged and moved into ``DIR`` only when every frame is done. Bad input: one line,
exit 2. A scene outside the method's validity domain is a warning on stderr, not an error.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

import numpy as np

from core.cli import ArgumentParser, run
from relight.geometry import PRIORS

PROG = "python -m relight"


def parser() -> ArgumentParser:
    from relight import methods

    p = ArgumentParser(prog=PROG, description="Analytic relighting of the sphere-on-a-plane "
                       "scene from known, oracle or NeRF geometry.")
    p.add_argument("--scene", required=True, help="scene TOML (DESIGN.md contract)")
    p.add_argument("--cameras", required=True, help="NeRF-synthetic transforms*.json")
    p.add_argument("--method", required=True, choices=methods.names(),
                   help="relighting method")
    p.add_argument("--geometry", default="analytic",
                   help="analytic (default), oracle:DIR (a reference render with depth.exr "
                        "per frame, at sub-sample resolution for K > 1) or nerf:CKPT")
    p.add_argument("--out", required=True, help="output folder: OUT/<frame>/<component>.exr")
    p.add_argument("--supersample", type=int, default=1, metavar="K",
                   help="K x K sub-samples per pixel, box-averaged (default 1)")
    p.add_argument("--prior", choices=PRIORS, default=None,
                   help="with oracle:DIR or nerf:CKPT: shapes (default; snap onto the known "
                        "shapes, a control), centre (depth point, normal from the known "
                        "centre) or none (the field's own normals, labels and "
                        "transmittance; nerf:CKPT only)")
    p.add_argument("--capture", default=None, metavar="SCENE",
                   help="with --prior none and nerf:CKPT: the scene TOML the NeRF's images "
                        "were taken under (its light, ambient and materials); the field's "
                        "normals are then refined by its colour under that light")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    from pathlib import Path

    from core.atomic import staged_dir
    from core.cameras import load_cameras
    from core.imageio import write_exr, write_png
    from core.scene import load_scene
    from relight import methods
    from relight.api import COMPONENTS, relight
    from relight.geometry import parse_geometry

    args = parser().parse_args(argv)
    if args.supersample < 1:
        raise ValueError(f"supersample: expected a positive integer, got {args.supersample}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out: {out} exists and is not a folder")
    scene = load_scene(args.scene)
    cameras = load_cameras(args.cameras)
    source = parse_geometry(args.geometry)
    method = methods.get(args.method)
    if args.prior == "none" and args.geometry == "analytic":
        raise ValueError("prior: --prior none needs a field to march for the shadow rays "
                         "(--geometry nerf:CKPT); analytic intersects the known shapes exactly")
    if args.prior is not None and args.geometry == "analytic":
        raise ValueError(f"prior: --prior {args.prior} applies to geometry from depth "
                         f"(--geometry oracle:DIR or nerf:CKPT); analytic intersects the "
                         f"known shapes exactly")
    prior = args.prior or "shapes"
    if prior not in method.priors:
        raise ValueError(f"prior: method {method.name} implements --prior "
                         f"{', '.join(method.priors)} only (it takes its geometry from its "
                         f"own tricks)")
    method.check_scene(scene, prior, args.geometry != "analytic")
    source.check(prior)
    capture = None
    if args.capture is not None:
        if prior != "none" or not args.geometry.startswith("nerf:"):
            raise ValueError("capture: --capture refines a NeRF's own normals; it needs "
                             "--prior none and --geometry nerf:CKPT")
        capture = load_scene(args.capture)
    for w in method.domain_warnings(scene):
        print(f"{PROG}: warning: {w}", file=sys.stderr)
    k = args.supersample
    with staged_dir(out) as stage:
        for cam in cameras:
            o, d = cam.rays(k, dtype=np.float32)
            maps = (source.maps(cam, k, prior) if capture is None
                    else source.maps(cam, k, prior, capture=capture))
            if prior == "none":
                maps["visibility"] = source.visibility(cam, k, maps, scene.light.position)
            res = relight(scene, o, d, method=args.method, supersample=k, prior=prior,
                          **maps)
            for c in COMPONENTS:
                write_exr(stage / cam.name / f"{c}.exr", res[c])
            write_exr(stage / cam.name / "mask.exr", res["mask"].astype(np.float32))
            write_png(stage / cam.name / "composite.png", res["composite"])
    return 0


def entry(argv: Sequence[str] | None = None) -> int:
    """``python -m relight [fit|check] ...``: ``fit`` recovers a scene file
    (`relight.fit.cli`), ``check`` scores a NeRF's geometry against its own images
    (`relight.consistency`)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["fit"]:
        from relight.fit.cli import main as fit_main

        return fit_main(args[1:])
    if args[:1] == ["check"]:
        from relight.consistency import main as check_main

        return check_main(args[1:])
    return run(main, args, PROG)
