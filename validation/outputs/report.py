"""``report.html``: a self-contained folder (the page and its PNGs under ``images/``) that
opens from disk, offline: no script or style is fetched, and the page names no absolute path.

Pictures first: the median and the worst cell (`validation.outputs.gallery`), the truth
beside each path's relit composite and error map; the speed-against-accuracy chart as a
Pareto front; an image explorer (light, colour, view, component; truth against relit under
a slider). Then the tables, the long ones collapsed: method x geometry x component (PSNR /
SSIM), composite by region, the error split between geometry and shading model, the scene
recovered from each NeRF (`validation.outputs.tables`); the NeRF training curves, failure
maps and sweep charts. `index_html` is the index of a run of several scenes.
"""

from __future__ import annotations

import math
import os
import statistics
from pathlib import Path
from typing import Any

from core.atomic import atomic_write_text
from validation.config import MatrixConfig
from validation.metrics import COMPONENTS, REGIONS, pooled_psnr
from validation.outputs import figures
from validation.outputs.gallery import ERR_SCALE, gallery
from validation.outputs.tables import (
    aggregate,
    all_rows,
    by_object,
    fmt,
    fmt_db,
    given,
    machine,
    per_image_seconds,
    recovery_context,
    skipped,
    versions,
)

TEMPLATE_DIR = Path(__file__).resolve().parent / "templates"
REPO_ROOT = Path(__file__).resolve().parents[2]
# exact is at float precision (> 100 dB), so "more than 3 dB below exact" is measured against
# exact capped here: a practical accuracy target for the NeRF path (40 dB).
CEILING_DB = 40.0

# Why each method's failure region is where it is (the boundary, in one sentence each).
WHY = {
    "approx": ("approx's geometric shortcuts (the affine map of the shadow ellipse to a "
               "circle, the terminator plane with a sigmoid of steepness 20) become exact only "
               "as the light recedes, so its boundary is a distance, almost independent of "
               "elevation: nearer than that the approximate shadows and terminator are off by "
               "more than the NeRF path resolves, farther it is within a few dB of exact"),
    "stylized": ("stylized is the report's own look, not the physical model (a constant "
                 "shadow weight, the highlight added in display space, a flat plane shadow "
                 "colour), so it is far from the truth at every light position: it has no "
                 "domain in which it matches, only one in which it stays finite"),
    "exact": ("exact is the closed form of the shading model; against Mitsuba it differs "
              "only where a few shadow-edge sub-samples fall on the other side of the shadow "
              "boundary (float32 against float64 shadow rays), most with a near light"),
}


def env():
    """The Jinja environment of every page (the matrix report, the index of several scenes,
    the scorer's): templates under ``templates/``, autoescaped, undefined names an error."""
    import jinja2

    return jinja2.Environment(loader=jinja2.FileSystemLoader(TEMPLATE_DIR),
                              autoescape=jinja2.select_autoescape(["html", "j2"]),
                              undefined=jinja2.StrictUndefined)


def boundary_sentence(method: str, info: dict[str, Any], top_elevation: dict[float, float],
                      ceiling: float) -> str:
    """One sentence: how many light positions fail and where, then why."""
    fails, n = info["fail"], info["n"]
    if method == "exact":
        return (WHY["exact"] + f"; the maps call a method failed where it is more than "
                f"{figures.FAIL_DB:g} dB below exact capped at {ceiling:.0f} dB, the accuracy "
                f"targeted on the NeRF path (uncapped, every approximation would "
                f"fail everywhere).")
    if not fails:
        return (f"{method} stays within {figures.FAIL_DB:g} dB of exact at all {n} light "
                f"positions of this map; " + WHY.get(method, "") + ".")
    els = [e for e, _ in fails]
    ds = [d for _, d in fails]
    below = sum(1 for e, d in fails if e <= top_elevation.get(d, -90.0))
    return (f"{method} falls more than {figures.FAIL_DB:g} dB below exact at {len(fails)} of "
            f"{n} light positions (elevations {min(els):g} to {max(els):g} deg, distances "
            f"{min(ds):g} to {max(ds):g} sphere radii; {below} of them with the light at or "
            f"below the sphere's top; within it at the other {n - len(fails)}; its own "
            f"domain check flagged {info['flagged_fail']} of the failing and "
            f"{info['flagged_pass']} of the other positions): " + WHY.get(method, "") + ".")


