"""Speed of `relight.relight`: ms per image, every component, each method and input kind.

    python -m benchmarks.relight [--repeats 15] [--sizes 800 400] [--markdown OUT]

For each size (square images, k = 1, float32 rays of `core.cameras.Camera.rays`, analytic
geometry and geometry from a depth map; for ``exact`` also the depth priors ``centre`` and
``none``, the latter fed normal, labels and visibility maps), numpy and torch (CPU) inputs: median
and best of ``repeats`` calls after two warm-up calls (the first loads or compiles the
kernel). Each call allocates its outputs, as a user's call does. Also prints the memory
floor: bytes read and written per image over a measured single-threaded copy bandwidth.
Timings on a machine shared with other work are noisy; the table says how many threads, and
a CPU column (process time summed over threads) that other load hardly moves.
``--markdown OUT`` also writes the table as a results page (`benchmarks.results_page`), with
the spread of the wall times over the repeats (min / median / max).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from core.cameras import Camera, look_at
from core.scene import Scene

EYE = (2.8, -2.0, 2.2)


def timed(fn, repeats: int, walls: list[float] | None = None) -> tuple[float, float, float]:
    """(median wall ms, best wall ms, best process CPU ms summed over threads); every wall
    time (ms) is appended to ``walls`` when given."""
    fn()
    fn()
    ts, cs = [], []
    for _ in range(repeats):
        c = time.process_time()
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
        cs.append(time.process_time() - c)
    if walls is not None:
        walls.extend(1e3 * t for t in ts)
    return float(np.median(ts) * 1e3), float(np.min(ts) * 1e3), float(np.min(cs) * 1e3)


def bandwidth_gbs() -> float:
    """Single-threaded copy bandwidth (GB/s, read + write) of a 64 MB buffer."""
    a = np.ones(16 * 2 ** 20, np.float32)
    b = np.empty_like(a)
    _, best, _ = timed(lambda: np.copyto(b, a), 5)
    return 2 * a.nbytes / (best * 1e-3) / 1e9


def main(argv: list[str] | None = None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--sizes", type=int, nargs="+", default=[800, 400])
    ap.add_argument("--threads", type=int, default=0, help="numba threads (default: all)")
    ap.add_argument("--markdown", metavar="OUT", help="also write the results page OUT")
    args = ap.parse_args(argv)
    from benchmarks import results_page

    stamp = results_page.start("benchmarks.relight", argv)
    import numba
    import torch

    import relight

    rows = []
    if args.threads:
        numba.set_num_threads(args.threads)
    scene = Scene()
    print(f"# numba threads {numba.get_num_threads()}, torch {torch.__version__} (CPU); "
          f"CPU ms = process time summed over threads (robust to other load)")
    print(f"{'size':>5} {'method':8} {'geometry':8} {'input':6} {'median ms':>10} "
          f"{'best ms':>8} {'CPU ms':>7}")
    for n in args.sizes:
        cam = Camera(look_at(EYE), n, n)
        o, d = cam.rays(1, dtype=np.float32)
        depth = _depth(scene, o, d)
        none = {"depth": depth, **_prior_maps(scene, o, d, depth), "prior": "none"}
        for method in ("exact", "approx", "stylized"):
            geos = [("analytic", {}), ("depth", {"depth": depth})]
            if method == "exact":
                geos += [("centre", {"depth": depth, "prior": "centre"}), ("none", none)]
            for geo, kw in geos:
                for kind in ("numpy", "torch"):
                    if kind == "torch":
                        oo, dd = torch.from_numpy(o), torch.from_numpy(d)
                        kk = {k: v if isinstance(v, str) else torch.from_numpy(v)
                              for k, v in kw.items()}
                    else:
                        oo, dd, kk = o, d, kw
                    walls: list[float] = []
                    med, best, cpu = timed(lambda oo=oo, dd=dd, kk=kk, m=method:
                                      relight.relight(scene, oo, dd, method=m, **kk),
                                      args.repeats, walls)
                    print(f"{n:5d} {method:8} {geo:8} {kind:6} {med:10.2f} {best:8.2f} "
                          f"{cpu:7.2f}")
                    rows.append([f"{n}x{n}", f"`{method}`", geo, kind,
                                 results_page.spread(walls), f"{cpu:.2f}"])
    bw = bandwidth_gbs()
    floors = []
    for n in args.sizes:
        px = n * n
        read, write = px * 24, px * (13 * 4 + 1)
        floors.append(f"floor {n}x{n}: {read / 1e6:.1f} MB read (rays) + {write / 1e6:.1f} MB "
                      f"written (13 float32 + 1 byte per pixel) at {bw:.1f} GB/s copy bandwidth "
                      f"= {(read + write) / (bw * 1e9) * 1e3:.2f} ms single-threaded")
        print(f"# {floors[-1]}")
    if args.markdown:
        body = "\n\n".join([
            f"`relight.relight` on the default scene (`core.scene.Scene()`), square images, "
            f"k = 1, float32 camera rays, every component; numba threads "
            f"{numba.get_num_threads()}, torch {torch.__version__} (CPU). Geometry `analytic` "
            f"is the closed form on the shapes, `depth` a closed-form depth map with prior "
            f"`shapes`, `centre` and `none` the depth priors (`none` fed normal, label and "
            f"visibility maps). Wall ms over {args.repeats} calls after two warm-up calls "
            f"(min / median / max); CPU ms is the best call's process time summed over "
            f"threads, which other load moves least.",
            results_page.md_table(["size", "method", "geometry", "input",
                                   "wall ms (min / median / max)", "CPU ms (best)"], rows),
            "The memory floor, what the image's bytes cost at the measured copy bandwidth:\n\n"
            + "\n".join(f"- {f}" for f in floors)])
        path = results_page.write_page(args.markdown, "Relighting speed", stamp, body)
        print(f"# wrote {path}")


def _prior_maps(scene: Scene, o: np.ndarray, d: np.ndarray, depth: np.ndarray) -> dict:
    """Normal (unit, from the shapes), labels (the mask) and a soft visibility (0.5 on the
    plane, 1 on the sphere) for prior ``none``: any values do, the kernel's work is the same."""
    import relight

    mask = relight.relight(scene, o, d)["mask"]
    p = o + depth[..., None] * d
    n = p - np.asarray(scene.sphere.center, np.float32)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    n = np.where((mask == 2)[..., None], np.float32([0, 0, 1]), n)
    vis = np.where(mask == 2, 0.5, 1.0)
    return {"normal": np.ascontiguousarray(n, np.float32), "labels": mask,
            "visibility": vis.astype(np.float32)}


def _depth(scene: Scene, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Closed-form distance to the first hit (what an oracle render holds), 0 for none."""
    import relight

    out = relight.relight(scene, o, d)
    c = np.asarray(scene.sphere.center, np.float64)
    oc = o.astype(np.float64) - c
    dd = d.astype(np.float64)
    b = np.einsum("...i,...i", oc, dd)
    q = oc - b[..., None] * dd
    disc = scene.sphere.radius ** 2 - np.einsum("...i,...i", q, q)
    ts = -b - np.sqrt(np.maximum(disc, 0.0))
    tp = (scene.plane.height - oc[..., 2] - c[2]) / np.where(dd[..., 2] == 0, 1e-30, dd[..., 2])
    t = np.where(out["mask"] == 1, ts, np.where(out["mask"] == 2, tp, 0.0))
    return t.astype(np.float32)


if __name__ == "__main__":
    main()
