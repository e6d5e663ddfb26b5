"""The quick matrix's headline table, generated from a run's ``metrics.csv``: into README.md
between the markers, and (``--page``) the matrix's results page.

    python -m scripts.readme_table --metrics out/quick/metrics.csv --readme README.md
    python -m scripts.readme_table --metrics out/quick/metrics.csv --page docs/results/matrix.md

The headline: per method x geometry (rows) x prior (columns), the composite over all pixels,
``pooled / worst``: PSNR of the mean MSE over the run's cells (lights x colours x views; how
the report's summary pools, `validation.outputs.tables`) and the worst cell's PSNR, in dB.
``--readme`` rewrites only what lies between ``<!-- headline:begin -->`` and
``<!-- headline:end -->`` (the rest of the file is kept byte for byte); ``--page`` writes a
stamped page (`benchmarks.results_page`) with the headline, the composite by region, every
component, the relight time per image and, from ``metrics.json`` beside the CSV when it is
there, the run's NeRFs and stage times. Both are written atomically (`core.atomic`: the README keeps
its file mode). A missing file, column or marker exits 2 with one line naming it.
"""

from __future__ import annotations

import csv
import json
import math
import shlex
import statistics
import sys
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

from core.atomic import atomic_write_text
from core.cli import ArgumentParser, UserError, run

PROG = "readme_table"
BEGIN, END = "<!-- headline:begin -->", "<!-- headline:end -->"
REQUIRED = ("light", "colour", "view", "method", "geometry", "prior", "component", "region",
            "psnr", "mse")
METHODS = ("exact", "approx", "stylized")
GEOMETRIES = ("analytic", "oracle", "nerf", "nerf+depth")
PRIORS = ("shapes", "centre", "none")
COMPONENTS = ("ambient", "diffuse", "specular", "shadow", "composite")


def parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    p.add_argument("--metrics", required=True, help="a run's metrics.csv")
    p.add_argument("--readme", help="rewrite the headline block of this file (README.md)")
    p.add_argument("--page", help="write the matrix's results page here "
                                  "(docs/results/matrix.md)")
    return p


def _float(x: str) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def read_rows(path: Path) -> list[dict]:
    """The rows of ``metrics.csv``, ``psnr``, ``mse`` and ``seconds`` as floats."""
    if not path.is_file():
        raise UserError(f"--metrics: {path} not found (run `make report` first)")
    with path.open(newline="") as f:
        reader = csv.DictReader(f)
        missing = [c for c in REQUIRED if c not in (reader.fieldnames or ())]
        if missing:
            raise UserError(f"--metrics: {path} has no column {', '.join(missing)}")
        rows = list(reader)
    if not rows:
        raise UserError(f"--metrics: {path} has no rows")
    for r in rows:
        for k in ("psnr", "mse", "ssim", "seconds"):
            if k in r:
                r[k] = _float(r[k])
    return rows


def pooled_psnr(mses: Sequence[float]) -> float:
    """PSNR of the mean MSE (data range 1), NaNs ignored: `validation.metrics.pooled_psnr`
    (restated, so this script imports nothing of the pipeline)."""
    vals = [m for m in mses if not math.isnan(m)]
    if not vals:
        return math.nan
    m = sum(vals) / len(vals)
    return math.inf if m == 0.0 else 10.0 * math.log10(1.0 / m)


def db(x: float) -> str:
    return "-" if math.isnan(x) else ("inf" if math.isinf(x) else f"{x:.1f}")


def _rank(value: str, order: Sequence[str]) -> tuple:
    if value in order:
        return (0, order.index(value), "")
    if value.startswith("recovered:"):
        return (1, *_rank(value.split(":", 1)[1], order)[1:])
    return (2, 0, value)


def cases(rows: list[dict], component: str, region: str) -> dict[tuple, dict]:
    """{(scene, method, geometry, prior): {"pooled", "worst", "cells", "seconds"}} over the
    rows of one component and region."""
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        if r["component"] == component and r["region"] == region:
            groups[(r.get("scene", ""), r["method"], r["geometry"], r["prior"])].append(r)
    out = {}
    for k, rs in groups.items():
        ps = [r["psnr"] for r in rs if not math.isnan(r["psnr"])]
        secs = [r["seconds"] for r in rs if not math.isnan(r.get("seconds", math.nan))]
        out[k] = {"pooled": pooled_psnr([r["mse"] for r in rs]),
                  "worst": min(ps) if ps else math.nan, "cells": len(rs),
                  "seconds": statistics.median(secs) if secs else math.nan}
    return out


