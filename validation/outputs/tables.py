"""``metrics.csv`` (long format, `MATRIX_COLUMNS`), ``sweeps.csv`` and ``metrics.json`` (the
rows plus config, versions, machine, stages, views and their angles to the training views,
geometry errors, the speed series, sweeps and the NeRFs' training), written atomically."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

from core.atomic import atomic_write_text
from validation.evaluate import MATRIX_COLUMNS
from validation.outputs.provenance import machine, versions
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
