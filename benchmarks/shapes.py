"""Accuracy and speed of ``exact`` on any scene (`relight.shapes.exact.render_exact`).

    python -m benchmarks.shapes [--res 128] [--speed-res 800] [--repeats 7] [--no-mitsuba]
                                [--markdown OUT]

Accuracy (PSNR, display values, ``shadow`` as it is): on ``scenes/two_spheres.toml`` against
the independent closed form (``reference/closed_form.py``), and on ``scenes/torus.toml`` against
Mitsuba (`reference.renderer`), both at k = 3 on three views (two seeded hemisphere views
and one from nearly straight above, as the reference accuracy tests use); the reference
against the closed form on two spheres.
Speed at ``speed-res`` square, k = 1, float32 camera rays, analytic geometry: the full
``exact`` (every component, shadow rays included) and its ray casting alone (first hits,
`relight.shapes.exact.cast`), median and best of ``repeats`` calls after a warm-up, with the
load average and numba's thread count (timings on a shared machine are noisy); and the
library's entry point ``relight.relight(scene, o, d, method="exact")``, which runs the
single-sphere kernel (`relight.methods.exact`) on ``default`` and ``render_exact`` into its
own outputs on the others. ``--markdown OUT`` also writes both tables as a results page
(`benchmarks.results_page`), the timings as min / median / max over the repeats.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
from skimage.metrics import peak_signal_noise_ratio

from core.cameras import Camera, hemisphere_views, look_at
from core.imageio import srgb_encode
from core.scene import load_scene
from reference import closed_form as cf

ROOT = Path(__file__).resolve().parent.parent
COMPONENTS = ("ambient", "diffuse", "specular", "shadow", "composite")


def cameras(res: int) -> list[Camera]:
    views = [Camera(m, res, res, name=f"h{i}") for i, m in enumerate(hemisphere_views(2,
                                                                                       seed=7))]
    top = Camera(look_at((0.3, -0.2, 4.03), (0.0, 0.0, 0.3), up=(0.0, 1.0, 0.0)), res,
                 res * 3 // 4, name="top")
    return views + [top]


def psnr(ref: np.ndarray, test: np.ndarray, component: str) -> float:
    """PSNR on display values (sRGB-encoded, clipped), ``shadow`` as it is."""
    enc = (lambda x: x.astype(np.float64)) if component == "shadow" else srgb_encode
    a, b = enc(ref), enc(test)
    if np.array_equal(a, b):
        return float("inf")
    return float(peak_signal_noise_ratio(a, b, data_range=1.0))


def timed(fn, repeats: int, walls: list[float] | None = None) -> tuple[float, float]:
    """(median ms, best ms) of ``repeats`` calls after a warm-up; every call's ms is
    appended to ``walls`` when given."""
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    if walls is not None:
        walls.extend(1e3 * t for t in ts)
    return 1e3 * float(np.median(ts)), 1e3 * min(ts)


def accuracy_rows(res: int, mitsuba: bool) -> list[str]:
    from relight.shapes.exact import render_exact

    rows = []
    pairs = [("two_spheres", "exact", "closed form")]
    if mitsuba:
        pairs += [("two_spheres", "reference", "closed form"), ("torus", "exact", "Mitsuba")]
    renderers = {}
    for name, what, against in pairs:
        scene = load_scene(ROOT / "scenes" / f"{name}.toml")
        worst = {c: np.inf for c in COMPONENTS}
        for cam in cameras(res):
            o, d = cam.rays(3)
            if what == "exact":
                ours = render_exact(scene, o, d, 3)
            else:
                ours = ref_render(renderers, scene, cam)
            truth = cf.render(scene, cam, 3) if against == "closed form" \
                else ref_render(renderers, scene, cam)
            for c in COMPONENTS:
                worst[c] = min(worst[c], psnr(truth[c], ours[c], c))
        rows.append(f"| {name} | {what} vs {against} | " +
                    " | ".join(f"{worst[c]:.1f}" for c in COMPONENTS) + " |")
    return rows


def ref_render(cache, scene, cam):
    from reference.renderer import ReferenceRenderer

    key = scene.key
    if key not in cache:
        cache.clear()
        cache[key] = ReferenceRenderer(scene)
    return cache[key].render(cam, k=3)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--res", type=int, default=128)
    p.add_argument("--speed-res", type=int, default=800)
    p.add_argument("--repeats", type=int, default=7)
    p.add_argument("--no-mitsuba", action="store_true")
    p.add_argument("--markdown", metavar="OUT", help="also write the results page OUT")
    a = p.parse_args(argv)
    from benchmarks import results_page

    stamp = results_page.start("benchmarks.shapes", argv)
    import numba

    from relight import relight
    from relight.params import _BVH_CACHE, pack_scene
    from relight.shapes.exact import cast, render_exact

    print(f"load average {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f}, "
          f"numba threads {numba.get_num_threads()}")
    print(f"\nworst PSNR (dB) over 3 views, {a.res}x{a.res}, k = 3")
    print("| scene | compared | " + " | ".join(COMPONENTS) + " |")
    print("|---|---|" + "---|" * len(COMPONENTS))
    acc = accuracy_rows(a.res, not a.no_mitsuba)
    for row in acc:
        print(row, flush=True)
    cam = Camera(look_at((2.8, -2.0, 2.2), (0.0, 0.0, 0.3), up=(0.0, 0.0, 1.0)),
                 a.speed_res, a.speed_res, name="speed")
    o, d = (x.astype(np.float32) for x in cam.rays(1))
    print(f"\nspeed, {a.speed_res}x{a.speed_res}, k = 1, ms (median / best of {a.repeats})")
    print("| scene | exact, all components | ray casting only | BVH build | relight.relight |")
    print("|---|---|---|---|---|")
    speed = []
    for name in ("default", "two_spheres", "torus"):
        scene = load_scene(ROOT / "scenes" / f"{name}.toml")
        w_full, w_only, w_api = [], [], []
        full = timed(lambda s=scene: render_exact(s, o, d, 1), a.repeats, w_full)
        only = timed(lambda s=scene: cast(s, o, d), a.repeats, w_only)
        api = timed(lambda s=scene: relight(s, o, d, method="exact"), a.repeats, w_api)
        _BVH_CACHE.clear()
        t = time.perf_counter()
        pack_scene(scene)
        build = 1e3 * (time.perf_counter() - t)
        print(f"| {name} | {full[0]:.1f} / {full[1]:.1f} | {only[0]:.1f} / {only[1]:.1f} | "
              f"{build:.1f} | {api[0]:.1f} / {api[1]:.1f} |", flush=True)
        speed.append([name] + [results_page.spread(w, "{:.1f}") for w in (w_full, w_only)]
                     + [f"{build:.1f}", results_page.spread(w_api, "{:.1f}")])
    print(f"\nload average after: {os.getloadavg()[0]:.2f}")
    if a.markdown:
        acc_head = "| scene | compared | " + " | ".join(COMPONENTS) + " |\n|---|---|" \
            + "---|" * len(COMPONENTS)
        body = "\n\n".join([
            "## Accuracy", f"Worst PSNR (dB) over 3 views ({a.res}x{a.res}, k = 3; two seeded "
            "hemisphere views and one from nearly straight above), display values, `shadow` "
            "as it is. `exact` is `relight.shapes.exact.render_exact`; the closed form is "
            "`reference/closed_form.py`; Mitsuba is `reference.renderer`."
            + (" Run with `--no-mitsuba`: the rows against Mitsuba are left out."
               if a.no_mitsuba else ""),
            acc_head + "\n" + "\n".join(acc),
            "## Speed", f"{a.speed_res}x{a.speed_res}, k = 1, float32 camera rays, analytic "
            f"geometry, {numba.get_num_threads()} numba threads; ms over {a.repeats} calls "
            "after a warm-up (min / median / max). `exact, all components` is `render_exact` "
            "(shadow rays included), `ray casting only` its first hits (`cast`), `BVH build` "
            "one `relight.params.pack_scene` from an empty cache (once per mesh "
            "geometry), `relight.relight` the library's entry point (the single-sphere kernel "
            "on `default`).",
            results_page.md_table(["scene", "exact, all components", "ray casting only",
                                   "BVH build (one call)", "relight.relight"], speed)])
        path = results_page.write_page(a.markdown, "Any shape: accuracy and speed of exact",
                                       stamp, body)
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
