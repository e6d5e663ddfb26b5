"""The report's per-object table and its list of variants left out of the matrix.

``by_object``: for each (method, geometry, prior), the composite PSNR per object region
(``object_<id>``, `validation.objects`), pooled over the cells that see the object (the
PSNR of the mean MSE), with the lowest cell beside it, then the same for the failure regions
(``contact``, ``hole``: `validation.failure_regions`); empty for one sphere on the plane.
"""

from __future__ import annotations

from typing import Any

from validation.outputs.summary import fmt, fmt_db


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
    """The variants the scene does not take, each with its reason (`validation.scope`)."""
    return list(results.get("skipped") or [])
