"""A configuration of several scenes (``[matrix] scenes = [...]``): one matrix per scene.

Each scene runs as its own one-scene configuration (`MatrixConfig.for_scene`) into
``OUT/<scene file stem>/`` (its own ``metrics.csv``, ``metrics.json``, ``report.html``,
resumable like any run). Then ``OUT/metrics.csv`` holds every scene's rows with a first
column ``scene`` (the file stem), and ``OUT/report.html`` is an index: per scene its
composite PSNR per variant, its per-object regions, the variants it left out and a link
to its own report. Everything is written atomically, after every scene has finished.
"""

from __future__ import annotations

import html
import time
from pathlib import Path
from typing import Any

from core.atomic import atomic_write_text
from validation.config import MatrixConfig
from validation.outputs.summary import aggregate, fmt, fmt_db
from validation.outputs.tables import all_rows, csv_text

COLUMNS_FIRST = ("scene",)


def scene_configs(cfg: MatrixConfig) -> list[tuple[str, MatrixConfig]]:
    """[(folder name, one-scene config)] in the order of ``scenes``."""
    return [(Path(s).stem, cfg.for_scene(s)) for s in cfg.scenes]


def run(cfg: MatrixConfig, out: Path, log=print, **kw: Any) -> dict[str, dict[str, Any]]:
    """Run every scene of ``cfg`` (keywords as `validation.pipeline.run`); returns
    {folder name: results}."""
    from validation.pipeline import run as run_one

    done = {}
    for name, sub in scene_configs(cfg):
        t0 = time.perf_counter()
        log(f"scene {sub.scene} -> {out / name}")
        done[name] = run_one(sub, out / name, log=log, **kw)
        log(f"scene {name}: {time.perf_counter() - t0:.0f} s")
    write_index(done, out)
    return done


def write_index(done: dict[str, dict[str, Any]], out: Path) -> None:
    """``OUT/metrics.csv`` (every scene's rows, column ``scene`` first) and the index
    ``OUT/report.html``."""
    from validation.evaluate import MATRIX_COLUMNS

    rows = [{"scene": name, **r} for name, res in done.items() for r in all_rows(res)]
    atomic_write_text(out / "metrics.csv", csv_text(rows, (*COLUMNS_FIRST, *MATRIX_COLUMNS)))
    atomic_write_text(out / "report.html", index_html(done))


def _table(head: list[str], body: list[list[str]]) -> str:
    th = "".join(f"<th>{html.escape(h)}</th>" for h in head)
    trs = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in r) + "</tr>"
                  for r in body)
    return f"<table><tr>{th}</tr>{trs}</table>"


def index_html(done: dict[str, dict[str, Any]]) -> str:
    parts = ["<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
             "<title>Relighting validation: several scenes</title><style>",
             "body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1100px}",
             "table{border-collapse:collapse;margin:.6em 0;font-size:.9em}",
             "th,td{border:1px solid #ccc;padding:.2em .6em}th{background:#f3f3f3}",
             "</style></head><body><h1>Relighting validation: one matrix per scene</h1>",
             "<p>Composite PSNR (dB, pooled over cells: the PSNR of the mean MSE) / mean "
             "SSIM; per object the same over the cells that see it. Each scene's own report "
             "has every component, region, timing and image.</p>"]
    for name, res in done.items():
        rows = all_rows(res)
        agg = aggregate(rows, ("method", "geometry", "prior", "component", "region"))
        variants = list(dict.fromkeys((r["method"], r["geometry"], r["prior"]) for r in rows))
        objs = res.get("objects") or []
        regs = ["all"] + [o["region"] for o in objs]
        head = ["method", "geometry", "prior", "all"] + [f"{o['id']}: {o['name']}"
                                                          for o in objs]
        body = []
        for m, g, p in variants:
            cells = []
            for r in regs:
                a = agg.get((m, g, p, "composite", r))
                cells.append("-" if a is None else f"{fmt_db(a['psnr'])} / {fmt(a['ssim'])}")
            body.append([m, g, p, *cells])
        colours = ", ".join(f"{c['name']} -> {c.get('object', 'sphere')}"
                            for c in res["config"]["colours"])
        parts.append(f"<h2>{html.escape(name)}: <code>{html.escape(res['config']['scene'])}"
                     f"</code></h2><p><a href='{html.escape(name)}/report.html'>its report"
                     f"</a>; {len(res['cells'])} cells, {res['stages']['total_s']:.0f} s; "
                     f"colours recolour: {html.escape(colours)}</p>")
        parts.append(_table(head, body))
        if res.get("skipped"):
            parts.append("<p>Left out on this scene:</p>" + _table(
                ["method", "geometry", "prior", "why"],
                [[s["method"], s["geometry"], s["prior"], s["reason"]]
                 for s in res["skipped"]]))
    parts.append("</body></html>")
    return "\n".join(parts)
