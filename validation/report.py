"""``report.html``: a self-contained folder (the page and its PNGs under ``images/``).

Tables: method x geometry x component (PSNR / SSIM), composite by region, the error split
between geometry and shading model; charts: speed against accuracy, NeRF training curve,
failure maps and sweep charts; image grids (truth, relit, error) for the chosen cells.
"""

from __future__ import annotations

import math
import statistics
from pathlib import Path
from typing import Any

from core.atomic import atomic_write_text
from validation import figures
from validation.config import MatrixConfig
from validation.images import ERR_SCALE
from validation.metrics import COMPONENTS, REGIONS, pooled_psnr
from validation.outputs import all_rows, machine, versions
from validation.summary import aggregate, fmt, fmt_db, per_image_seconds

TEMPLATE_DIR = Path(__file__).resolve().parent / "templates"
# exact is at float precision (> 100 dB), so "more than 3 dB below exact" is measured against
# exact capped here: a practical accuracy target for the NeRF path (40 dB).
CEILING_DB = 40.0
GRID_COMPONENTS = ("composite", "shadow", "diffuse", "specular")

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


def _env():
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
            charts.append({"png": png, "title": f"{sweep} sweep"})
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


def write_report(results: dict[str, Any], cfg: MatrixConfig, out: Path) -> None:
    rows = all_rows(results)
    agg = aggregate(rows, ("method", "geometry", "component", "region"))
    secs = per_image_seconds(rows)
    mg = [(m, g) for m in cfg.methods for g in cfg.geometries]
    summary, by_region = [], []
    for m, g in mg:
        cells = [f"{fmt_db(agg[(m, g, c, 'all')]['psnr'])} / "
                 f"{fmt(agg[(m, g, c, 'all')]['ssim'])}" for c in COMPONENTS]
        nonfinite = sum(agg[(m, g, c, "all")]["nonfinite"] for c in COMPONENTS)
        ood = agg[(m, g, "composite", "all")]["out_of_domain"]
        summary.append({"method": m, "geometry": g, "cells": cells,
                        "ms": f"{1e3 * secs[(m, g)]:.1f}", "nonfinite": nonfinite,
                        "ood": f"{ood} of {agg[(m, g, 'composite', 'all')]['n']}"})
        err = agg[(m, g, "composite", "all")]["max_abs_err"]
        by_region.append({"method": m, "geometry": g, "err": f"{err:.2e}",
                          "cells": [f"{fmt_db(agg[(m, g, 'composite', r)]['psnr_min'])} / "
                                    f"{fmt(agg[(m, g, 'composite', r)]['ssim'])}"
                                    for r in REGIONS]})
    split = []
    for m in cfg.methods:
        p = {g: agg[(m, g, "composite", "all")]["psnr"] for g in cfg.geometries}
        ex = agg.get(("exact", "analytic", "composite", "all"), {}).get("psnr", math.nan)

        def d(a: float, b: float) -> str:
            if math.isnan(a) or math.isnan(b) or (math.isinf(a) and math.isinf(b)):
                return "-"
            return f"{a - b:+.1f} dB" if not (math.isinf(a) or math.isinf(b)) else "inf"
        split.append({"method": m, "cells": [fmt_db(p[g]) for g in cfg.geometries],
                      "d_oracle": d(p.get("analytic", math.nan), p.get("oracle", math.nan)),
                      "d_nerf": d(p.get("oracle", math.nan), p.get("nerf", math.nan)),
                      "d_model": d(ex, p.get("analytic", math.nan)) if m != "exact" else "-"})

    ceiling = CEILING_DB
    (out / "images").mkdir(parents=True, exist_ok=True)
    speed = results.get("speed") or []
    points = {(m, g): (1e3 * secs[(m, g)], agg[(m, g, "composite", "all")]["psnr"])
              for m, g in mg}
    speed_png = "images/speed_accuracy.png"
    figures.speed_chart(out / speed_png, points, speed, cfg.supersample ** 2)

    geo_ms = {}
    for g in ("nerf", "oracle"):
        vals = [r["geometry_seconds"] for r in rows if r["geometry"] == g]
        geo_ms[g] = f"{1e3 * statistics.median(vals):.0f}" if vals else "-"

    grids = []
    for doc in results["cells"]:
        if doc.get("grid"):
            d = f"images/cells/{doc['cell']}"
            grids.append({"name": doc["cell"].replace("__", " / "), "dir": d,
                          "components": GRID_COMPONENTS,
                          "rows": [f"{m} / {g}" for m, g in mg],
                          "nerf_rgb": (out / d / "nerf_rgb.png").is_file()})

    curve_png, note = None, ""
    tr = results.get("training")
    if tr and tr.get("stats"):
        curve = _curve(tr["stats"])
        if curve:
            curve_png = "images/nerf_training.png"
            figures.training_curve(out / curve_png, curve)
        st = tr["stats"]
        note = ", ".join(f"{k} {v}" for k, v in st.items()
                         if isinstance(v, (int, float, str)) and k != "curve")

    nv = [d["nerf_view"] for d in results["cells"] if d.get("nerf_view")]
    nerf_view = None
    if nv:
        nerf_view = {r: f"{fmt_db(pooled_psnr([v[r]['mse'] for v in nv]))} dB / "
                        f"{fmt(sum(v[r]['ssim'] for v in nv) / len(nv))}"
                     for r in REGIONS}
        nerf_view["n"] = len(nv)

    ctx = {
        "source": results["config_source"], "cfg": cfg, "run_key": results["run_key"],
        "n_lights": len(cfg.lights), "n_colours": len(cfg.colours),
        "n_cells": len(results["cells"]), "machine": machine(), "versions": versions(),
        "components": COMPONENTS, "regions": REGIONS, "geometries": cfg.geometries,
        "summary": summary, "by_region": by_region, "split": split,
        "speed_png": speed_png, "spp_list": ", ".join(str(s["spp"]) for s in speed),
        "speed": [{"spp": s["spp"], "ms": f"{s['ms']:.1f}", "psnr": fmt_db(s["psnr"]),
                   "ssim": fmt(s["ssim"])} for s in speed],
        "nerf_render_ms": geo_ms["nerf"], "oracle_ms": geo_ms["oracle"],
        "grids": grids, "err_scale": ERR_SCALE, "curve_png": curve_png,
        "training_note": note, "nerf_view": nerf_view,
        "sweeps": _sweep_context(results, cfg, out, ceiling),
        "stages": {k: f"{v:.1f} s" for k, v in results["stages"].items()},
    }
    html = _env().get_template("report.html.j2").render(**ctx)
    atomic_write_text(out / "report.html", html)


def _curve(stats: dict[str, Any]) -> list[dict[str, Any]]:
    for key in ("curve", "training_curve"):
        c = stats.get(key)
        if isinstance(c, list) and c and isinstance(c[0], dict):
            return c
    return []
