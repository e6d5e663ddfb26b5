"""The report's pictures: which cells the first screen shows, and the image explorer's data.

`picks(docs)` ranks the matrix cells by the composite PSNR (all pixels) of one path, the
NeRF path (`RANK_PATH`: exact from the RGBA-only NeRF with prior ``none``, nothing about
shape taken from the scene file), or, where a run has no such path, by the PSNR pooled over
every depth-based path (the PSNR of their mean MSE), and names the worst and the median
cell. The pipeline keeps those two cells' images (the matrix keeps only ``grid_cells``
cells' images, chosen before any cell is measured), so the page opens on them; with
``grid_cells = 0`` no cell keeps images.

`gallery(...)` is the template's ``gallery``: both picked cells with each path's relit
composite and error map, and the explorer (every cell with images, pickable by light,
colour, view and component) as a JSON document the page's script reads.

The image files for the report: sRGB previews and error heat maps, written atomically.

Error heat maps show |display(truth) - display(test)| (the values PSNR compares), the
maximum over channels, on a fixed scale ``ERR_SCALE`` so that maps are comparable.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from core.atomic import atomic_write_bytes
from core.cameras import box_downsample
from core.imageio import to_png_bytes
from validation.metrics import display, finite, pooled_psnr
from validation.outputs.tables import fmt_db
from validation.prepass import encode

RANK_PATH = ("exact", "nerf", "none")
GRID_COMPONENTS = ("composite", "shadow", "diffuse", "specular")
CELL_DIR = "images/cells"  # the cells' images, relative to the report


def _composite(doc: dict[str, Any]) -> list[dict[str, Any]]:
    return [r for r in doc["rows"] if r["component"] == "composite" and r["region"] == "all"]


def picks(docs: list[dict[str, Any]]) -> dict[str, Any] | None:
    """{"by": what ranks the cells, "worst", "median": cell names, "psnr": {name: dB},
    "n": cells ranked} over the matrix ``docs``; None without a ranked cell. The median of
    an even count is the upper one of the middle two, so two cells give two picks."""
    rows = {d["cell"]: _composite(d) for d in docs if d.get("rows")}
    have = {(r["method"], r["geometry"], r["prior"]) for rs in rows.values() for r in rs}
    if RANK_PATH in have:
        by = " / ".join(RANK_PATH)

        def keep(r):
            return (r["method"], r["geometry"], r["prior"]) == RANK_PATH
    else:
        by = "every depth-based path, pooled"

        def keep(r):
            return r["geometry"] != "analytic"
    psnr = {}
    for name, rs in rows.items():
        p = pooled_psnr([r["mse"] for r in rs if keep(r)])
        if not math.isnan(p):
            psnr[name] = p
    if not psnr:
        return None
    order = sorted(psnr, key=lambda n: psnr[n])  # stable: ties keep the run's cell order
    return {"by": by, "worst": order[0], "median": order[len(order) // 2], "psnr": psnr,
            "n": len(order)}


def _stem(m: str, g: str, pr: str) -> str:
    return f"{m}_{g}_{pr}".replace("+", "_")


def gallery(results: dict[str, Any], variants, out: Path) -> dict[str, Any] | None:
    """{"first": the picked cells' blocks, "explorer": the page script's JSON, "initial":
    the cell the explorer opens on, "paths", "by", "n_ranked", "n_cells", "n_images",
    "options": the picker's lights, colours and views, "components", "rgb": the NeRF
    sources with their own colour kept}; None when no cell kept images."""
    docs = [d for d in results["cells"] if d.get("rows")]
    shown = results.get("first_screen") or {}
    with_images = {d["cell"] for d in docs if d.get("grid")} | set(shown.get("images", []))
    cells = []
    for d in docs:
        folder = f"{CELL_DIR}/{d['cell']}"
        if d["cell"] not in with_images or not (out / folder / "truth_composite.png").is_file():
            continue
        r0 = d["rows"][0]
        psnr = {}
        for r in d["rows"]:
            if r["region"] == "all" and r["component"] in GRID_COMPONENTS:
                psnr.setdefault(_stem(r["method"], r["geometry"], r["prior"]), {})[
                    r["component"]] = fmt_db(r["psnr"])
        cells.append({"name": d["cell"], "light": r0["light"], "colour": r0["colour"],
                      "view": r0["view"], "dir": folder, "psnr": psnr,
                      "rgb": [s for s in ("nerf", "nerf+depth")
                              if (out / folder / f"{s.replace('+', '_')}_rgb.png").is_file()]})
    if not cells:
        return None
    paths = [{"label": f"{m} / {g} / {pr}", "stem": _stem(m, g, pr),
              "rank": (m, g, pr) == RANK_PATH} for m, g, pr in variants]
    p = picks(docs)
    by_name = {c["name"]: c for c in cells}
    first = []
    if p is not None:
        for role in ("median", "worst"):
            c = by_name.get(p[role])
            if c is None or any(f["cell"] is c for f in first):
                continue
            first.append({"role": role, "cell": c, "psnr": fmt_db(p["psnr"][p[role]]),
                          "title": c["name"].replace("__", " / ")})
    initial = first[0]["cell"] if first else cells[0]
    explorer = {"cells": cells, "paths": paths, "components": list(GRID_COMPONENTS),
                "initial": initial["name"]}
    return {"first": first, "explorer": explorer, "initial": initial, "paths": paths,
            "by": p["by"] if p else "", "n_ranked": p["n"] if p else 0,
            "n_cells": len(docs), "n_images": len(cells),
            "options": {k: list(dict.fromkeys(c[k] for c in cells))
                        for k in ("light", "colour", "view")},
            "components": GRID_COMPONENTS,
            "rgb": [s for s in ("nerf", "nerf+depth") if any(s in c["rgb"] for c in cells)]}


ERR_SCALE = 0.1  # display-value error shown as the top of the colour map


def to_u8(x: np.ndarray) -> np.ndarray:
    """Values in [0, 1] (clipped) as 8-bit, rounded."""
    return np.round(np.clip(x, 0.0, 1.0) * 255.0).astype(np.uint8)


def preview(img: np.ndarray, component: str = "composite") -> np.ndarray:
    """8-bit sRGB preview of a linear component ((h, w, 3)) or a grey shadow map ((h, w)):
    the display values PSNR compares."""
    return to_u8(display(finite(img)[0], component))


def heat(err: np.ndarray, scale: float = ERR_SCALE) -> np.ndarray:
    """(h, w, 3) 8-bit inferno colours of an (h, w) error: 0 black, ``scale`` and above
    yellow."""
    from matplotlib import colormaps

    return to_u8(colormaps["inferno"](np.clip(err / scale, 0.0, 1.0))[..., :3])


def write_preview(path: Path, img: np.ndarray, component: str = "composite") -> None:
    """`preview` as a PNG, written atomically."""
    atomic_write_bytes(path, to_png_bytes(preview(img, component)))


def error_map(truth: np.ndarray, test: np.ndarray, component: str = "composite") -> np.ndarray:
    """(h, w) display-value absolute error, max over channels (the display values by
    `validation.prepass.encode`, the same bits as `display` in one compiled pass)."""
    shadow = component == "shadow"
    e = np.abs(encode(finite(truth)[0], shadow) - encode(finite(test)[0], shadow))
    if e.ndim == 3:  # the max over channels, pairwise (numpy's axis=-1 reduction is slow)
        m = e[..., 0].copy()
        for ch in range(1, e.shape[-1]):
            np.maximum(m, e[..., ch], out=m)
        return m
    return e


def write_heat(path: Path, err: np.ndarray, scale: float = ERR_SCALE) -> None:
    """`heat` as a PNG, written atomically."""
    atomic_write_bytes(path, to_png_bytes(heat(err, scale)))


PREVIEW_MAX = 256  # report images are at most this many pixels a side


def preview_size(img: np.ndarray) -> np.ndarray:
    """Box-average (h, w[, c]) down by the smallest integer factor that brings its longer
    side to at most `PREVIEW_MAX` (the image itself if it already fits or none divides)."""
    h, w = img.shape[:2]
    for f in range(1, max(h, w) + 1):
        if max(h, w) / f <= PREVIEW_MAX and h % f == 0 and w % f == 0:
            return box_downsample(np.asarray(img, np.float64), f) if f > 1 else img
    return img


def save_cell_images(folder: Path, truth: dict[str, np.ndarray],
                     relit: dict[tuple[str, str, str], dict[str, np.ndarray]],
                     nerf_rgb: dict[str, np.ndarray] | None = None) -> None:
    """truth_<component>.png, <method>_<geometry>_<prior>_<component>.png and ..._err.png
    for the composite, shadow, diffuse and specular of every case, and each NeRF's own
    colour (<source>_rgb.png), at preview size (the error is taken at full size first)."""
    comps = ("composite", "shadow", "diffuse", "specular")
    for comp in comps:
        write_preview(folder / f"truth_{comp}.png", preview_size(finite(truth[comp])[0]), comp)
    for (method, geometry, prior), imgs in relit.items():
        for comp in comps:
            stem = f"{method}_{geometry}_{prior}_{comp}".replace("+", "_")
            write_preview(folder / f"{stem}.png", preview_size(finite(imgs[comp])[0]), comp)
            write_heat(folder / f"{stem}_err.png",
                       preview_size(error_map(truth[comp], imgs[comp], comp)))
    for src, rgb in (nerf_rgb or {}).items():  # NeRF colour is linear radiance
        write_preview(folder / f"{src.replace('+', '_')}_rgb.png", preview_size(rgb))
