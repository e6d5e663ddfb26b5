#!/usr/bin/env python3
"""The matrix's cost model, from a finished run: seconds per stage per case, and what a bigger
matrix would take.

    python benchmarks/matrix.py out/full_subset [--cells 256 --views 8] [--workers 1 2 8 64]

Reads ``DIR/metrics.json`` (cells, their stage times, the per-view geometry times) and
prints, per stage, the median wall seconds and CPU seconds (this process, all threads)
per cell or per view, then extrapolates: total = fixed + views x geometry + cells x cell,
and on N workers the per-view and per-cell work divided by N (the fixed part -- dataset,
NeRF training, Mitsuba's speed series, the outputs -- stays serial). The CPU seconds are
the better guide on a shared machine: wall time there counts other people's work too.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path


def _median(xs: list[float]) -> float:
    return statistics.median(xs) if xs else 0.0


def cost_model(doc: dict) -> dict[str, dict[str, float]]:
    """{stage: {"wall": s, "cpu": s, "per": "cell" | "view" | "run"}}."""
    cells = doc["cells"]
    st = [c.get("stages", {}) for c in cells]
    out: dict[str, dict] = {}
    out["truth render"] = {"wall": _median([s.get("reference_s", 0.0) for s in st]),
                           "cpu": _median([s.get("cpu_s", {}).get("reference", 0.0)
                                           for s in st]), "per": "cell"}
    out["relight (all cases)"] = {"wall": _median([sum(s.get("relight_s", {}).values())
                                                   for s in st]),
                                  "cpu": _median([s.get("cpu_s", {}).get("relight", 0.0)
                                                  for s in st]), "per": "cell"}
    out["metrics (all cases)"] = {"wall": _median([s.get("metrics_s", 0.0) for s in st]),
                                  "cpu": _median([s.get("cpu_s", {}).get("metrics", 0.0)
                                                  for s in st]), "per": "cell"}
    out["shadow rays"] = {"wall": _median([s.get("visibility_s", 0.0) for s in st]),
                          "cpu": _median([s.get("cpu_s", {}).get("visibility", 0.0)
                                          for s in st]), "per": "cell"}
    n_cases = _median([len(s.get("relight_s", {})) for s in st])
    geo: dict[str, list[float]] = {}
    seen = set()
    for r in doc["rows"]:
        k = (r["view"], r["geometry"])
        if r["geometry"] != "analytic" and k not in seen:
            seen.add(k)
            geo.setdefault(r["geometry"], []).append(r["geometry_seconds"])
    for g, v in geo.items():
        out[f"geometry: {g}"] = {"wall": _median(v), "cpu": float("nan"), "per": "view"}
    stages = doc.get("stages", {})
    fixed = sum(stages.get(k, 0.0) for k in ("reference_setup_s", "nerf_cache_s", "speed_s",
                                             "nerf_budgets_s", "sweeps_s"))
    out["fixed (setup, NeRFs, speed series, sweeps)"] = {"wall": fixed, "cpu": float("nan"),
                                                          "per": "run"}
    out["_cases_per_cell"] = {"wall": n_cases, "cpu": n_cases, "per": "-"}
    return out


def cpu_per_cell(model: dict) -> float:
    """CPU seconds of one cell's work (truth, relight, metrics, shadow rays)."""
    return sum(v["cpu"] for v in model.values() if v["per"] == "cell")


def estimate(model: dict, cells: int, views: int, workers: int, fixed: bool = True) -> float:
    per_cell = sum(v["wall"] for k, v in model.items() if v["per"] == "cell")
    per_view = sum(v["wall"] for k, v in model.items() if v["per"] == "view")
    f = sum(v["wall"] for k, v in model.items() if v["per"] == "run") if fixed else 0.0
    return f + (cells * per_cell + views * per_view) / workers


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="a finished run's output folder")
    p.add_argument("--cells", type=int, default=256)
    p.add_argument("--views", type=int, default=8)
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2, 8, 64])
    a = p.parse_args(argv)
    try:
        doc = json.loads((a.run / "metrics.json").read_text())
    except (OSError, ValueError) as e:
        print(f"matrix.py: run: cannot read {a.run / 'metrics.json'}: {e}", file=sys.stderr)
        return 2
    model = cost_model(doc)
    load = doc.get("machine", {}).get("load_average")
    print(f"run {a.run}: {len(doc['cells'])} cells, {model['_cases_per_cell']['wall']:g} "
          f"cases a cell, {doc['config']['resolution']}px, k = {doc['config']['supersample']}, "
          f"load average at the end {load}")
    print(f"{'stage':44s} {'per':>5s} {'wall s':>9s} {'cpu s':>9s}")
    for k, v in model.items():
        if not k.startswith("_"):
            print(f"{k:44s} {v['per']:>5s} {v['wall']:9.2f} {v['cpu']:9.2f}")
    print(f"\nextrapolated: {a.cells} cells over {a.views} views (fixed part included once)")
    for n in a.workers:
        t = estimate(model, a.cells, a.views, n)
        print(f"  {n:4d} workers: {t / 60:8.1f} min")
    c = cpu_per_cell(model)
    print(f"per-cell work in CPU seconds: {c:.2f} (wall on an idle machine lies between this "
          f"over the cores and this)")
    print("10,000 cells (100 views), the per-cell and per-view work only, wall as measured:")
    for n in a.workers:
        print(f"  {n:4d} workers: {estimate(model, 10_000, 100, n, False) / 3600:8.2f} h")
    return 0


if __name__ == "__main__":
    sys.exit(main())
