"""Aggregates of the long-format rows: what the report's tables and charts show.

PSNR over several images is pooled (the PSNR of their mean MSE, so a perfect image counts
as zero error instead of infinity); SSIM is the mean; seconds the median per image.
"""

from __future__ import annotations

import math
import statistics
from collections import defaultdict
from typing import Any

from validation.metrics import pooled_psnr


def group(rows: list[dict[str, Any]], keys: tuple[str, ...]) -> dict[tuple, list[dict]]:
    out: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        out[tuple(r[k] for k in keys)].append(r)
    return dict(out)


def aggregate(rows: list[dict[str, Any]], keys: tuple[str, ...]) -> dict[tuple, dict]:
    """{key tuple: {"psnr", "psnr_min", "ssim", "ssim_min", "max_abs_err", "seconds",
    "nonfinite", "out_of_domain", "n"}} over rows grouped by ``keys``."""
    agg = {}
    for k, rs in group(rows, keys).items():
        ps = [r["psnr"] for r in rs if not math.isnan(r["psnr"])]
        ss = [r["ssim"] for r in rs if not math.isnan(r["ssim"])]
        errs = [r["max_abs_err"] for r in rs if not math.isnan(r["max_abs_err"])]
        agg[k] = {
            "psnr": pooled_psnr([r["mse"] for r in rs]),
            "psnr_min": min(ps) if ps else math.nan,
            "ssim": sum(ss) / len(ss) if ss else math.nan,
            "ssim_min": min(ss) if ss else math.nan,
            "max_abs_err": max(errs) if errs else math.nan,
            "seconds": statistics.median(r["seconds"] for r in rs),
            "nonfinite": sum(int(r["nonfinite"]) for r in rs),
            "out_of_domain": sum(bool(r["out_of_domain"]) for r in rs),
            "n": len(rs),
        }
    return agg


def per_image_seconds(rows: list[dict[str, Any]]) -> dict[tuple[str, str, str], float]:
    """Median relight seconds per image for each (method, geometry, prior)."""
    out = {}
    for key, rs in group(rows, ("method", "geometry", "prior")).items():
        per_image = {(r["light"], r["colour"], r["view"]): r["seconds"] for r in rs}
        out[key] = statistics.median(per_image.values())
    return out


def fmt_db(x: float) -> str:
    if math.isnan(x):
        return "-"
    return "inf" if math.isinf(x) else f"{x:.1f}"


def fmt(x: float, nd: int = 4) -> str:
    return "-" if math.isnan(x) else f"{x:.{nd}f}"