def budget_note(nerfs: dict[str, dict[str, Any]]) -> str:
    """One line on where the budget sweep's NeRFs came from, and the steps each reached."""
    if not nerfs:
        return ""
    parts = [f"{name.removeprefix('budget=')} s: {n['stats'].get('steps', '?')} steps"
             for name, n in nerfs.items()]
    snap = [n["stats"].get("snapshot_of") for n in nerfs.values()]
    how = (f"snapshots of the {snap[0]} source's own run (a time budget only caps its fixed "
           f"step count, so a shorter budget is the same run cut short)"
           if all(snap) else "one training run per budget")
    return f"Each budget's NeRF: {how}. " + "; ".join(parts) + "."


def _sweep_context(results: dict[str, Any], cfg: MatrixConfig, out: Path, ceiling: float
                   ) -> dict | None:
    sw = results.get("sweeps")
    if not sw:
        return None
    rows = sw["rows"]
    methods = cfg.methods
    table = []
    for sweep in dict.fromkeys(r["sweep"] for r in rows):
        for m in methods:
            rs = [r for r in rows if r["sweep"] == sweep and r["method"] == m]
            if not rs:
                continue
            ps = [r["psnr_composite"] for r in rs]
            table.append({"sweep": sweep, "method": m, "n": len(rs),
                          "min": fmt_db(min(ps)), "median": fmt_db(statistics.median(ps)),
                          "nonfinite": sum(r["nonfinite"] for r in rs),
                          "ood": sum(bool(r["out_of_domain"]) for r in rs)})
    n_valid = len({(r["sweep"], r["label"]) for r in rows})
    maps, sentences = [], []
    for az in sorted({r["azimuth_deg"] for r in rows if r["sweep"] == "light"}):
        png = f"images/failure_az{az:g}.png"
        info = figures.failure_maps(out / png, rows, methods, az, ceiling)
        maps.append({"azimuth": f"{az:g}", "png": png})
        # the elevation (about the centre) at which a light at distance d is level with the top
        top_el = {d: math.degrees(math.asin(min(1.0, 1.0 / d))) for d in
                  {r["distance_r"] for r in rows if r["sweep"] == "light"}}
        if not sentences:
            sentences = [boundary_sentence(m, info[m], top_el, ceiling) for m in methods]
    charts = []
    for sweep, param, log_x in (("shininess", "shininess", True),
                                ("depth_noise", "depth_noise", True),
                                ("camera_elevation", "camera_elevation_deg", False),
                                ("resolution", "resolution", True),
                                ("nerf_budget", "nerf_budget_s", True)):
        rs = [r for r in rows if r["sweep"] == sweep]
        if rs:
            png = f"images/sweep_{sweep}.png"
            figures.sweep_chart(out / png, rs, param, methods, f"{sweep} sweep", log_x)
            charts.append({"png": png, "title": f"{sweep} sweep",
                           "note": budget_note(results.get("budget_nerfs", {}))
                           if sweep == "nerf_budget" else ""})
    degenerate = []
    for label in dict.fromkeys(r["label"] for r in rows if r["sweep"] == "degenerate"):
        cells = []
        for m in methods:
            r = next(r for r in rows if r["sweep"] == "degenerate" and r["label"] == label
                     and r["method"] == m)
            cells.append(f"{fmt_db(r['psnr_composite'])} / {r['nonfinite']}")
        degenerate.append({"label": label, "cells": cells})
    return {"n_valid": n_valid, "n_invalid": sw["invalid"], "resolution":
            cfg.sweeps.resolution, "k": cfg.sweeps.supersample, "seconds":
            f"{sw['seconds']:.1f}", "table": table, "maps": maps, "sentences": sentences,
            "charts": charts, "degenerate": degenerate, "methods": methods}


