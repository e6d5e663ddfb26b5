#!/usr/bin/env python3
"""The matrix's cost model, from a finished run: seconds per stage per cell, and what a bigger
matrix would take.

    python benchmarks/matrix.py out/full [--cells 256] [--workers 1 2 8 64] [--markdown OUT]

Reads ``DIR/metrics.json`` (cells, their stage times and start/end, the per-view geometry
times) and prints, per stage, the mean wall seconds and CPU seconds (this process, all
threads) a cell, the rest of a cell's start-to-end (``other``: its view's geometry where it
built it, report images, saving), then extrapolates: total = fixed + cells x a cell's
start-to-end, on N workers the cells divided by N (the fixed part -- dataset, NeRF training,
Mitsuba's speed series, the sweeps, the outputs -- stays serial). With one worker it gives
back the run's own total. The CPU seconds are the better guide on a shared machine: wall time
there counts other people's work too. ``--markdown OUT`` also writes the tables as a results
page (`benchmarks.results_page`; its machine and load are the run's, from ``metrics.json``,
beside the stamp of the page's own writing).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path


def _mean(xs: list[float]) -> float:
    return statistics.fmean(xs) if xs else 0.0


def cost_model(doc: dict) -> dict[str, dict[str, float]]:
    """{stage: {"wall": s, "cpu": s, "per": "cell" | "run"}}: the mean over the cells of each
    stage (means, not medians: a stage done once for several cells, as prior ``none``'s
    shadow rays for a view's colours under one light, counts its share, and the means times
    the cell count give the run's totals), then ``other``: the rest of a cell from its start
    to its end (its view's geometry where it built it, loading it, report images, saving),
    and the fixed part of the run."""
    cells = doc["cells"]
    st = [c.get("stages", {}) for c in cells]

    def stage(wall, cpu):
        return {"wall": _mean([wall(s) for s in st]),
                "cpu": _mean([s.get("cpu_s", {}).get(cpu, 0.0) for s in st]), "per": "cell"}

    out: dict[str, dict] = {
        "truth render": stage(lambda s: s.get("reference_s", 0.0), "reference"),
        "relight (all cases)": stage(lambda s: sum(s.get("relight_s", {}).values()),
                                     "relight"),
        "metrics (all cases)": stage(lambda s: s.get("metrics_s", 0.0), "metrics"),
        "shadow rays (prior none)": stage(lambda s: s.get("visibility_s", 0.0), "visibility"),
    }
    spans = [c["process"]["end"] - c["process"]["start"] for c in cells if "process" in c]
    measured = sum(v["wall"] for v in out.values())
    out["other (view geometry, images, saving)"] = {
        "wall": max(_mean(spans) - measured, 0.0) if spans else 0.0, "cpu": float("nan"),
        "per": "cell"}
    n_cases = statistics.median([len(s.get("relight_s", {})) for s in st]) if st else 0
    geo: dict[str, list[float]] = {}
    seen = set()
    for r in doc["rows"]:
        k = (r["view"], r["geometry"])
        if r["geometry"] != "analytic" and k not in seen:
            seen.add(k)
            geo.setdefault(r["geometry"], []).append(r["geometry_seconds"])
    for g, v in geo.items():  # inside "other": shown, not counted again
        out[f"  of which geometry: {g}, a view"] = {"wall": _mean(v), "cpu": float("nan"),
                                                   "per": "view"}
    stages = doc.get("stages", {})
    fixed = sum(stages.get(k, 0.0) for k in ("reference_setup_s", "nerf_cache_s", "speed_s",
                                             "nerf_budgets_s", "sweeps_s", "outputs_s"))
    out["fixed (setup, NeRFs, speed series, sweeps, outputs)"] = {
        "wall": fixed, "cpu": float("nan"), "per": "run"}
    out["_cases_per_cell"] = {"wall": n_cases, "cpu": n_cases, "per": "-"}
    return out


def cpu_per_cell(model: dict) -> float:
    """CPU seconds of one cell's measured work (truth, relight, metrics, shadow rays)."""
    return sum(v["cpu"] for v in model.values() if v["per"] == "cell" and v["cpu"] == v["cpu"])


def estimate(model: dict, cells: int, workers: int, fixed: bool = True) -> float:
    """Seconds: the fixed part plus ``cells`` x a cell's start-to-end over ``workers``."""
    per_cell = sum(v["wall"] for v in model.values() if v["per"] == "cell")
    f = sum(v["wall"] for v in model.values() if v["per"] == "run") if fixed else 0.0
    return f + cells * per_cell / workers


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="a finished run's output folder")
    p.add_argument("--cells", type=int, default=256)
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2, 8, 64])
    p.add_argument("--markdown", metavar="OUT", help="also write the results page OUT")
    argv = sys.argv[1:] if argv is None else list(argv)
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
    print(f"\nmeasured: matrix {doc.get('stages', {}).get('matrix_s', 0.0) / 60:.1f} min, "
          f"run {doc.get('stages', {}).get('total_s', 0.0) / 60:.1f} min")
    print(f"extrapolated: {a.cells} cells (fixed part included once)")
    for n in a.workers:
        t = estimate(model, a.cells, n)
        print(f"  {n:4d} workers: {t / 60:8.1f} min")
    c = cpu_per_cell(model)
    print(f"per-cell work in CPU seconds: {c:.2f} (wall on an idle machine lies between this "
          f"over the cores and this)")
    print("10,000 cells, the per-cell work only (each view's geometry inside it), wall as "
          "measured:")
    for n in a.workers:
        print(f"  {n:4d} workers: {estimate(model, 10_000, n, False) / 3600:8.2f} h")
    if a.markdown:
        write_page(a, argv, doc, model)
    return 0


