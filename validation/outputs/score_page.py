"""``report.html`` of `validation.score`: one file, its images embedded as PNG data URIs.

Tables: a summary per component x region over all views (PSNR pooled: the PSNR of the mean
MSE; SSIM the mean; the largest linear max-abs error), then every view x component x region.
Images for the first views kept: truth, prediction and the error heat map of every component
given (|display(truth) - display(prediction)|, max over channels, black 0 to yellow
`ERR_SCALE`, the matrix report's scale), and the regions of the truth's mask. The
definitions (`validation.metrics`), the pictures (`validation.outputs.gallery`), the number
formats and the templates' environment are the matrix report's.
"""

from __future__ import annotations

import base64
import math

import numpy as np

from core.imageio import to_png_bytes
from validation.metrics import pooled_psnr
from validation.outputs.gallery import ERR_SCALE, error_map, heat, preview, to_u8
from validation.outputs.tables import fmt, fmt_db

TEMPLATE = "score.html.j2"


def fmt_gain(x: float) -> str:
    """A gain in dB, signed, to 0.01 (a rounded zero shows as +0.00)."""
    if math.isnan(x) or math.isinf(x):
        return fmt_db(x)
    return f"{x:+.2f}".replace("-0.00", "+0.00")


def _uri(u8: np.ndarray) -> str:
    return "data:image/png;base64," + base64.b64encode(to_png_bytes(u8)).decode("ascii")


def preview_uri(img: np.ndarray, component: str) -> str:
    """A linear component (h, w, 3) or shadow (h, w) as it is compared (display values)."""
    return _uri(preview(img, component))


def heat_uri(err: np.ndarray) -> str:
    """An (h, w) display-value error on the inferno map, 0 black, ``ERR_SCALE`` yellow."""
    return _uri(heat(err, ERR_SCALE))


def mask_uri(mask: np.ndarray) -> str:
    """Object ids (h, w) as colours: 0 black, 1 sphere orange, 2 plane grey, others hues."""
    from matplotlib import colormaps

    ids = np.rint(mask).astype(np.int64)
    rgb = np.zeros((*ids.shape, 3))
    rgb[ids == 1] = (0.95, 0.6, 0.1)
    rgb[ids == 2] = (0.6, 0.6, 0.6)
    for i in np.unique(ids[ids > 2]):
        rgb[ids == i] = colormaps["tab10"](int(i) % 10)[:3]
    return _uri(to_u8(rgb))


def _err(x: float) -> str:
    return "-" if math.isnan(x) else f"{x:.2e}"


def summary(rows: list[dict]) -> list[dict]:
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["component"], r["region"]), []).append(r)
    out = []
    for (c, reg), rs in groups.items():
        ss = [r["ssim"] for r in rs if not math.isnan(r["ssim"])]
        errs = [r["max_abs_err"] for r in rs if not math.isnan(r["max_abs_err"])]
        out.append({"component": c, "region": reg, "views": len(rs),
                    "psnr": fmt_db(pooled_psnr([r["mse"] for r in rs])),
                    "psnr_min": fmt_db(min((r["psnr"] for r in rs if not math.isnan(r["psnr"])),
                                                default=math.nan)),
                    "ssim": fmt(sum(ss) / len(ss) if ss else math.nan),
                    "max_abs_err": _err(max(errs) if errs else math.nan),
                    "nonfinite": sum(r["nonfinite"] for r in rs)})
    return out


def _rows(rows: list[dict]) -> list[dict]:
    return [{**r, "psnr": fmt_db(r["psnr"]), "ssim": fmt(r["ssim"]),
             "max_abs_err": _err(r["max_abs_err"]), "mse": f"{r['mse']:.3g}"} for r in rows]


def _images(kept: list[dict]) -> list[dict]:
    views = []
    for k in kept:
        comps = [{"name": c, "truth": preview_uri(k["truth"][c], c),
                  "pred": preview_uri(k["pred"][c], c),
                  "err": heat_uri(error_map(k["truth"][c], k["pred"][c], c))}
                 for c in k["pred"]]
        views.append({"view": k["view"], "mask": mask_uri(k["mask"]), "components": comps})
    return views


def report_html(rows: list[dict], kept: list[dict], *, truth: str, pred: str) -> str:
    """The page. ``rows``: `validation.score.score_trees` rows; ``kept``: its kept frames."""
    from validation.outputs.report import env

    return env().get_template(TEMPLATE).render(
        truth=truth, pred=pred, n_views=len({r["view"] for r in rows}), summary=summary(rows),
        rows=_rows(rows), views=_images(kept), err_scale=ERR_SCALE)