def _delta(a: float, b: float) -> str:
    """``b - a`` in dB as text (what going from a to b costs, negative = worse)."""
    if math.isnan(a) or math.isnan(b) or (math.isinf(a) and math.isinf(b)):
        return "-"
    return f"{b - a:+.1f} dB" if not (math.isinf(a) or math.isinf(b)) else \
        ("-inf" if math.isinf(a) else "+inf")


def error_split(agg: dict, cfg: MatrixConfig) -> list[dict[str, str]]:
    """The composite PSNR's steps: training inputs (nerf+depth -> nerf), geometry
    (analytic -> oracle -> nerf), prior (shapes -> centre -> none, on each depth source) and
    shading model (exact -> method, analytic geometry)."""
    def p(m, g, pr):
        return agg.get((m, g, pr, "composite", "all"), {}).get("psnr", math.nan)

    out = []

    def add(kind, m, a, b, pa, pb):
        if not (math.isnan(pa) or math.isnan(pb)):
            out.append({"kind": kind, "method": m, "step": f"{a} -> {b}",
                        "from": fmt_db(pa), "to": fmt_db(pb), "delta": _delta(pa, pb)})

    for m in cfg.methods:
        for pr in cfg.priors:
            add("training inputs", m, f"nerf+depth / {pr}", f"nerf / {pr}",
                p(m, "nerf+depth", pr), p(m, "nerf", pr))
        chain = [g for g in ("analytic", "oracle", "nerf") if g in cfg.geometries]
        for a, b in zip(chain, chain[1:], strict=False):
            add("geometry", m, f"{a} / shapes", f"{b} / shapes", p(m, a, "shapes"),
                p(m, b, "shapes"))
        for g in ("oracle", "nerf", "nerf+depth"):
            prs = [x for x in ("shapes", "centre", "none") if x in cfg.priors]
            for a, b in zip(prs, prs[1:], strict=False):
                add("prior", m, f"{g} / {a}", f"{g} / {b}", p(m, g, a), p(m, g, b))
        if m != "exact":
            add("shading model", m, "exact / analytic", f"{m} / analytic",
                p("exact", "analytic", "shapes"), p(m, "analytic", "shapes"))
    return out


def geometry_table(results: dict[str, Any]) -> list[dict[str, str]]:
    """Per NeRF source: mean over views of the foreground normal angle and depth errors."""
    per: dict[str, dict[str, dict[str, float]]] = {}
    for doc in results["cells"]:
        view = doc["rows"][0]["view"] if doc["rows"] else doc["cell"]
        for src, e in (doc.get("geometry_errors") or {}).items():
            per.setdefault(src, {})[view] = e
    out = []
    for src, views in per.items():
        def mean(k, views=views):
            v = [e[k] for e in views.values() if not math.isnan(e[k])]
            return sum(v) / len(v) if v else math.nan
        out.append({"source": src, "views": len(views), "normal_deg": fmt(mean("normal_deg"), 2),
                    "depth_abs": fmt(mean("depth_abs"), 4),
                    "depth_rel": f"{100 * mean('depth_rel'):.2f} %",
                    "foreground": f"{100 * mean('foreground'):.1f} %"})
    return out


def speed_points(rows: list[dict[str, Any]], agg: dict, variants) -> list[dict[str, Any]]:
    """[{"method", "geometry", "prior", "psnr", "cold_ms", "warm_ms"}], one per path. Cold:
    the first cell the run evaluated for it (its view's geometry, a NeRF render or the oracle
    depth, its shadow rays and the relight, compile included); warm: the median over its
    other cells of the shadow rays and the relight (the view's geometry cached)."""
    per: dict[tuple, list[dict[str, Any]]] = {}
    for r in rows:
        if r["component"] == "composite" and r["region"] == "all":
            per.setdefault((r["method"], r["geometry"], r["prior"]), []).append(r)
    pts = []
    for m, g, pr in variants:
        rs = per.get((m, g, pr))
        if not rs:
            continue
        first = rs[0]
        cold = first["geometry_seconds"] + first.get("visibility_seconds", 0.0) + \
            first["seconds"]
        warm = statistics.median(r.get("visibility_seconds", 0.0) + r["seconds"]
                                 for r in (rs[1:] or rs))
        pts.append({"method": m, "geometry": g, "prior": pr,
                    "psnr": agg[(m, g, pr, "composite", "all")]["psnr"],
                    "cold_ms": 1e3 * cold, "warm_ms": 1e3 * warm})
    return pts


