"""The report's charts (matplotlib, Agg, PNG, written atomically).

- `speed_chart`: ms per image (log axis) against composite PSNR, one point per method x
  geometry x prior (two for depth-based geometry: the first light of a view, paying for its
  geometry, and each further light with it cached), with Mitsuba's spp series scored
  against its own >= 256-spp truth;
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


def speed_chart(path: Path, points: dict[tuple[str, str], tuple[float, float]],
                mitsuba: list[dict[str, Any]], truth_spp: int,
                mitsuba_res: int | None = None) -> None:
    """``points``: {(label, geometry): (ms per image, PSNR)}, the label naming method,
    geometry, prior and (depth-based) whether the geometry was computed for this light or
    cached; ``mitsuba``: [{spp, ms, psnr}] against its own ``truth_spp`` truth.
    Infinite PSNR is drawn at 100 dB."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5))
    markers = {"analytic": "o", "oracle": "s", "nerf": "^", "nerf+depth": "v",
               "recovered:nerf": "P", "recovered:nerf+depth": "X"}
    colours = {"exact": "tab:blue", "approx": "tab:orange", "stylized": "tab:green"}
    for (label, g), (ms, p) in sorted(points.items()):
        m = label.split(" / ")[0]
        cached = label.endswith("(further light)")
        ax.scatter([ms], [_finite_db(p)], marker=markers.get(g, "x"), s=50, zorder=3,
                   facecolors="none" if cached else colours.get(m, "k"),
                   edgecolors=colours.get(m, "k"), label=label)
    if mitsuba:
        xs = [s["ms"] for s in mitsuba]
        ys = [_finite_db(s["psnr"]) for s in mitsuba]
        where = f" at {mitsuba_res}x{mitsuba_res}" if mitsuba_res else ""
        ax.plot(xs, ys, "k--", marker="D", zorder=2,
                label=f"Mitsuba{where} vs its {truth_spp}-spp truth")
        for s, x, y in zip(mitsuba, xs, ys, strict=True):
            ax.annotate(f"{s['spp']} spp", (x, y), textcoords="offset points", xytext=(5, -12),
                        fontsize=8)
    if any(math.isinf(p) for _, p in points.values()) or any(
            math.isinf(s["psnr"]) for s in mitsuba):
        ax.axhline(100.0, color="grey", lw=0.8, ls=":")
        ax.annotate("100 dB line: identical to the truth (inf)", (0.01, 100.0),
                    xycoords=("axes fraction", "data"), xytext=(0, 3),
                    textcoords="offset points", fontsize=7, color="grey")
    ax.set_xscale("log")
    ax.set_xlabel("ms per image (log)")
    ax.set_ylabel("composite PSNR (dB)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=6, ncol=2, loc="center left", bbox_to_anchor=(1.01, 0.5))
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
