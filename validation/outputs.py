"""``metrics.csv`` (long format), ``metrics.json`` (the same plus config, versions, machine,
stages, sweeps, the training curve) and ``report.html``, all written atomically."""

from __future__ import annotations

import csv
import io
import os
import platform
from importlib import metadata
from pathlib import Path
from typing import Any

from core.atomic import atomic_write_text
from validation.config import MatrixConfig
from validation.store import dumps

CSV_COLUMNS = ("light", "colour", "view", "method", "geometry", "component", "region", "psnr",
               "ssim", "seconds", "max_abs_err", "mse", "nonfinite", "out_of_domain",
               "reference_seconds", "geometry_seconds")
PACKAGES = ("mitsuba", "drjit", "torch", "numpy", "scikit-image", "numba", "matplotlib")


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
    import sys

    from core.mitsuba_env import cuda_available

    mi = sys.modules.get("mitsuba")
    variant = mi.variant() if mi is not None and hasattr(mi, "variant") else None
    return {"platform": platform.platform(), "processor": platform.processor(),
            "cpus": os.cpu_count(), "gpu": cuda_available(),
            "mitsuba_variant": variant or "not loaded"}


def write_outputs(results: dict[str, Any], cfg: MatrixConfig, out: Path,
                  progress: bool = True) -> None:
    from validation.report import write_report

    rows = all_rows(results)
    atomic_write_text(out / "metrics.csv", csv_text(rows))
    if results.get("sweeps"):
        cols = tuple(dict.fromkeys(k for r in results["sweeps"]["rows"] for k in r))
        atomic_write_text(out / "sweeps.csv", csv_text(results["sweeps"]["rows"], cols))
    doc = {"rows": rows, "config": results["config"], "config_source":
           results["config_source"], "run_key": results["run_key"],
           "scene": results["scene"], "versions": versions(), "machine": machine(),
           "stages": results["stages"], "speed": results["speed"],
           "training": results["training"], "sweeps": results["sweeps"],
           "cells": [{k: v for k, v in d.items() if k != "rows"} for d in results["cells"]]}
    atomic_write_text(out / "metrics.json", dumps(doc))
    write_report(results, cfg, out)
