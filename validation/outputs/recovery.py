"""The report's view of the scene fit (`validation.recovery`): the recovery table, the
relit PSNR of the recovered scene beside the scene file's, and what each row was given.

`given(geometry, prior)` is the "given" column of the headline tables: a control (the true
shapes or Mitsuba's depth), the capture plus some of the scene file, or the capture only
(``recovered:<source>``). `recovery_context(results, agg)` is the template's ``recovery``:
None when the run fitted nothing.
"""

from __future__ import annotations

import math
from typing import Any

from validation.config import RECOVERED, fitted_source
from validation.outputs.summary import fmt_db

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
