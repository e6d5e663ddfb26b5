"""The report's charts (matplotlib, Agg, PNG, written atomically).

- `speed_chart`: composite PSNR against ms per image (log axis), each method x geometry x
  prior as two joined points (its first light, cold, and its further lights, warm), method
  by colour, geometry by marker, prior by fill, the Pareto front drawn, with Mitsuba's spp
  series scored against its own >= 256-spp truth;
- `failure_maps`: PSNR over light elevation x distance per method, and where a method falls
  more than 3 dB below ``exact``;
- `training_curve`: the NeRF's held-out PSNR against training time;
- `sweep_chart`: PSNR against one swept parameter, one line per method.
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from core.atomic import atomic_write_bytes

FAIL_DB = 3.0  # "fails" = more than this many dB below exact


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    _plt().close(fig)
    atomic_write_bytes(path, buf.getvalue())


def _finite_db(x: float, cap: float = 100.0) -> float:
    return cap if math.isinf(x) and x > 0 else x


METHOD_COLOURS = {"exact": "tab:blue", "approx": "tab:orange", "stylized": "tab:green"}
GEOMETRY_MARKERS = {"analytic": "o", "oracle": "s", "nerf": "^", "nerf+depth": "v",
                    "recovered:nerf": "P", "recovered:nerf+depth": "X"}
PRIOR_FILLS = {"shapes": "filled", "centre": "hatched", "none": "hollow"}


def pareto_front(points: list[tuple], tol_db: float = 0.05) -> list[tuple]:
    """The points ``(time, PSNR, ...)`` that no other point beats on both time (lower) and
    PSNR (higher), by time; a slower point must be more than ``tol_db`` better to join
    (below the table's 0.1 dB, two such points are the same accuracy)."""
    front: list[tuple] = []
    for p in sorted(points, key=lambda p: (p[0], -p[1])):
        if not front or p[1] > front[-1][1] + tol_db:
            front.append(p)
    return front


def _marker_style(colour: str, fill: str) -> dict[str, Any]:
    if fill == "filled":
        return {"facecolors": colour, "edgecolors": colour}
    if fill == "hatched":
        return {"facecolors": "white", "edgecolors": colour, "hatch": "//////"}
    return {"facecolors": "white", "edgecolors": colour}


def _patch_style(colour: str, fill: str) -> dict[str, Any]:
    st = _marker_style(colour, fill)
    return {"facecolor": st["facecolors"], "edgecolor": st["edgecolors"],
            **({"hatch": st["hatch"]} if "hatch" in st else {})}


def speed_chart(path: Path, points: list[dict[str, Any]], mitsuba: list[dict[str, Any]],
                truth_spp: int, mitsuba_res: int | None = None) -> None:
    """Composite PSNR against ms per image (log), one path (method x geometry x prior) as
    two joined points: its first light (cold: compile and its view's geometry included) and
    its further lights (warm), an arrow from the one to the other. Method by colour,
    geometry by marker, prior by fill, each in a legend of its own (at most 12 entries in
    all); the Pareto front of the paths drawn; Mitsuba's spp series, scored against its own
    ``truth_spp`` render, labelled on the chart. ``points``: [{"method", "geometry", "prior",
    "psnr", "cold_ms", "warm_ms"}]. Infinite PSNR is drawn at 100 dB."""
    plt = _plt()
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    fig, ax = plt.subplots(figsize=(10.2, 5.2))
    seen = {"method": {}, "geometry": {}, "prior": {}}
    xy = []
    for pt in points:
        c = METHOD_COLOURS.get(pt["method"], "k")
        mk = GEOMETRY_MARKERS.get(pt["geometry"], "x")
        fill = PRIOR_FILLS.get(pt["prior"], "hollow")
        seen["method"][pt["method"]] = c
        seen["geometry"][pt["geometry"]] = mk
        seen["prior"][pt["prior"]] = fill
        y = _finite_db(pt["psnr"])
        cold, warm = pt["cold_ms"], pt["warm_ms"]
        if cold > warm * 1.02:
            ax.annotate("", xy=(warm, y), xytext=(cold, y), zorder=2,
                        arrowprops={"arrowstyle": "-|>", "color": c, "lw": 0.8, "alpha": 0.5,
                                    "shrinkA": 4, "shrinkB": 5, "mutation_scale": 8})
        style = _marker_style(c, fill)
        ax.scatter([cold], [y], marker=mk, s=30, zorder=3, linewidths=0.9, alpha=0.55, **style)
        ax.scatter([warm], [y], marker=mk, s=60, zorder=4, linewidths=1.1, **style)
        label = f"{pt['method']} / {pt['geometry']} / {pt['prior']}"
        xy += [(cold, y, label), (warm, y, label)]
    front = pareto_front(xy)
    if front:
        fx = [p[0] for p in front]
        fy = [p[1] for p in front]
        ax.step(fx, fy, where="post", color="0.35", lw=1.2, ls="-", zorder=1, alpha=0.8)
        for x, y, label in front:
            ax.annotate(label, (x, y), textcoords="offset points", xytext=(7, -9),
                        fontsize=7, color="0.25")
        ax.annotate("Pareto front", (fx[-1], fy[-1]), textcoords="offset points",
                    xytext=(6, 5), fontsize=8, color="0.3", weight="bold")
    if mitsuba:
        xs = [s["ms"] for s in mitsuba]
        ys = [_finite_db(s["psnr"]) for s in mitsuba]
        where = f" at {mitsuba_res}x{mitsuba_res}" if mitsuba_res else ""
        ax.plot(xs, ys, "k--", marker="D", ms=4, lw=1, zorder=2)
        for s, x, y in zip(mitsuba, xs, ys, strict=True):
            ax.annotate(f"{s['spp']} spp", (x, y), textcoords="offset points", xytext=(5, -11),
                        fontsize=7)
        ax.annotate(f"Mitsuba{where}\nvs its {truth_spp}-spp truth", (xs[-1], ys[-1]),
                    textcoords="offset points", xytext=(6, 2), fontsize=7)
    if any(math.isinf(pt["psnr"]) for pt in points) or any(
            math.isinf(s["psnr"]) for s in mitsuba):
        ax.axhline(100.0, color="grey", lw=0.8, ls=":")
        ax.annotate("100 dB line: identical to the truth (inf)", (0.01, 100.0),
                    xycoords=("axes fraction", "data"), xytext=(0, 3),
                    textcoords="offset points", fontsize=7, color="grey")
    ax.set_xscale("log")
    ax.set_xlabel("ms per image (log): small, faded marker = first light (cold), "
                  "arrow to the further lights (warm)", fontsize=8)
    ax.set_ylabel("composite PSNR (dB)")
    ax.grid(True, which="both", alpha=0.3)

    def legend(title, handles, y):
        fig.legend(handles=handles, title=title, fontsize=7, title_fontsize=8,
                   loc="upper left", bbox_to_anchor=(1.01, y), bbox_transform=ax.transAxes,
                   frameon=False, alignment="left")

    legend("method (colour)", [Line2D([], [], ls="", marker="o", color=c, label=m)
                               for m, c in seen["method"].items()], 1.0)
    legend("geometry (marker)", [Line2D([], [], ls="", marker=mk, color="0.3",
                                        markerfacecolor="0.3", label=g)
                                 for g, mk in seen["geometry"].items()], 0.72)
    legend("prior (fill)", [Patch(label=f"{pr} ({fill})", linewidth=1.1,
                                  **_patch_style("0.3", fill))
                            for pr, fill in seen["prior"].items()], 0.30)
    _save(fig, path)


def failure_maps(path: Path, rows: list[dict[str, Any]], methods: tuple[str, ...],
                 azimuth: float, ceiling: float) -> dict[str, dict[str, Any]]:
    """Heat maps of composite PSNR over elevation x distance (one per method) and the cells
    where a method is > 3 dB below exact, exact's PSNR capped at ``ceiling`` (exact is at
    float precision, so uncapped every approximation would "fail" everywhere).
    Returns per method {"fail": [(el, d)], "n": total}."""
    plt = _plt()
    rs = [r for r in rows if r["sweep"] == "light" and r["azimuth_deg"] == azimuth]
    els = sorted({r["elevation_deg"] for r in rs}, reverse=True)
    ds = sorted({r["distance_r"] for r in rs})
    grid = {m: np.full((len(els), len(ds)), np.nan) for m in methods}
    for r in rs:
        grid[r["method"]][els.index(r["elevation_deg"]), ds.index(r["distance_r"])] = \
            _finite_db(r["psnr_composite"])
    fig, axes = plt.subplots(1, len(methods), figsize=(5.0 * len(methods), 3.9),
                             squeeze=False, layout="constrained")
    info: dict[str, dict[str, Any]] = {}
    for ax, m in zip(axes[0], methods, strict=True):
        g = grid[m]
        im = ax.imshow(g, cmap="viridis", vmin=10, vmax=100, aspect="auto")
        fails = []
        if m != "exact" and "exact" in grid:
            delta = g - np.minimum(grid["exact"], ceiling)
            for i, j in zip(*np.nonzero(delta < -FAIL_DB), strict=True):
                ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False,
                                           edgecolor="red", lw=1.5))
                fails.append((els[i], ds[j]))
        flagged = {(r["elevation_deg"], r["distance_r"]) for r in rs
                   if r["method"] == m and r["out_of_domain"]}
        info[m] = {"fail": fails, "n": int(np.isfinite(g).sum()),
                   "flagged_fail": len(flagged & set(fails)),
                   "flagged_pass": len(flagged - set(fails))}
        ax.set_xticks(range(len(ds)), [f"{d:.3g}" for d in ds], fontsize=7, rotation=45)
        ax.set_yticks(range(len(els)), [f"{e:.0f}" for e in els], fontsize=7)
        ax.set_xlabel("light distance (sphere radii)")
        ax.set_ylabel("light elevation (deg)")
        ax.set_title(f"{m}: composite PSNR" + ("" if m == "exact" else
                                               f"\n(red: > {FAIL_DB:g} dB below "
                                               f"min(exact, {ceiling:.1f} dB))"), fontsize=9)
        fig.colorbar(im, ax=ax, fraction=0.046, label="dB")
    _save(fig, path)
    return info


def training_curve(path: Path, curve: list[dict[str, Any]]) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3.5))
    xs = [c.get("seconds", c.get("step", i)) for i, c in enumerate(curve)]
    ys = [c.get("psnr", math.nan) for c in curve]
    ax.plot(xs, ys, marker="o")
    ax.set_xlabel("training seconds" if curve and "seconds" in curve[0] else "step")
    ax.set_ylabel("held-out PSNR (dB)")
    ax.grid(True, alpha=0.3)
    _save(fig, path)


def sweep_chart(path: Path, rows: list[dict[str, Any]], param: str, methods: tuple[str, ...],
                title: str, log_x: bool = False) -> None:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    for m in methods:
        rs = sorted((r for r in rows if r["method"] == m), key=lambda r: r[param])
        xs = [r[param] for r in rs]
        if log_x:
            xs = [max(x, 1e-5) for x in xs]
        ax.plot(xs, [_finite_db(r["psnr_composite"]) for r in rs], marker="o", label=m)
    if log_x:
        ax.set_xscale("log")
    ax.set_xlabel(param)
    ax.set_ylabel("composite PSNR (dB)")
    ax.set_title(title, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    _save(fig, path)
