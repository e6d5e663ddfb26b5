"""``python -m validation.score --truth DIR --pred DIR --out DIR``: score anyone's renders.

The truth is a ``python -m reference render`` tree, the prediction the same layout with any
subset of the components (`validation.score_io` says what is read and how). Every frame of
one tree must be in the other. Regions come from the truth's ``mask``: ``all``, ``sphere``
(id 1), ``plane`` (id 2) and ``object_<id>`` for every other id present in a frame.

Metrics are `validation.metrics.measure`, as in the matrix: PSNR and SSIM (scikit-image,
``data_range = 1``) on display values (linear radiance sRGB-encoded and clipped to [0, 1];
``shadow`` as it is), ``mse`` the mean squared error of those display values over the region
(PSNR = 10 log10(1 / mse)), ``max_abs_err`` the largest linear absolute error (max over
channels), ``nonfinite`` the prediction's NaN/inf pixels (scored as 0).

Writes ``OUT/metrics.csv`` (one row per view x component x region:
``view,component,region,psnr,ssim,max_abs_err,mse,nonfinite,pixels,source``) and
``OUT/report.html`` (one file, images embedded). Bad input (a missing frame, mask or file, a
size mismatch, an unreadable file, a frame without components) exits 2 with one line and
writes nothing.
"""

from __future__ import annotations

import csv
import io
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from core.cli import ArgumentParser, UserError, run
from validation import score_io
from validation.metrics import measure, object_masks, region_masks

PROG = "python -m validation.score"
FIELDS = ("view", "component", "region", "psnr", "ssim", "max_abs_err", "mse", "nonfinite",
          "pixels", "source")


def parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description="Score renders (DIR/<frame>/<component>.exr, or "
                       "sRGB .png) against a `python -m reference render` tree: PSNR, SSIM, "
                       "max-abs error and MSE per view, component and region; writes "
                       "OUT/metrics.csv and OUT/report.html.")
    p.add_argument("--truth", required=True, metavar="DIR", help="reference render tree")
    p.add_argument("--pred", required=True, metavar="DIR", help="the renders to score")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--image-views", type=int, default=3, metavar="N",
                   help="views shown as images in the report (default 3; tables list all)")
    return p


def regions(mask: np.ndarray) -> dict[str, np.ndarray]:
    """``mask`` (h, w) object ids -> {region: (h, w) bool}: all, sphere, plane, object_<id>."""
    ids = np.unique(np.rint(mask).astype(np.int64))
    return {**region_masks(mask), **object_masks(mask, [i for i in ids if i > 2])}


def score_frame(truth: dict[str, np.ndarray], pred: dict[str, np.ndarray], mask: np.ndarray
                ) -> list[dict]:
    """Rows (dicts of `FIELDS` but ``view`` and ``source``) for one frame's components."""
    regs = regions(mask)
    comps = tuple(c for c in score_io.COMPONENTS if c in pred)
    try:
        ms = measure(truth, pred, mask, components=comps, cache={"regions": regs})
    except ValueError as e:  # scikit-image refuses images under 7x7 for SSIM
        raise UserError(f"--truth: cannot score {mask.shape[1]}x{mask.shape[0]} images: "
                        f"{str(e).splitlines()[0]}") from None
    return [{"component": m.component, "region": m.region, "psnr": m.psnr, "ssim": m.ssim,
             "max_abs_err": m.max_abs_err, "mse": m.mse, "nonfinite": m.nonfinite,
             "pixels": int(regs[m.region].sum())} for m in ms]


def score_trees(truth_dir: Path, pred_dir: Path, keep_images: int = 0
                ) -> tuple[list[dict], list[dict]]:
    """(rows of every frame, the first ``keep_images`` frames' images for the report).

    A kept frame is {"view", "truth": {component: image}, "pred": {...}, "mask": (h, w)}.
    """
    t_frames = score_io.frames(truth_dir, "truth")
    p_frames = score_io.frames(pred_dir, "pred")
    score_io.check_frames(t_frames, p_frames)
    rows, kept = [], []
    for view in t_frames:
        files = score_io.components(pred_dir / view)
        truth, mask = score_io.truth_frame(truth_dir / view, list(files))
        pred = score_io.pred_frame(files, truth)
        for r in score_frame(truth, pred, mask):
            rows.append({"view": view, **r, "source": files[r["component"]].suffix[1:]})
        if len(kept) < keep_images:
            kept.append({"view": view, "truth": truth, "pred": pred, "mask": mask})
    return rows, kept


def csv_text(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=FIELDS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(float(v)) if k in ("psnr", "ssim", "max_abs_err", "mse") else v)
                    for k, v in r.items()})
    return buf.getvalue()


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.image_views < 0:
        raise UserError(f"--image-views: expected an integer >= 0, got {args.image_views}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out: {out} exists and is not a folder")
    rows, kept = score_trees(Path(args.truth), Path(args.pred), args.image_views)

    from core.atomic import staged_dir
    from validation.score_report import report_html

    html = report_html(rows, kept, truth=args.truth, pred=args.pred)
    with staged_dir(out) as stage:
        (stage / "metrics.csv").write_text(csv_text(rows))
        (stage / "report.html").write_text(html)
    n = len({r["view"] for r in rows})
    print(f"{PROG}: scored {n} views, {len(rows)} rows; wrote {out / 'metrics.csv'}, "
          f"{out / 'report.html'}")
    return 0


def entry(argv: Sequence[str] | None = None) -> int:
    return run(main, argv, prog=PROG)


if __name__ == "__main__":
    sys.exit(entry())
