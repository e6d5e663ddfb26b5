"""Benchmark of the Mitsuba ground truth (`reference.renderer.ReferenceRenderer`).

Prints three tables:

1. seconds per view (all components) at 200, 400, 800 pixels with k = 1 and 3, once
   compiled (median over views), beside the first, compiling render (fast when Dr.Jit's
   on-disk kernel cache is warm) and Mitsuba's ``direct`` integrator alone;
2. seconds per view at 1, 4, 16, 64 samples per pixel (k = 1, 2, 4, 8) at one resolution;
3. kernels compiled across a sweep of 4 lights x 3 sphere colours (Dr.Jit kernel history:
   a kernel is new if it missed the in-memory cache); should be 0 after the first render;

and, with ``--accuracy``, the PSNR of every component against the closed form of
``reference/closed_form.py`` for the scenes under ``scenes/`` (those without meshes: the
closed form models spheres and the plane only).

    .venv/bin/python -m benchmarks.reference [--reps 3] [--accuracy] [--no-timing]
                                             [--markdown OUT]

``--markdown OUT`` also writes the tables as a results page (`benchmarks.results_page`); the
seconds per view there are min / median / max over the ``--reps`` timed views.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

from core.cameras import Camera, hemisphere_views  # noqa: E402
from core.mitsuba_env import import_drjit, import_mitsuba  # noqa: E402
from core.scene import Scene, load_scene  # noqa: E402

LIGHTS = [(0.0, 2.5, 1.5), (1.5, -1.0, 2.0), (-2.0, 0.5, 1.0), (0.3, 0.2, 5.0)]
COLOURS = [(0.8, 0.7, 0.05), (0.1, 0.2, 0.9), (0.5, 0.5, 0.5)]


def table(header: list[str], rows: list[list[str]]) -> str:
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows, strict=True)]
    line = lambda r: "  ".join(str(x).rjust(w) for x, w in zip(r, widths, strict=True))  # noqa: E731
    return "\n".join([line(header), line(["-" * w for w in widths])] + [line(r) for r in rows])


def new_kernels(dr) -> int:
    return sum(1 for k in dr.kernel_history() if k["type"] == dr.KernelType.JIT
               and (not k["cache_hit"] or k["cache_disk"]))


def time_views(r, cams, k: int, fn: str = "render",
               times: list[float] | None = None) -> tuple[float, float]:
    """(first render's seconds, median seconds of the others) of ``r.<fn>(cam, k=k)``; the
    others' seconds are appended to ``times`` when given."""
    call = getattr(r, fn)
    t0 = time.perf_counter()
    call(cams[0], k=k)
    first = time.perf_counter() - t0
    ts = []
    for cam in cams[1:]:
        t0 = time.perf_counter()
        call(cam, k=k)
        ts.append(time.perf_counter() - t0)
    if times is not None:
        times.extend(ts)
    return first, statistics.median(ts)


def accuracy_rows(res: int, k: int) -> list[list[str]]:
    import numpy as np
    from skimage.metrics import peak_signal_noise_ratio

    from core.imageio import srgb_encode
    from reference import closed_form as cf
    from reference.renderer import ReferenceRenderer

    rows = []
    comps = ("ambient", "diffuse", "specular", "shadow", "composite")
    r = None
    for path in sorted((ROOT / "scenes").glob("*.toml")):
        scene = load_scene(path)
        if getattr(scene, "meshes", ()):  # the closed form has spheres and the plane only
            continue
        r = r or ReferenceRenderer(scene)
        r.set_scene(scene)
        worst = dict.fromkeys(comps, float("inf"))
        geo_err = {"depth": 0.0, "normal": 0.0, "mask": 0}
        for m in hemisphere_views(3, seed=7):
            cam = Camera(m, res, res)
            ours, truth = r.render(cam, k=k), cf.render(scene, cam, k)
            ok = cf.interior(scene, cam)
            for g in ("depth", "normal"):
                geo_err[g] = max(geo_err[g], float(np.abs(ours[g] - truth[g])[ok].max()))
            geo_err["mask"] += int((ours["mask"] != truth["mask"])[ok].sum())
            for c in comps:
                f = (lambda x: x) if c == "shadow" else srgb_encode  # noqa: E731
                a, b = f(truth[c]), f(ours[c])
                p = float("inf") if (a == b).all() else \
                    peak_signal_noise_ratio(a, b, data_range=1.0)
                worst[c] = min(worst[c], p)
        rows.append([path.stem] + [f"{worst[c]:.1f}" for c in comps]
                    + [f"{geo_err['depth']:.1e}", f"{geo_err['normal']:.1e}", geo_err["mask"]])
    return [["scene"] + list(comps) + ["depth max err", "normal max err", "mask wrong"]], rows


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3, help="timed views per cell (default 3)")
    ap.add_argument("--accuracy", action="store_true", help="also print PSNR vs closed form")
    ap.add_argument("--no-timing", action="store_true", help="print only the accuracy table")
    ap.add_argument("--markdown", metavar="OUT", help="also write the results page OUT")
    args = ap.parse_args(argv)
    from benchmarks import results_page

    stamp = results_page.start("benchmarks.reference", argv)
    mi, dr = import_mitsuba(), import_drjit()
    sections: list[tuple[str, list[str], list[list]]] = []  # (caption, header, rows)
    acc_caption = ("Worst PSNR (dB) over 3 views vs the closed form (`reference/closed_form.py`),"
                   " 128x128, k = 3 (display values; shadow as it is); geometry errors off the "
                   "silhouettes; every scene of `scenes/` but those with meshes, which the "
                   "closed form does not model (`benchmarks.shapes` scores the torus against "
                   "Mitsuba)")
    if args.no_timing:
        header, rows = accuracy_rows(128, 3)
        print(table(header[0], rows))
        sections.append((acc_caption, header[0], rows))
        write(args.markdown, stamp, mi, sections)
        return
    from reference.renderer import ReferenceRenderer

    print(f"Mitsuba {mi.__version__}, variant {mi.variant()}; timings are wall-clock and "
          "noisy on a shared machine")
    scene = Scene()
    r = ReferenceRenderer(scene)
    mats = hemisphere_views(args.reps + 1, seed=1)

    rows, md = [], []
    for res in (200, 400, 800):
        cams = [Camera(m, res, res) for m in mats]
        for k in (1, 3):
            ts, ts_direct = [], []
            first, t = time_views(r, cams, k, times=ts)
            _, t_direct = time_views(r, cams, k, "render_direct", ts_direct)
            rows.append([res, k, k * k, f"{first:.3f}", f"{t:.3f}", f"{t_direct:.3f}"])
            md.append([res, k, k * k, f"{first:.3f}", results_page.spread(ts, "{:.3f}"),
                       results_page.spread(ts_direct, "{:.3f}")])
    caption = ("Seconds per view, all components (ambient diffuse specular shadow composite "
               "depth normal mask); beside it Mitsuba's own `direct` integrator (diffuse + "
               "specular only, one pass) for scale")
    print(f"\n{caption}")
    print(table(["res", "k", "spp", "first (compiles)", "compiled", "direct only"], rows))
    sections.append((caption + f"; min / median / max over {args.reps} views after the first",
                     ["res", "k", "spp", "first (compiles)", "compiled", "direct only"], md))

    rows, md = [], []
    res = 400
    cams = [Camera(m, res, res) for m in mats]
    for k in (1, 2, 4, 8):
        ts = []
        first, t = time_views(r, cams, k, times=ts)
        rows.append([res, k, k * k, f"{first:.3f}", f"{t:.3f}"])
        md.append([res, k, k * k, f"{first:.3f}", results_page.spread(ts, "{:.3f}")])
    caption = f"Seconds per view at {res}x{res} by samples per pixel (render(camera, k), spp = k*k)"
    print(f"\n{caption}")
    print(table(["res", "k", "spp", "first (compiles)", "compiled"], rows))
    sections.append((caption + f"; min / median / max over {args.reps} views after the first",
                     ["res", "k", "spp", "first (compiles)", "compiled"], md))

    dr.set_flag(dr.JitFlag.KernelHistory, True)
    dr.kernel_history()
    cam = Camera(mats[0], 200, 200)
    rows = []
    n_first = None
    for i, light in enumerate(LIGHTS):
        for j, colour in enumerate(COLOURS):
            r.set_scene(scene.replace(light_position=light, sphere_albedo=colour))
            t0 = time.perf_counter()
            r.render(cam, k=3)
            dt = time.perf_counter() - t0
            n = new_kernels(dr)
            if n_first is None:
                n_first = n
            rows.append([i, j, str(light), str(colour), n, f"{dt:.3f}"])
    dr.set_flag(dr.JitFlag.KernelHistory, False)
    caption = ("Kernels compiled per render across 4 lights x 3 colours (200x200, k = 3); the "
               "first row follows the timing runs above, so its kernels are already cached")
    print(f"\n{caption}")
    header = ["light", "colour", "position", "albedo", "new kernels", "seconds"]
    print(table(header, rows))
    total = f"total new kernels after the first render: {sum(r_[4] for r_ in rows[1:])}"
    print(total)
    sections.append((f"{caption} ({total})", header, rows))

    if args.accuracy:
        header, rows = accuracy_rows(128, 3)
        print(f"\n{acc_caption}")
        print(table(header[0], rows))
        sections.append((acc_caption, header[0], rows))
    write(args.markdown, stamp, mi, sections)


def write(out: str | None, stamp, mi, sections: list[tuple[str, list[str], list[list]]]) -> None:
    """The results page of ``sections`` at ``out`` (nothing when ``out`` is None)."""
    if not out:
        return
    from benchmarks import results_page

    body = f"Mitsuba {mi.__version__}, variant `{mi.variant()}`; wall-clock seconds.\n\n"
    body += "\n\n".join(f"{caption}:\n\n{results_page.md_table(header, rows)}"
                          for caption, header, rows in sections)
    path = results_page.write_page(out, "The Mitsuba reference: speed and accuracy", stamp, body)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
