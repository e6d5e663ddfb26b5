"""The capture check: a field's own geometry, relit under the capture's light, against the
images it was trained on. A figure that needs no truth.

    >>> from relight.consistency import capture_check
    >>> r = capture_check(parse_geometry("nerf:M.pt"), capture, split.cameras, split.display,
    ...                   split.alpha)
    >>> r.psnr, r.views            # pooled dB; [(name, dB, outlier share)]
    >>> r.verdict                  # 'landed' or 'NOT LANDED: ...' (r.landed, r.outliers)

Each view is relit with ``exact`` + prior ``none`` from the field's maps (`relight.geometry`:
its depth, normals, labels and transmittance) under ``capture``, the scene the images were
taken under: its light, ambient term and materials, which the relit composite needs and
nothing about shape (a scene recovered by ``python -m relight fit`` serves). The composite
(sRGB, clipped to [0, 1]) is compared with the image on the pixels the image covers fully
(alpha >= ``FULL``; silhouette pixels mix in the background). A pixel's squared error,
summed over RGB, counts up to ``CAP`` (0.03: about 0.1 per channel), so the horizon and the
silhouettes' last pixels, where a field's geometry ends, do not outweigh the rest; the share
of capped pixels is reported. PSNR = 10 log10(3 n / sum min(e, CAP)), data range 1
(`core.metrics.psnr_from_sse`; NaN for a view with no fully covered pixel).

What it sees is the geometry the images fix: a plane standing up in front of the truth
changes the shading the images show, so it costs here; what no training view sees, it cannot.
Over NeRFs of one scene trained alike it tends to rank them as their unseen views' relit
composite against Mitsuba does, across training lengths not (evidence: ``python -m
benchmarks.nerf_relight --check``; figures: docs/decisions.md), hence a verdict of its own.

The verdict (`CaptureCheck.verdict`) reads the field's own colour, scored the same way
(``own``: its rendered colour against each image): a field that has not landed (part of the
plane floating) fails to reproduce one or two of its own training views, which fall more than
``OUTLIER_DB`` (5 dB) below its median view, where a landed field's worst view stays within
about 4. The relit figures do not separate them: their worst views are the ones the
relighting itself gets wrong, about as bad for every field, and a field trained longer
scores its relit views lower, its unseen ones no lower (measurements: docs/decisions.md). The
verdict needs several views, sees no error that every view shares, and nothing that no
training view sees. The views render from the box (`nerf.inference.RENDER_NEAR`), as a new
camera does, so what hangs inside a training camera's near counts against its view (the
verdict beside the unseen views' figures, per capture and seed: ``python -m
benchmarks.nerf_seeds``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from core.cameras import Camera
from core.imageio import srgb_encode
from core.metrics import psnr_from_sse
from core.scene import Scene

FULL = 0.999   # the alpha of a fully covered pixel
CAP = 0.03     # the most squared error (summed over RGB) one pixel counts
OUTLIER_DB = 5.0  # how far below the median view a view's own colour may fall and still land


@dataclass(frozen=True)
class CaptureCheck:
    """``psnr``: pooled over every view's counted pixels (dB); ``views``: per view (name, dB,
    share of its counted pixels whose error was capped); ``pixels``: pixels counted; ``own``:
    per view, the field's own rendered colour against its image (dB, counted as the relit
    composite is), empty for a source that renders no colour."""

    psnr: float
    views: list[tuple[str, float, float]]
    pixels: int
    own: list[float] = field(default_factory=list)

    @property
    def outliers(self) -> list[tuple[str, float]]:
        """(name, own dB) of the views whose own colour falls more than `OUTLIER_DB` below
        the median view's, worst first."""
        own = np.asarray(self.own, np.float64)
        if own.size == 0 or np.isnan(own).all():
            return []
        floor = float(np.nanmedian(own)) - OUTLIER_DB
        bad = [(v[0], float(db)) for v, db in zip(self.views, own, strict=True) if db < floor]
        return sorted(bad, key=lambda x: x[1])

    @property
    def landed(self) -> bool | None:
        """False if some view is an `outliers` one, None without the own colour."""
        if len(self.own) == 0 or np.isnan(np.asarray(self.own, np.float64)).all():
            return None
        return not self.outliers

    @property
    def verdict(self) -> str:
        """One line: ``landed``, ``NOT LANDED: <the views and figures>`` or ``unknown``."""
        if self.landed is None:
            return "unknown: the source renders no colour of its own"
        if self.landed:
            return "landed"
        med = float(np.nanmedian(np.asarray(self.own, np.float64)))
        names = ", ".join(f"{n} {db:.2f} dB" for n, db in self.outliers)
        return (f"NOT LANDED: its own colour misses {names}, more than {OUTLIER_DB:g} dB "
                f"below its median view ({med:.2f} dB); retrain (another seed or more steps)")


def view_error(composite: np.ndarray, display: np.ndarray, alpha: np.ndarray,
               cap: float = CAP) -> tuple[float, int, int]:
    """(capped squared error summed, pixels counted, pixels capped) of one view: linear
    (h, w, 3) ``composite`` against the (h, w, 3) sRGB image ``display`` where the (h, w)
    ``alpha`` is at least `FULL`."""
    x = np.clip(srgb_encode(np.asarray(composite, np.float64)), 0.0, 1.0)
    sel = np.asarray(alpha) >= FULL
    e = ((x[sel] - np.asarray(display, np.float64)[sel]) ** 2).sum(-1)
    return float(np.minimum(e, cap).sum()), int(sel.sum()), int((e > cap).sum())