# -- the benchmark form ------------------------------------------------------------------------
BENCH_TEMPLATE = "score_benchmark.html.j2"


def benchmark_summary(rows: list[dict]) -> list[dict]:
    """Per component x region x alignment over every scored condition and view: ``psnr``
    pooled (the PSNR of the mean MSE), ``psnr_min`` the lowest view's, ``ssim`` the mean,
    ``gain_db`` the pooled PSNR minus ``none``'s, ``n`` the images pooled."""
    groups: dict[tuple[str, str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["component"], r["region"], r["align"]), []).append(r)
    out, base = [], {}
    for (c, reg, a), rs in groups.items():
        p = pooled_psnr([r["mse"] for r in rs])
        ss = [r["ssim"] for r in rs if not math.isnan(r["ssim"])]
        if a == "none":
            base[(c, reg)] = p
        gain = 0.0 if p == base[(c, reg)] else p - base[(c, reg)]
        out.append({"component": c, "region": reg, "align": a, "n": len(rs), "psnr": p,
                    "psnr_min": min((r["psnr"] for r in rs if not math.isnan(r["psnr"])),
                                    default=math.nan),
                    "ssim": sum(ss) / len(ss) if ss else math.nan, "gain_db": gain})
    return out


def _side_by_side(summary: list[dict], aligns: list[str]) -> list[dict]:
    """One row per component x region, a cell per alignment: PSNR, gain, SSIM."""
    table: dict[tuple[str, str], dict] = {}
    for s in summary:
        row = table.setdefault((s["component"], s["region"]),
                               {"component": s["component"], "region": s["region"], "n": s["n"],
                                "cells": {}})
        row["cells"][s["align"]] = {"psnr": fmt_db(s["psnr"]), "ssim": fmt(s["ssim"]),
                                    "gain": "" if s["align"] == "none" else fmt_gain(s["gain_db"])}
    return [{**r, "cells": [r["cells"].get(a, {"psnr": "-", "ssim": "-", "gain": ""})
                            for a in aligns]} for r in table.values()]


def _per_condition(rows: list[dict], aligns: list[str]) -> list[dict]:
    """The composite over the foreground, per condition and alignment (pooled over views)."""
    comp = "composite" if any(r["component"] == "composite" for r in rows) else rows[0]["component"]
    by: dict[str, dict[str, list[float]]] = {}
    for r in rows:
        if r["component"] == comp and r["region"] == "fg":
            by.setdefault(r["condition"], {}).setdefault(r["align"], []).append(r["mse"])
    out = []
    for cond, per in by.items():
        none = pooled_psnr(per["none"])
        cells = []
        for a in aligns:
            p = pooled_psnr(per.get(a, []))
            cells.append({"psnr": fmt_db(p), "gain": "" if a == "none" else
                          fmt_gain(0.0 if p == none else p - none)})
        out.append({"condition": cond, "views": len(per["none"]), "cells": cells})
    return [{"component": comp, "rows": out}]


def _bench_images(kept: list[dict], aligns: list[str]) -> list[dict]:
    out = []
    for k in kept:
        c = "composite" if "composite" in k["aligned"]["none"] else next(iter(k["aligned"]["none"]))
        t = k["truth"][c]
        cols = [{"align": a, "img": preview_uri(k["aligned"][a][c], c),
                 "err": heat_uri(error_map(t, k["aligned"][a][c], c))} for a in aligns]
        out.append({"condition": k["condition"], "view": k["view"], "component": c,
                    "truth": preview_uri(t, c), "mask": mask_uri(k["mask"]), "cols": cols})
    return out


def benchmark_html(res: dict, summary: list[dict], meta: dict) -> str:
    """The benchmark form's page: raw and aligned side by side, with the gain."""
    from validation.outputs.report import env

    aligns = meta["alignments"]
    rows = [{**r, "psnr": fmt_db(r["psnr"]), "ssim": fmt(r["ssim"]),
             "gain_db": fmt_gain(r["gain_db"])} for r in res["rows"]]
    return env().get_template(BENCH_TEMPLATE).render(
        meta=meta, aligns=aligns, table=_side_by_side(summary, aligns),
        per_condition=_per_condition(res["rows"], aligns), views=_bench_images(res["kept"], aligns),
        rows=rows, err_scale=ERR_SCALE)
