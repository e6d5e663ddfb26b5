"""What a run's tables hold and where its numbers came from.

``metrics.csv`` (long format, `MATRIX_COLUMNS`), ``sweeps.csv`` and ``metrics.json`` (the
rows plus config, versions, machine, stages, views and their angles to the training views,
geometry errors, the speed series, sweeps and the NeRFs' training), written atomically.

The aggregates of the long-format rows, what the report's tables and charts show: PSNR over
several images is pooled (the PSNR of their mean MSE, so a perfect image counts as zero
error instead of infinity); SSIM is the mean; seconds the median per image. The provenance:
package versions and the machine.

The report's tables built here beside them: per object (`by_object`: for each variant the
composite PSNR per object region, pooled over the cells that see the object, with the lowest
cell beside it, then the failure regions ``contact`` and ``hole``; empty for one sphere on the
plane), the variants left out (`skipped`), the scene recovered from each NeRF
(`recovery_context`: the recovery table and the relit PSNR of the recovered scene beside the
scene file's; None when the run fitted nothing) and the "given" column of the headline
tables (`given`: a control, the capture plus some of the scene file, or the capture only).
"""

from __future__ import annotations

import csv
import io
import math
import os
import platform
import statistics
import sys
from collections import defaultdict
from importlib import metadata
from pathlib import Path
from typing import Any

from core.atomic import atomic_write_text
from validation.config import RECOVERED, fitted_source
from validation.evaluate import MATRIX_COLUMNS
from validation.metrics import pooled_psnr
from validation.store import dumps

CSV_COLUMNS = MATRIX_COLUMNS


def all_rows(results: dict[str, Any]) -> list[dict[str, Any]]:
    return [r for doc in results["cells"] for r in doc["rows"]]


def csv_text(rows: list[dict[str, Any]], columns: tuple[str, ...] = CSV_COLUMNS) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(columns), extrasaction="ignore",
                       lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def write_tables(results: dict[str, Any], out: Path) -> None:
    rows = all_rows(results)
    atomic_write_text(out / "metrics.csv", csv_text(rows))
    if results.get("sweeps"):
        cols = tuple(dict.fromkeys(k for r in results["sweeps"]["rows"] for k in r))
        atomic_write_text(out / "sweeps.csv", csv_text(results["sweeps"]["rows"], cols))
    doc = {"rows": rows, **{k: v for k, v in results.items() if k != "cells"},
           "versions": versions(), "machine": machine(),
           "cells": [{k: v for k, v in d.items() if k != "rows"} for d in results["cells"]]}
    atomic_write_text(out / "metrics.json", dumps(doc))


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


PACKAGES = ("mitsuba", "drjit", "torch", "numpy", "scikit-image", "numba", "matplotlib",
            "dask", "distributed")


def versions() -> dict[str, str]:
    out = {}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = "not installed"
    out["python"] = platform.python_version()
    return out


def machine() -> dict[str, Any]:
    from core.mitsuba_env import cuda_available

    mi = sys.modules.get("mitsuba")
    variant = mi.variant() if mi is not None and hasattr(mi, "variant") else None
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {"platform": platform.platform(), "processor": platform.processor(),
            "cpus": os.cpu_count(), "gpu": cuda_available(),
            "mitsuba_variant": variant or "not loaded", "load_average": load}


def by_object(results: dict[str, Any], agg: dict, variants) -> dict[str, Any] | None:
    """{"objects": [{"id", "name", "kind"}], "rows": [{"method", "geometry", "prior",
    "cells": [text per object]}]} or None when the rows have no ``object_<id>`` region."""
    objs = [o for o in results.get("objects") or []
            if o["region"].startswith("object_") or o["id"] == ""]
    if not objs:
        return None
    rows = []
    for m, g, pr in variants:
        cells = []
        for o in objs:
            a = agg.get((m, g, pr, "composite", o["region"]))
            cells.append("-" if a is None else
                         f"{fmt_db(a['psnr'])} ({fmt_db(a['psnr_min'])}) / {fmt(a['ssim'])}")
        rows.append({"method": m, "geometry": g, "prior": pr, "cells": cells})
    return {"objects": objs, "rows": rows}