def capture_check(source, capture: Scene, cameras: list[Camera], display: np.ndarray,
                  alpha: np.ndarray, *, k: int = 2) -> CaptureCheck:
    """Relight each of ``cameras`` under ``capture`` from ``source`` (a `relight.geometry`
    ``nerf:CKPT`` source with a label head) and score it against its image: ``display``
    (n, h, w, 3) sRGB, ``alpha`` (n, h, w) coverage, at supersample ``k``."""
    from relight.api import relight

    if not isinstance(capture, Scene):
        raise ValueError(f"capture: expected a core.scene.Scene, got {type(capture).__name__}")
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"supersample: expected a positive integer, got {k!r}")
    if len(cameras) == 0 or len(display) != len(cameras) or len(alpha) != len(cameras):
        raise ValueError(f"cameras: expected one image and alpha per camera, got "
                         f"{len(cameras)} cameras, {len(display)} images, {len(alpha)} alphas")
    source.check("none")
    render = getattr(source, "render", None)  # the field's own colour, where it has one
    views, own, se_all, n_all = [], [], 0.0, 0
    for cam, img, a in zip(cameras, display, alpha, strict=True):
        if img.shape[:2] != (cam.h, cam.w):
            raise ValueError(f"display: image of {cam.name} is {img.shape[1]}x{img.shape[0]}, "
                             f"its camera {cam.w}x{cam.h}")
        o, d = cam.rays(k, dtype=np.float32)
        maps = source.maps(cam, k, "none")
        vis = source.visibility(cam, k, maps, capture.light.position)
        out = relight(capture, o, d, method="exact", prior="none", supersample=k,
                      visibility=vis, **{n: maps[n] for n in ("depth", "opacity", "normal",
                                                              "labels")})
        se, n, capped = view_error(out["composite"], img, a)
        views.append((cam.name, psnr_from_sse(se, 3 * n, data_range=1.0), capped / max(n, 1)))
        se_all += se
        n_all += n
        if render is not None:
            rgb = np.asarray(render(cam, k, ("rgb",))["rgb"], np.float64)
            rgb = rgb.reshape(cam.h, k, cam.w, k, 3).mean(axis=(1, 3))
            se_own, n_own, _ = view_error(rgb, img, a)
            own.append(psnr_from_sse(se_own, 3 * n_own, data_range=1.0))
    return CaptureCheck(psnr_from_sse(se_all, 3 * n_all, data_range=1.0), views, n_all, own)


PROG = "python -m relight check"


def main(argv=None) -> int:
    """``python -m relight check``: print the capture check and its verdict; exit 0 landed,
    1 not landed (a script can stop before relighting a bad field), 2 bad input (one line)."""
    from core.cli import run

    return run(_main, argv, PROG)


def _main(argv) -> int:
    from pathlib import Path

    from core.cli import ArgumentParser
    from core.scene import load_scene
    from nerf.data import load_split
    from relight.geometry import parse_geometry

    p = ArgumentParser(prog=PROG, description="A NeRF's own geometry relit under the capture's "
                       "light against its images, and its own colour: a check that needs no "
                       "truth. Exit 0: landed; 1: NOT LANDED (a training view its own colour "
                       f"misses by more than {OUTLIER_DB:g} dB below the median view); 2: bad "
                       "input.")
    p.add_argument("--ckpt", required=True, help="NeRF checkpoint with a label head")
    p.add_argument("--data", required=True, help="its NeRF-synthetic dataset (RGBA PNGs)")
    p.add_argument("--capture", required=True, metavar="SCENE",
                   help="the scene TOML the images were taken under (its light, ambient and "
                        "materials; python -m relight fit recovers one)")
    p.add_argument("--split", default="train", help="the split to score (default train)")
    p.add_argument("--supersample", type=int, default=2, metavar="K",
                   help="K x K sub-samples per pixel (default 2)")
    args = p.parse_args(argv)
    if args.supersample < 1:
        raise ValueError(f"supersample: expected a positive integer, got {args.supersample}")
    data = Path(args.data)
    if not data.is_dir():
        raise FileNotFoundError(f"data: dataset folder not found: {data}")
    capture = load_scene(args.capture)
    source = parse_geometry(f"nerf:{args.ckpt}")
    source.check("none")
    split = load_split(data, args.split)
    if split is None:
        raise FileNotFoundError(f"split: {data / f'transforms_{args.split}.json'} not found")
    r = capture_check(source, capture, split.cameras, split.display, split.alpha,
                      k=args.supersample)
    print(f"# {args.ckpt} relit under {args.capture}'s light against {data}/{args.split} "
          f"({len(r.views)} views, k = {args.supersample}; pixels with alpha >= {FULL}, "
          f"squared error capped at {CAP}; own: the NeRF's own colour, counted alike)")
    for (name, db, capped), own in zip(r.views, r.own, strict=True):
        print(f"{name:12} {db:6.2f} dB   capped {100 * capped:5.2f} %   own {own:6.2f} dB")
    print(f"{'pooled':12} {r.psnr:6.2f} dB   ({r.pixels} pixels)   own median "
          f"{np.nanmedian(r.own):6.2f} dB")
    print(f"verdict: {r.verdict}")
    return 0 if r.landed else 1