def display_path(path: str | Path | None, out: Path) -> str:
    """``path`` as the page shows it: relative to the repository when inside it, else to
    the report's folder (the page names no absolute path)."""
    if not path:
        return ""
    p = Path(path).resolve()
    try:
        return p.relative_to(REPO_ROOT).as_posix()
    except ValueError:
        return Path(os.path.relpath(p, out.resolve())).as_posix()


def write_report(results: dict[str, Any], cfg: MatrixConfig, out: Path) -> None:
    rows = all_rows(results)
    agg = aggregate(rows, ("method", "geometry", "prior", "component", "region"))
    secs = per_image_seconds(rows)
    vs = list(dict.fromkeys((r["method"], r["geometry"], r["prior"]) for r in rows))
    summary, by_region = [], []
    for m, g, pr in vs:
        a = agg[(m, g, pr, "composite", "all")]
        cells = [f"{fmt_db(agg[(m, g, pr, c, 'all')]['psnr'])} / "
                 f"{fmt(agg[(m, g, pr, c, 'all')]['ssim'])}" for c in COMPONENTS]
        nonfinite = sum(agg[(m, g, pr, c, "all")]["nonfinite"] for c in COMPONENTS)
        summary.append({"method": m, "geometry": g, "prior": pr, "given": given(g, pr),
                        "cells": cells,
                        "ms": f"{1e3 * secs[(m, g, pr)]:.1f}", "nonfinite": nonfinite,
                        "ood": f"{a['out_of_domain']} of {a['n']}"})
        by_region.append({"method": m, "geometry": g, "prior": pr, "given": given(g, pr),
                          "err": f"{a['max_abs_err']:.2e}",
                          "cells": [f"{fmt_db(agg[(m, g, pr, 'composite', r)]['psnr_min'])} / "
                                    f"{fmt(agg[(m, g, pr, 'composite', r)]['ssim'])}"
                                    for r in REGIONS]})

    (out / "images").mkdir(parents=True, exist_ok=True)
    speed = results.get("speed") or {}
    series = speed.get("series", []) if isinstance(speed, dict) else speed
    speed_png = "images/speed_accuracy.png"
    figures.speed_chart(out / speed_png, speed_points(rows, agg, vs), series,
                        speed.get("truth_spp", cfg.supersample ** 2)
                        if isinstance(speed, dict) else cfg.supersample ** 2,
                        speed.get("resolution") if isinstance(speed, dict) else None)

    geo_ms = {}
    for g in ("nerf", "nerf+depth", "oracle"):
        vals = [r["geometry_seconds"] for r in rows if r["geometry"] == g]
        geo_ms[g] = f"{1e3 * statistics.median(vals):.0f}" if vals else "-"
    vis = [r["visibility_seconds"] for r in rows if r.get("visibility_seconds")]
    vis_ms = f"{1e3 * statistics.median(vis):.0f}" if vis else "-"

    gal = gallery(results, vs, out)

    trainings = []
    for tr in results.get("training") or []:
        st = tr.get("stats") or {}
        curve = _curve(st)
        png = None
        if curve:
            png = f"images/training_{tr['source'].replace('+', '_')}.png"
            figures.training_curve(out / png, curve)
        note = ", ".join(f"{k} {display_path(v, out) if _is_path(v) else v}"
                         for k, v in st.items()
                         if isinstance(v, (int, float, str)) and k != "curve")
        asked = tr.get("steps_asked")
        cap = ("the time cap stopped training before the asked "
               f"{asked} steps: this NeRF depends on the machine's speed" if tr.get("cap_hit")
               else f"trained to the asked {asked} steps (reproducible)" if asked else
               "no fixed step count asked: the time budget decided the step count")
        trainings.append({"source": tr["source"], "png": png, "note": note, "cap": cap})

    nerf_view = []
    for src in ("nerf", "nerf+depth"):
        nv = [d["nerf_view"][src] for d in results["cells"]
              if (d.get("nerf_view") or {}).get(src)]
        if nv:
            nerf_view.append({"source": src, "n": len(nv), **{
                r: f"{fmt_db(pooled_psnr([v[r]['mse'] for v in nv]))} dB / "
                   f"{fmt(sum(v[r]['ssim'] for v in nv) / len(nv))}" for r in REGIONS}})

    ctx = {
        "source": display_path(results["config_source"], out), "cfg": cfg,
        "run_key": results["run_key"],
        "n_lights": len(cfg.lights), "n_colours": len(cfg.colours),
        "n_cells": len(results["cells"]), "machine": machine(), "versions": versions(),
        "components": COMPONENTS, "regions": REGIONS, "geometries": cfg.geometries,
        "summary": summary, "by_region": by_region, "split": error_split(agg, cfg),
        "geometry_errors": geometry_table(results), "views": results.get("views") or [],
        "speed_png": speed_png, "speed_res": speed.get("resolution") if isinstance(
            speed, dict) else None,
        "truth_spp": speed.get("truth_spp") if isinstance(speed, dict) else None,
        "speed": [{"spp": s["spp"], "ms": f"{s['ms']:.1f}", "psnr": fmt_db(s["psnr"]),
                   "ssim": fmt(s["ssim"])} for s in series],
        "nerf_render_ms": geo_ms["nerf"], "nerf_depth_render_ms": geo_ms["nerf+depth"],
        "oracle_ms": geo_ms["oracle"], "visibility_ms": vis_ms,
        "gallery": gal, "err_scale": ERR_SCALE, "trainings": trainings,
        "nerf_view": nerf_view, "recovery": recovery_context(results, agg),
        "sweeps": _sweep_context(results, cfg, out, CEILING_DB),
        "stages": {k: f"{v:.1f} s" for k, v in results["stages"].items()},
        "by_object": by_object(results, agg, vs), "skipped": skipped(results),
    }
    html = env().get_template("report.html.j2").render(**ctx)
    atomic_write_text(out / "report.html", html)