def _order(keys) -> list[tuple]:
    """(scene, method, geometry[, prior]) keys: scenes, then methods, geometries and priors in
    the order the README explains them, anything else after."""
    orders = (METHODS, GEOMETRIES, PRIORS)
    return sorted(keys, key=lambda k: (k[0], *(_rank(x, o) for x, o in zip(k[1:], orders,
                                                                            strict=False))))


def headline(rows: list[dict]) -> str:
    """The pivot: one line per (scene,) method and geometry, one column per prior."""
    agg = cases(rows, "composite", "all")
    if not agg:
        raise UserError("--metrics: no composite rows for region all")
    priors = sorted({k[3] for k in agg}, key=lambda p: _rank(p, PRIORS))
    scenes = sorted({k[0] for k in agg} - {""})
    lines = []
    for key in _order({k[:3] for k in agg}):
        cells = []
        for p in priors:
            a = agg.get((*key, p))
            cells.append(f"{db(a['pooled'])} / {db(a['worst'])}" if a else "")
        lead = ([key[0]] if scenes else []) + [f"`{key[1]}`", key[2]]
        lines.append(lead + cells)
    head = (["scene"] if scenes else []) + ["method", "geometry"] + [f"`{p}`" for p in priors]
    return _table(head, lines)


def _table(header: Sequence[str], rows: list[Sequence[object]]) -> str:
    def line(cells):
        return "| " + " | ".join(str(c) for c in cells) + " |"

    return "\n".join([line(header), "|" + "---|" * len(header), *(line(r) for r in rows)])


def n_cells(rows: list[dict]) -> tuple[int, int, int, int]:
    """(cells, lights, colours, views) of the run."""
    cells = {(r.get("scene", ""), r["light"], r["colour"], r["view"]) for r in rows}
    return (len(cells), len({r["light"] for r in rows}), len({r["colour"] for r in rows}),
            len({r["view"] for r in rows}))


def run_doc(metrics: Path) -> dict:
    """``metrics.json`` beside the CSV, or {} (the page then leaves out what it holds)."""
    try:
        return json.loads((metrics.parent / "metrics.json").read_text())
    except (OSError, ValueError):
        return {}


def run_command(metrics: Path, doc: dict) -> str:
    """The matrix command that wrote ``metrics`` (from the config file the run recorded)."""
    src = str(doc.get("config_source") or "")
    stem = Path(src).stem
    if src and Path(src).parent.name == "presets":
        how = ["--preset", stem]
    elif src:
        how = ["--config", src]
    else:
        how = ["..."]
    return shlex.join(["python", "-m", "validation", *how, "--out", str(metrics.parent)])


def block(rows: list[dict], metrics: Path, command: str) -> str:
    """What goes between the markers."""
    cells, lights, colours, views = n_cells(rows)
    doc = run_doc(metrics)
    from benchmarks.results_page import git_commit

    return (f"Composite over all pixels, PSNR in dB, `pooled / worst` over the {cells} cells "
            f"({lights} lights x {colours} colours x {views} views): pooled is the PSNR of the "
            f"cells' mean MSE, worst the lowest cell. Written by `{command}` (at commit "
            f"`{git_commit()}`) from the run `{run_command(metrics, doc)}`; more in "
            f"[docs/results/matrix.md](docs/results/matrix.md).\n\n{headline(rows)}")


def replace_block(text: str, new: str, path: Path) -> str:
    """``text`` with what lies between the markers replaced by ``new``; the rest kept."""
    for marker in (BEGIN, END):
        n = text.count(marker)
        if n != 1:
            raise UserError(f"--readme: {path}: marker {marker} "
                            f"{'missing' if n == 0 else f'found {n} times'}; the headline goes "
                            f"between one {BEGIN} and one {END}")
    i, j = text.find(BEGIN), text.find(END)
    if j < i:
        raise UserError(f"--readme: {path}: marker {END} comes before {BEGIN}")
    return text[:i + len(BEGIN)] + "\n" + new.strip() + "\n" + text[j:]