def write_page(a, argv: list[str], doc: dict, model: dict) -> None:
    """The cost model as a results page at ``a.markdown``."""
    from benchmarks import results_page

    stamp = results_page.start("benchmarks.matrix", argv)
    cfg, st = doc.get("config", {}), doc.get("stages", {})
    m = doc.get("machine", {})
    fmt = lambda x: "-" if x != x else f"{x:.2f}"  # noqa: E731 (NaN: not measured)
    stages = [[k.strip(), v["per"], fmt(v["wall"]), fmt(v["cpu"])]
              for k, v in model.items() if not k.startswith("_")]
    runs = [[f"{a.cells} cells", n, f"{estimate(model, a.cells, n) / 60:.1f} min",
             f"{estimate(model, 10_000, n, False) / 3600:.2f} h"] for n in a.workers]
    body = "\n\n".join([
        f"The run `{a.run}`: {len(doc['cells'])} cells, "
        f"{model['_cases_per_cell']['wall']:g} cases a cell, {cfg.get('resolution')} px, "
        f"k = {cfg.get('supersample')}; its machine {m.get('cpus')} CPUs, GPU "
        f"{'present' if m.get('gpu') else 'none'}, load average at its end "
        f"{m.get('load_average')}. Measured: the matrix {st.get('matrix_s', 0.0) / 60:.1f} min, "
        f"the run {st.get('total_s', 0.0) / 60:.1f} min. One run: its seconds follow the "
        "machine's load (CPU seconds less so).",
        "Mean seconds per stage over the cells (`per` cell, a `view`'s geometry, or once a "
        "`run`); `other` is the rest of a cell's start-to-end (its view's geometry where it "
        "built it, images, saving), and the geometry rows lie inside it.",
        results_page.md_table(["stage", "per", "wall s", "CPU s"], stages),
        f"Extrapolated (the fixed part once, the cells divided over the workers); per-cell work "
        f"{cpu_per_cell(model):.2f} CPU seconds:",
        results_page.md_table(["matrix", "workers", "wall", "10,000 cells (cell work only)"],
                              runs)])
    path = results_page.write_page(a.markdown, "The matrix's cost", stamp, body)
    print(f"wrote {path}")


if __name__ == "__main__":
    sys.exit(main())