def skipped(results: dict[str, Any]) -> list[dict[str, str]]:
    """The variants the scene does not take, each with its reason (`validation.cases`)."""
    return list(results.get("skipped") or [])


LABELS = {"centre": "sphere centre (distance)", "radius": "sphere radius",
          "height": "plane height", "extent": "plane extent",
          "light": "training light position (distance)", "ambient_rel": "ambient (relative)",
          "specular_rel": "k_s (relative)", "shininess_rel": "N (relative)"}


def given(geometry: str, prior: str) -> str:
    """What a row's relight was given, in a few words."""
    src = fitted_source(geometry)
    if src is not None:
        return "capture only" if src == "nerf" else "capture + depth maps"
    if geometry == "analytic":
        return "control: the true shapes"
    if geometry == "oracle":
        return "control: Mitsuba's depth"
    if prior == "shapes":
        return "control: snapped onto the true shapes"
    cap = "capture + depth maps" if geometry == "nerf+depth" else "capture"
    what = "centre, materials" if prior == "centre" else "materials"
    return f"{cap} + scene file ({what})"


def _label(name: str) -> str:
    if name.startswith("albedo_"):
        _, obj, ch = name.split("_")
        return f"{obj} albedo, {ch}"
    return LABELS.get(name, name)


def _value(name: str, v: float) -> str:
    return f"{100 * v:.1f} %" if name.endswith("_rel") else f"{v:.4f}"


def _target(name: str, t: float | None) -> str:
    if t is None:
        return "-"
    return f"{100 * t:g} %" if name.endswith("_rel") else f"{t:g}"


def recovery_context(results: dict[str, Any], agg: dict) -> dict[str, Any] | None:
    """{"sources", "rows": [{"label", "target", "cells": [{"text", "bad"}]}], "time",
    "psnr": [...], "notes", "skipped", "refused", "intensity", "views"}; ``agg`` is the
    report's aggregate by (method, geometry, prior, component, region)."""
    rec = results.get("recovery") or {}
    if not rec:
        return None
    fitted = [b for b in rec.values() if b.get("errors")]
    names = list(dict.fromkeys(k for b in fitted for k in b["errors"]))
    rows = []
    for n in names:
        cells = []
        for b in fitted:
            e = b["errors"].get(n)
            cells.append({"text": "-", "bad": False} if e is None else
                         {"text": _value(n, e["value"]), "bad": e["met"] is False})
        t = next(b["errors"][n]["target"] for b in fitted if n in b["errors"])
        rows.append({"label": _label(n), "target": _target(n, t), "cells": cells})

    def p(g: str, pr: str) -> float:
        return agg.get(("exact", g, pr, "composite", "all"), {}).get("psnr", math.nan)

    psnr = []
    for b in fitted:
        src = b["source"]
        rg = RECOVERED + src
        psnr.append({"source": src, "geometry": rg,
                     "shapes": fmt_db(p(rg, "shapes")), "analytic": fmt_db(p("analytic",
                                                                            "shapes")),
                     "none": fmt_db(p(rg, "none")), "file_none": fmt_db(p(src, "none")),
                     "invalid": b.get("invalid_cells", 0)})
    time = [{"source": b["source"],
             "text": (f"{b['seconds']:.1f} s wall" +
                      (f" ({b['cpu_seconds']:.1f} s CPU)" if b.get("cpu_seconds") else "") +
                      (", cached" if b.get("cached") else ""))} for b in fitted]
    some = next((b for b in rec.values() if "intensity" in b), {})
    return {"sources": [b["source"] for b in fitted], "rows": rows, "psnr": psnr,
            "time": time, "files": [b["file"] for b in fitted],
            "notes": [(b["source"], n) for b in rec.values() for n in b.get("notes", [])],
            "skipped": [(b["source"], b["skipped"]) for b in rec.values() if b.get("skipped")],
            "refused": [(b["source"], b["error"]) for b in rec.values() if b.get("error")],
            "intensity": " ".join(f"{x:g}" for x in some.get("intensity", [])),
            "intensity_from": some.get("intensity_from", ""), "views": some.get("views")}