def page_body(rows: list[dict], metrics: Path) -> str:
    doc = run_doc(metrics)
    cells, lights, colours, views = n_cells(rows)
    cfg = doc.get("config", {})
    parts = [f"The run: `{run_command(metrics, doc)}` ({cells} cells: {lights} lights x "
             f"{colours} colours x {views} views"
             + (f", {cfg['resolution']} px, k = {cfg['supersample']}" if cfg else "") + ")."]
    if doc.get("machine"):
        m = doc["machine"]
        parts[-1] += (f" Its machine: {m.get('cpus')} CPUs, GPU "
                      f"{'present' if m.get('gpu') else 'none'}, Mitsuba "
                      f"`{m.get('mitsuba_variant')}`, load average at its end "
                      f"{m.get('load_average')}.")
    parts += ["## Headline",
              "Composite, all pixels, `pooled / worst` over the cells (dB): pooled is the PSNR "
              "of the cells' mean MSE, worst the lowest cell's PSNR. The README's table is "
              "this one.", headline(rows)]
    keys = _order(cases(rows, "composite", "all"))
    regions = sorted({r["region"] for r in rows}, key=lambda g: _rank(g, ("all", "sphere",
                                                                          "plane")))
    by_region = {g: cases(rows, "composite", g) for g in regions}

    def lead(k: tuple) -> list[str]:
        return ([k[0]] if k[0] else []) + [f"`{k[1]}`", k[2], f"`{k[3]}`"]

    def pair(a: dict | None) -> str:
        return f"{db(a['pooled'])} / {db(a['worst'])}" if a else ""

    head = (["scene"] if keys and keys[0][0] else []) + ["method", "geometry", "prior"]
    parts += ["## Composite by region", "`pooled / worst` (dB) over the cells.",
              _table(head + regions,
                     [lead(k) + [pair(by_region[g].get(k)) for g in regions] for k in keys])]
    comps = [c for c in COMPONENTS if any(r["component"] == c for r in rows)]
    by_comp = {c: cases(rows, c, "all") for c in comps}
    secs = cases(rows, "composite", "all")
    parts += ["## Every component, and the relight time",
              "Pooled PSNR (dB) over the cells, all pixels (`shadow` compared as it is, the "
              "rest on display values); ms / image: the median relight call per image.",
              _table(head + comps + ["ms / image"], [lead(k) + [
                  db(by_comp[c].get(k, {}).get("pooled", math.nan)) for c in comps]
                  + [f"{1e3 * secs[k]['seconds']:.1f}"] for k in keys])]
    training = doc.get("training") or []
    if training:
        trows = []
        for t in training:
            s = t.get("stats", {})
            given = ", ".join(k for k, v in (s.get("inputs") or {}).items() if v)
            trows.append([f"`{t.get('source')}`", given, s.get("train_views", "-"),
                          f"{s.get('steps', '-')} of {s.get('steps_planned', '-')}",
                          "yes" if s.get("budget_hit") else "no",
                          f"{s.get('wall_seconds', math.nan):.0f}",
                          f"{s.get('psnr', math.nan):.2f}"])
        parts += ["## The NeRFs", "One training each (a fixed step count, so the weights are "
                  "reproducible; the seconds are this run's, trained side by side).",
                  _table(["source", "trained on", "views", "steps", "cap hit", "wall s",
                          "held-out PSNR (dB)"], trows)]
    stages = doc.get("stages") or {}
    if stages:
        names = [("total_s", "the whole run"), ("nerf_cache_s", "NeRFs and their fits "
                 "(built or from the cache)"), ("matrix_s", "the matrix"),
                 ("speed_s", "Mitsuba's spp series"), ("sweeps_s", "the sweeps")]
        parts += ["## Where the run's time went", "Wall seconds of one run (one run is not a "
                  "timing figure: see the stamp's load).",
                  _table(["stage", "seconds"], [[n, f"{stages[k]:.1f}"] for k, n in names
                                                if k in stages])]
    return "\n\n".join(parts)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    args = parser().parse_args(argv)
    if not (args.readme or args.page):
        raise UserError("give --readme FILE, --page FILE or both")
    from benchmarks import results_page

    stamp = results_page.start("scripts.readme_table", argv)
    metrics = Path(args.metrics)
    rows = read_rows(metrics)
    if args.readme:
        readme = Path(args.readme)
        if not readme.is_file():
            raise UserError(f"--readme: {readme} not found")
        text = readme.read_text()
        command = shlex.join(["python", "-m", "scripts.readme_table", "--metrics",
                              str(metrics), "--readme", str(readme)])
        atomic_write_text(readme, replace_block(text, block(rows, metrics, command),
                                                      readme))
        print(f"{PROG}: wrote the headline of {metrics} into {readme}")
    if args.page:
        path = results_page.write_page(args.page, "The quick matrix", stamp,
                                       page_body(rows, metrics))
        print(f"{PROG}: wrote {path}")
    return 0


def entry(argv: Sequence[str] | None = None) -> int:
    return run(main, argv, prog=PROG)


if __name__ == "__main__":
    sys.exit(entry())