def _is_path(v: Any) -> bool:
    return isinstance(v, str) and os.path.isabs(v)


def _curve(stats: dict[str, Any]) -> list[dict[str, Any]]:
    for key in ("curve", "training_curve"):
        c = stats.get(key)
        if isinstance(c, list) and c and isinstance(c[0], dict):
            return c
    return []


def index_html(done: dict[str, dict[str, Any]]) -> str:
    """The index page of a run of several scenes (``[matrix] scenes``): per scene its
    composite PSNR / SSIM per variant and per object, the variants it left out, and a link
    to its own report. ``done``: {folder name: that scene's results}."""
    scenes = []
    for name, res in done.items():
        rows = all_rows(res)
        agg = aggregate(rows, ("method", "geometry", "prior", "component", "region"))
        variants = list(dict.fromkeys((r["method"], r["geometry"], r["prior"]) for r in rows))
        objs = res.get("objects") or []
        regs = ["all"] + [o["region"] for o in objs]
        body = []
        for m, g, p in variants:
            cells = []
            for r in regs:
                a = agg.get((m, g, p, "composite", r))
                cells.append("-" if a is None else f"{fmt_db(a['psnr'])} / {fmt(a['ssim'])}")
            body.append([m, g, p, *cells])
        scenes.append({
            "name": name, "scene": res["config"]["scene"], "cells": len(res["cells"]),
            "seconds": f"{res['stages']['total_s']:.0f}",
            "colours": ", ".join(f"{c['name']} -> {c.get('object', 'sphere')}"
                                 for c in res["config"]["colours"]),
            "head": ["method", "geometry", "prior", "all",
                     *(f"{o['id']}: {o['name']}" for o in objs)],
            "body": body, "skipped": res.get("skipped") or []})
    return env().get_template("index.html.j2").render(scenes=scenes)
