"""Benchmark of the Mitsuba ground truth (`reference.renderer.ReferenceRenderer`).

Prints three tables:

1. seconds per view (all components) at 200, 400, 800 pixels with k = 1 and 3, once
   compiled (median over views), beside the first, compiling render (fast when Dr.Jit's
   on-disk kernel cache is warm) and Mitsuba's ``direct`` integrator alone;
2. seconds per view at 1, 4, 16, 64 samples per pixel (k = 1, 2, 4, 8) at one resolution;
3. kernels compiled across a sweep of 4 lights x 3 sphere colours (Dr.Jit kernel history:
   a kernel is new if it missed the in-memory cache); should be 0 after the first render;

and, with ``--accuracy``, the PSNR of every component against the closed form of
``reference/closed_form.py`` for the scenes under ``scenes/``.

    .venv/bin/python -m benchmarks.reference [--reps 3] [--accuracy] [--no-timing]
"""

from __future__ import annotations

import argparse
import statistics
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


def time_views(r, cams, k: int, fn: str = "render") -> tuple[float, float]:
    """(first render's seconds, median seconds of the others) of ``r.<fn>(cam, k=k)``."""
    call = getattr(r, fn)
    t0 = time.perf_counter()
    call(cams[0], k=k)
    first = time.perf_counter() - t0
    times = []
    for cam in cams[1:]:
        t0 = time.perf_counter()
        call(cam, k=k)
        times.append(time.perf_counter() - t0)
    return first, statistics.median(times)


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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3, help="timed views per cell (default 3)")
    ap.add_argument("--accuracy", action="store_true", help="also print PSNR vs closed form")
    ap.add_argument("--no-timing", action="store_true", help="print only the accuracy table")
    args = ap.parse_args()
    mi, dr = import_mitsuba(), import_drjit()
    if args.no_timing:
        header, rows = accuracy_rows(128, 3)
        print(table(header[0], rows))
        return
    from reference.renderer import ReferenceRenderer

    print(f"Mitsuba {mi.__version__}, variant {mi.variant()}; timings are wall-clock and "
          "noisy on a shared machine")
    scene = Scene()
    r = ReferenceRenderer(scene)
    mats = hemisphere_views(args.reps + 1, seed=1)

    rows = []
    for res in (200, 400, 800):
        cams = [Camera(m, res, res) for m in mats]
        for k in (1, 3):
            first, t = time_views(r, cams, k)
            _, t_direct = time_views(r, cams, k, "render_direct")
            rows.append([res, k, k * k, f"{first:.3f}", f"{t:.3f}", f"{t_direct:.3f}"])
    print("\nSeconds per view, all components (ambient diffuse specular shadow composite "
          "depth normal mask); beside it Mitsuba's own `direct` integrator (diffuse + "
          "specular only, one pass) for scale")
    print(table(["res", "k", "spp", "first (compiles)", "compiled", "direct only"], rows))

    rows = []
    res = 400
    cams = [Camera(m, res, res) for m in mats]
    for k in (1, 2, 4, 8):
        first, t = time_views(r, cams, k)
        rows.append([res, k, k * k, f"{first:.3f}", f"{t:.3f}"])
    print(f"\nSeconds per view at {res}x{res} by samples per pixel (render(camera, k), spp = k*k)")
    print(table(["res", "k", "spp", "first (compiles)", "compiled"], rows))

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
    print("\nKernels compiled per render across 4 lights x 3 colours (200x200, k = 3); the "
          "first row follows the timing runs above, so its kernels are already cached")
    print(table(["light", "colour", "position", "albedo", "new kernels", "seconds"], rows))
    print(f"total new kernels after the first render: {sum(r_[4] for r_ in rows[1:])}")

    if args.accuracy:
        header, rows = accuracy_rows(128, 3)
        print("\nWorst PSNR (dB) over 3 views vs the closed form, 128x128, k = 3 "
              "(display values; shadow as it is); geometry errors off the silhouettes")
        print(table(header[0], rows))


if __name__ == "__main__":
    main()
