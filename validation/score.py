"""``python -m validation.score``: score anyone's renders against Mitsuba's truth.

Two forms. ``--benchmark BENCH --pred PRED --out OUT [--align LIST] [--erode PX]`` scores a
method on a `reference.benchmark` (every condition x view, raw and aligned, below).
``--truth DIR --pred DIR --out DIR`` scores any renders against a ``python -m reference
render`` tree.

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
from validation import align, score_io
from validation.metrics import measure, object_masks, region_masks

PROG = "python -m validation.score"
FIELDS = ("view", "component", "region", "psnr", "ssim", "max_abs_err", "mse", "nonfinite",
          "pixels", "source")


def parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description="Score renders against Mitsuba's truth: PSNR, "
                       "SSIM, max-abs error and MSE per view, component and region; writes "
                       "OUT/metrics.csv and OUT/report.html. Either --benchmark BENCH (a "
                       "`python -m reference benchmark`; PRED/<condition>/r_<i>.png|.exr or "
                       "PRED/<condition>/r_<i>/<component>.exr; raw and aligned, plus "
                       "OUT/metrics.json) or --truth DIR (a `python -m reference render` "
                       "tree; PRED/<frame>/<component>.exr or sRGB .png).")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--benchmark", metavar="BENCH", help="a benchmark folder")
    src.add_argument("--truth", metavar="DIR", help="reference render tree")
    p.add_argument("--pred", required=True, metavar="DIR", help="the renders to score")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--align", default=",".join(align.ALIGNMENTS), metavar="LIST",
                   help="with --benchmark: alignments, comma-separated, of "
                   f"{', '.join(align.ALIGNMENTS)} (default all; none is always scored)")
    p.add_argument("--erode", type=int, default=0, metavar="PX",
                   help="with --benchmark: add region fg_eroded, the foreground eroded by a "
                   "(2 PX + 1) square (2: Stanford-ORB's 5x5; default 0: no such region)")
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


def csv_text(rows: list[dict], fields: tuple[str, ...] = FIELDS) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(float(v)) if k in ("psnr", "ssim", "max_abs_err", "mse", "gain_db")
                        else v) for k, v in r.items()})
    return buf.getvalue()


# -- the benchmark form ---------------------------------------------------------------------
BENCH_FIELDS = ("condition", "view", "component", "region", "align", "psnr", "ssim", "gain_db",
                "mse", "max_abs_err", "pixels", "source")


def benchmark_regions(mask: np.ndarray, erode: int = 0) -> dict[str, np.ndarray]:
    """``mask`` (h, w) object ids -> {region: (h, w) bool}: all, fg (id > 0), fg_eroded (with
    ``erode`` > 0: fg eroded by a (2 erode + 1) square; the image border does not erode),
    sphere, plane, object_<id>."""
    regs = regions(mask)
    fg = np.rint(mask) > 0
    out = {"all": regs.pop("all"), "fg": fg}
    if erode > 0:
        from scipy.ndimage import binary_erosion

        out["fg_eroded"] = binary_erosion(fg, structure=np.ones((2 * erode + 1,) * 2, bool),
                                          border_value=1)
    return out | regs


def _gain(psnr: float, base: float) -> float:
    if psnr == base:  # inf == inf included: no gain
        return 0.0
    return psnr - base


def score_view(truth: dict[str, np.ndarray], pred: dict[str, np.ndarray], mask: np.ndarray,
               aligns: tuple[str, ...], erode: int = 0,
               regs: dict[str, np.ndarray] | None = None
               ) -> tuple[list[dict], dict[str, dict[str, list[float]]], dict]:
    """(rows, {component: {alignment: factors}}, {alignment: aligned images}) of one
    condition and view; ``regs``: `benchmark_regions` of ``mask``, when the caller keeps
    them for the view. Alignments fit over the truth's foreground, on linear values, for
    the radiance components; ``shadow`` (a fraction, not radiance) is scored raw under each."""
    regs = benchmark_regions(mask, erode) if regs is None else regs
    comps = tuple(c for c in score_io.COMPONENTS if c in pred)
    cache: dict = {"regions": regs}
    rows, scales, aligned_imgs = [], {c: {} for c in comps}, {}
    base: dict[tuple[str, str], float] = {}
    pixels = {c: align.foreground(truth[c], pred[c], regs["fg"]) for c in comps
              if c != "shadow" and len(aligns) > 1}
    for a in aligns:
        aligned = {}
        for c in comps:
            f = (np.ones(1 if pred[c].ndim == 2 else pred[c].shape[2])
                 if c == "shadow" or a == "none" else align.fit_pixels(a, *pixels[c]))
            scales[c][a] = [float(x) for x in f]
            aligned[c] = align.apply(pred[c], f)
        aligned_imgs[a] = aligned
        try:
            ms = measure(truth, aligned, mask, components=comps, cache=cache)
        except ValueError as e:  # scikit-image refuses images under 7x7 for SSIM
            raise UserError(f"--benchmark: cannot score {mask.shape[1]}x{mask.shape[0]} "
                            f"images: {str(e).splitlines()[0]}") from None
        for m in ms:
            if a == "none":
                base[(m.component, m.region)] = m.psnr
            rows.append({"component": m.component, "region": m.region, "align": a,
                         "psnr": m.psnr, "ssim": m.ssim,
                         "gain_db": _gain(m.psnr, base[(m.component, m.region)]),
                         "mse": m.mse, "max_abs_err": m.max_abs_err,
                         "pixels": int(regs[m.region].sum())})
    return rows, scales, aligned_imgs


def score_benchmark(bench: Path, pred_dir: Path, aligns: tuple[str, ...], erode: int = 0,
                    keep_images: int = 0) -> dict:
    """Score ``pred_dir`` on the benchmark ``bench``: {"rows", "scales", "missing",
    "ignored", "kept"}. A condition or view without a prediction is named in ``missing``
    (and on stderr), never skipped in silence; bad files raise `core.cli.UserError`."""
    conds, views = score_io.benchmark(bench)
    if not pred_dir.is_dir():
        raise UserError(f"--pred: {pred_dir} is not a folder")
    ignored = sorted(p.name for p in pred_dir.iterdir()
                     if p.is_dir() and not p.name.startswith(".") and p.name not in conds)
    masks: dict[str, tuple[np.ndarray, dict[str, np.ndarray]]] = {}
    rows, scales, missing, kept = [], {}, [], []
    for cond in conds:
        for view in views:
            files = score_io.prediction(pred_dir, cond, view)
            if not files:
                missing.append(f"{cond}/{view}")
                continue
            if view not in masks:  # the view's mask and regions, the same in every condition
                m = score_io.read_image(
                    bench / "test" / "geometry" / view / f"{score_io.MASK}.exr", score_io.MASK)
                masks[view] = (m, benchmark_regions(m, erode))
            truth = {}
            for c in files:
                tp = bench / "test" / cond / view / f"{c}.exr"
                if not tp.is_file():
                    raise UserError(f"--benchmark: {tp} is missing")
                truth[c] = score_io.read_image(tp, c)
            pred = score_io.pred_frame(files, truth)
            for c, img in pred.items():
                score_io.check_finite(img, files[c])
            mask, regs = masks[view]
            got, sc, aligned = score_view(truth, pred, mask, aligns, erode, regs)
            rows += [{"condition": cond, "view": view, **r,
                      "source": files[r["component"]].suffix[1:]} for r in got]
            scales.setdefault(cond, {})[view] = sc
            if len(kept) < keep_images:
                kept.append({"condition": cond, "view": view, "truth": truth,
                             "aligned": aligned, "mask": mask})
    if not rows:
        raise UserError(f"--pred: {pred_dir} holds no prediction for any condition and view "
                        f"of {bench} (expected <condition>/<view>.png, .exr or "
                        f"<condition>/<view>/<component>.exr; conditions: {', '.join(conds)})")
    return {"rows": rows, "scales": scales, "missing": missing, "ignored": ignored,
            "kept": kept, "conditions": conds, "views": views}


def missing_lines(missing: list[str], views: list[str]) -> list[str]:
    """One line per missing condition (all its views) or view."""
    by: dict[str, list[str]] = {}
    for m in missing:
        c, _, v = m.partition("/")
        by.setdefault(c, []).append(v)
    out = []
    for c, vs in by.items():
        if len(vs) == len(views):
            out.append(f"missing: condition {c} (all {len(vs)} views); counted as missing")
        else:
            out += [f"missing: {c}/{v} (no {v}.png, {v}.exr or {v}/<component>.exr); counted "
                    "as missing" for v in vs]
    return out


def _bench_main(args) -> int:
    import json

    from core.atomic import staged_dir
    from validation.outputs.score_page import benchmark_html, benchmark_summary

    try:
        aligns = align.parse(args.align)
    except ValueError as e:
        raise UserError(str(e)) from None
    if args.erode < 0:
        raise UserError(f"--erode: expected an integer >= 0, got {args.erode}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out: {out} exists and is not a folder")
    res = score_benchmark(Path(args.benchmark), Path(args.pred), aligns, args.erode,
                          args.image_views)
    for line in missing_lines(res["missing"], res["views"]):
        print(f"{PROG}: {line}", file=sys.stderr)
    for name in res["ignored"]:
        print(f"{PROG}: ignored: {Path(args.pred) / name} (not a condition of the benchmark)",
              file=sys.stderr)
    summary = benchmark_summary(res["rows"])
    meta = {"benchmark": args.benchmark, "pred": args.pred, "alignments": list(aligns),
            "erode": args.erode, "conditions": res["conditions"], "views": res["views"],
            "scored": len({(r["condition"], r["view"]) for r in res["rows"]}),
            "missing": res["missing"], "ignored": res["ignored"], "summary": summary,
            "scales": res["scales"]}
    html = benchmark_html(res, summary, meta)
    with staged_dir(out) as stage:
        (stage / "metrics.csv").write_text(csv_text(res["rows"], BENCH_FIELDS))
        (stage / "metrics.json").write_text(json.dumps(meta, indent=1, default=_json_num))
        (stage / "report.html").write_text(html)
    print(f"{PROG}: scored {meta['scored']} of {len(res['conditions']) * len(res['views'])} "
          f"condition x view pairs ({len(res['missing'])} missing), {len(res['rows'])} rows; "
          f"wrote {out / 'metrics.csv'}, {out / 'metrics.json'}, {out / 'report.html'}")
    return 0


def _json_num(x):
    return float(x)


def main(argv: Sequence[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if args.image_views < 0:
        raise UserError(f"--image-views: expected an integer >= 0, got {args.image_views}")
    if args.benchmark is not None:
        return _bench_main(args)
    if args.erode or args.align != parser().get_default("align"):
        raise UserError(f"--{'erode' if args.erode else 'align'}: only with --benchmark "
                        "(a --truth tree is scored raw)")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out: {out} exists and is not a folder")
    rows, kept = score_trees(Path(args.truth), Path(args.pred), args.image_views)

    from core.atomic import staged_dir
    from validation.outputs.score_page import report_html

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
