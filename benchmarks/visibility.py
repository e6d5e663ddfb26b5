"""Shadow-ray benchmark: `nerf.visibility.transmittance` on 800 x 800 points, timed and checked.

    python -m benchmarks.visibility              # both workloads, 1 thread and all threads
    python -m benchmarks.visibility --threads 2  # only 2 threads
    python -m benchmarks.visibility --ckpt M.pt  # also a trained field's own density grid
    python -m benchmarks.visibility --ckpt M.pt --lights  # one view, the full preset's lights

The grid is an analytic scene on the NeRF's default grid (96 points along the 8.16-wide box,
voxel 0.0859): a sphere (centre (0, 0, 0.5), radius 0.5) on a plane slab (top z = 0, two voxels
thick), each an opaque surface with a one-voxel density ramp, like a trained field's; light
at (0, 2.5, 1.5). Workloads, 640,000 points each, with normals:
- ``plane``: half on the plane in the sphere's shadow (the segment to the light passes at
  least 3 voxels inside the sphere), half lit (it misses the sphere by at least 3 voxels);
- ``view``: every pixel of an 800 x 800 camera (radius 4.03, 30 degrees up), the exact
  ray-cast surface point and normal of each pixel (background pixels: the camera centre,
  no normal).
Accuracy: against the exact answer (is the segment from the surface point to the light
blocked by the sphere) away from the shadow edge (3 voxels), and against a fine-step numpy
integration (step 1/20 voxel, no empty-space skipping) of the same grid on 2,000 points.
With ``--ckpt`` (a NeRF of the default scene, whose sphere, plane and light these are), the
view's exact points are also marched through the field's own grid (`density_grid`): "wrong"
then measures the NeRF's shadow geometry, and the numpy integration follows its
``log_interp``.
With ``--lights`` (and ``--ckpt``) it times instead what a matrix view costs: the field's own
surface at every sub-sample of an 800 x 800, k = 3 view of that camera
(`relight.geometry.Nerf.render`), then its shadow rays towards each light of
``validation/presets/full.toml``, once as `relight.geometry.Nerf.visibility` gives them (the
skin's front found for the first light and kept for the others:
`nerf.visibility.front_offsets`) and once with the front found anew for each light
(`surface_front` without ``offsets``), and checks that both give the same bits.
Times are wall clock on whatever else the machine is doing: the table prints the load.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

import numba  # noqa: E402

from core.cameras import Camera, look_at  # noqa: E402
from nerf.visibility import COS_MIN, DensityGrid, transmittance  # noqa: E402

CENTRE = np.array([0.0, 0.0, 0.5])
RADIUS = 0.5
LIGHT = np.array([0.0, 2.5, 1.5])
HALF = 4.08
RES = 96
N = 800 * 800


def scene_grid() -> DensityGrid:
    """The analytic sphere-on-a-slab density grid (module docstring)."""
    voxel = 2 * HALF / (RES - 1)
    lo = np.array([-HALF, -HALF, -4 * voxel])
    nz = int(math.ceil((1.2 - lo[2]) / voxel)) + 1
    ax = [lo[i] + voxel * np.arange(n) for i, n in enumerate((RES, RES, nz))]
    x, y, z = np.meshgrid(*ax, indexing="ij")
    opaque = 50.0 / voxel  # optical depth 50 per voxel
    sd = np.sqrt(x ** 2 + y ** 2 + (z - CENTRE[2]) ** 2) - RADIUS
    ball = np.clip(0.5 - sd / voxel, 0.0, 1.0)
    slab = np.clip(0.5 - z / voxel, 0.0, 1.0) * np.clip(0.5 + (z + 2 * voxel) / voxel, 0.0, 1.0)
    return DensityGrid((opaque * np.maximum(ball, slab)).astype(np.float32), lo, voxel)


def _segment_sphere(p: np.ndarray) -> np.ndarray:
    """(N,) closest distance of the segment p -> LIGHT to the sphere centre, minus RADIUS."""
    d = LIGHT - p
    t = np.clip(np.einsum("ij,ij->i", CENTRE - p, d) / np.einsum("ij,ij->i", d, d), 0, 1)
    q = p + t[:, None] * d
    return np.linalg.norm(q - CENTRE, axis=1) - RADIUS


def plane_points(margin: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """N plane points (half shadowed, half lit, by ``margin``), normals +z, shadowed flags."""
    rng = np.random.default_rng(seed)
    want = N // 2
    shadow, lit = [], []
    while sum(map(len, shadow)) < want or sum(map(len, lit)) < want:
        p = np.zeros((200_000, 3))
        p[:, 0] = rng.uniform(-1.5, 1.5, len(p))
        p[:, 1] = rng.uniform(-3.5, 0.0, len(p))
        s = _segment_sphere(p)
        shadow.append(p[s < -margin])
        lit.append(p[s > margin])
    pts = np.concatenate([np.concatenate(shadow)[:want], np.concatenate(lit)[:want]])
    flags = np.arange(N) < want
    nrm = np.broadcast_to([0.0, 0.0, 1.0], pts.shape)
    return pts.astype(np.float32), nrm.astype(np.float32), flags


def view_camera() -> Camera:
    """The 800 x 800 camera of the ``view`` workload (radius 4.03, 30 degrees up)."""
    el = math.radians(30.0)
    eye = 4.03 * np.array([0.6 * math.cos(el), -0.8 * math.cos(el), math.sin(el)])
    return Camera(look_at(eye, (0.0, 0.0, 0.3)), 800, 800)


def view_points() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Every pixel of an 800 x 800 view: points, normals, foreground and shadowed flags."""
    o, d = (a.reshape(-1, 3) for a in view_camera().rays(1))
    oc = o - CENTRE
    b = np.einsum("ij,ij->i", oc, d)
    disc = b * b - (np.einsum("ij,ij->i", oc, oc) - RADIUS ** 2)
    ts = np.where(disc > 0, -b - np.sqrt(np.maximum(disc, 0)), np.inf)
    tp = np.where(d[:, 2] < 0, -o[:, 2] / np.where(d[:, 2] < 0, d[:, 2], -1), np.inf)
    pp = o + tp[:, None] * d
    tp = np.where((np.abs(pp[:, 0]) <= 4) & (np.abs(pp[:, 1]) <= 4), tp, np.inf)
    t = np.minimum(ts, tp)
    fg = np.isfinite(t)
    pts = np.where(fg[:, None], o + np.where(fg, t, 0)[:, None] * d, o)
    sph = fg & (ts <= tp)
    nrm = np.where(sph[:, None], (pts - CENTRE) / RADIUS, [0.0, 0.0, 1.0]) * fg[:, None]
    return pts.astype(np.float32), nrm.astype(np.float32), fg, sph


def reference(grid: DensityGrid, pts: np.ndarray, nrm: np.ndarray, offset: float,
              sub: int = 20) -> np.ndarray:
    """Fine-step numpy integration of the grid's trilinear density (no skipping), from each
    point pushed as `transmittance` does by default (along the ray to the light)."""
    v = grid.voxel
    out = np.empty(len(pts))
    hi = np.array(grid.sigma.shape) - 1
    s = grid.sigma.astype(np.float64)
    if grid.log_interp:
        s = np.log(np.maximum(s, 1e-300))
    for i, (p, n) in enumerate(zip(pts.astype(np.float64), nrm.astype(np.float64),
                                   strict=True)):
        ln = np.linalg.norm(n)
        to_light = (LIGHT - p) / np.linalg.norm(LIGHT - p)
        cos = float(n @ to_light) / ln if ln > 0 else 0.0
        dist = offset / max(cos, COS_MIN) if cos > 0 else offset  # push="ray"
        o = (p + dist * to_light - grid.lo) / v
        d = (LIGHT - grid.lo) / v - o
        length = np.linalg.norm(d)
        m = int(math.ceil(length * sub))
        u = o + ((np.arange(m) + 0.5) / m)[:, None] * d
        inside = np.all((u >= 0) & (u <= hi), axis=1)
        u = u[inside]
        i0 = np.minimum(u.astype(int), hi - 1)
        f = u - i0
        val = np.zeros(len(u))
        for a in (0, 1):
            for b in (0, 1):
                for c in (0, 1):
                    w = ((f[:, 0] if a else 1 - f[:, 0]) * (f[:, 1] if b else 1 - f[:, 1])
                         * (f[:, 2] if c else 1 - f[:, 2]))
                    val += w * s[i0[:, 0] + a, i0[:, 1] + b, i0[:, 2] + c]
        if grid.log_interp:
            val = np.where(val > -80.0, np.exp(val), 0.0)
        out[i] = math.exp(-val.sum() * length / m * v)
    return out


def timed(grid: DensityGrid, pts, nrm, repeats: int = 5) -> tuple[float, float, np.ndarray]:
    t0 = time.perf_counter()
    vis = transmittance(grid, pts, LIGHT, normals=nrm)
    first = time.perf_counter() - t0
    warm = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        vis = transmittance(grid, pts, LIGHT, normals=nrm)
        warm.append(time.perf_counter() - t0)
    return first, float(np.median(warm)), vis


def view_lights(ckpt: Path) -> int:
    """The ``--lights`` table (module docstring)."""
    import tomllib

    import nerf.visibility as nv
    from relight.geometry import Nerf

    with open(ROOT / "validation" / "presets" / "full.toml", "rb") as f:
        lights = [(e["name"], np.array(e["position"], float)) for e in tomllib.load(f)["lights"]]
    cam, k = view_camera(), 3
    src = Nerf(ckpt)
    t0 = time.perf_counter()
    maps = src.render(cam, k, ("depth", "normal"))
    render = time.perf_counter() - t0
    hit = maps["depth"] > 0
    print(f"{ckpt}: {int(hit.sum())} of {hit.size} sub-samples hit (800 x 800, k = 3; render "
          f"{render:.2f} s, kernels loaded or compiled first); load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print()
    print("| light | position | kept front s | front anew s | same bits |")
    print("|---|---|---|---|---|")
    src.visibility(cam, k, maps, lights[0][1] + 1.0)  # kernels in, grid built: not timed
    src._starts = ()  # the view's front found again, in the first timed light
    grid = src.grid()
    o, d = cam.rays(k)
    sums = [0.0, 0.0]
    for name, pos in lights:
        t0 = time.perf_counter()
        kept = src.visibility(cam, k, maps, pos)
        t1 = time.perf_counter()
        dh, nrm = d[hit], maps["normal"][hit]
        front = nv.surface_front(grid, o[hit] + maps["depth"][hit][:, None] * dh, dh,
                                 normals=nrm, light=pos)
        anew = np.ones(hit.shape, np.float32)
        anew[hit] = nv.transmittance(grid, front, pos, normals=nrm)
        t2 = time.perf_counter()
        sums[0] += t1 - t0
        sums[1] += t2 - t1
        print(f"| {name} | {tuple(float(x) for x in pos)} | {t1 - t0:.2f} | {t2 - t1:.2f} | "
              f"{'yes' if np.array_equal(kept, anew) else 'NO'} |")
    print(f"| all {len(lights)} | | {sums[0]:.2f} | {sums[1]:.2f} | |")
    print()
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=0, help="numba threads (default: 1, then all)")
    ap.add_argument("--ckpt", type=Path, help="also time a trained field's own density grid")
    ap.add_argument("--lights", action="store_true",
                    help="with --ckpt: one 800 x 800, k = 3 view's shadow rays towards the "
                         "full preset's lights (module docstring)")
    args = ap.parse_args(argv)
    most = numba.config.NUMBA_NUM_THREADS
    if args.threads < 0 or args.threads > most:
        print(f"--threads: expected 1 to {most}, got {args.threads}", file=sys.stderr)
        return 2
    if args.ckpt is not None and not args.ckpt.is_file():
        print(f"--ckpt: file not found: {args.ckpt}", file=sys.stderr)
        return 2
    if args.lights:
        if args.ckpt is None:
            print("--lights: needs --ckpt (a NeRF checkpoint to march)", file=sys.stderr)
            return 2
        if args.threads:
            numba.set_num_threads(args.threads)
        return view_lights(args.ckpt)
    threads = [args.threads] if args.threads else sorted({1, most})
    cache = ROOT / "nerf" / "__pycache__"
    cached = any(cache.glob("visibility._march*.nbi")) if cache.is_dir() else False
    grid = scene_grid()
    off = 1.5 * grid.voxel
    margin = 3 * grid.voxel
    print(f"grid {grid.sigma.shape} voxel {grid.voxel:.4f}; kernel cache "
          f"{'warm' if cached else 'cold'} before the first call; load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print()
    print("| workload | N points | threads | first call s | warm s (median of 5) | exact: wrong "
          "away from edge | vs fine numpy: max abs diff |")
    print("|---|---|---|---|---|---|---|")
    rng = np.random.default_rng(1)
    plane = plane_points(margin)
    view = view_points()
    fgrid = None
    if args.ckpt:
        import nerf
        from nerf.visibility import density_grid
        field = nerf.load_checkpoint(args.ckpt)
        t0 = time.perf_counter()
        fgrid = density_grid(field)
        build = time.perf_counter() - t0
    for nt in threads:
        numba.set_num_threads(nt)
        pts, nrm, shadowed = plane
        first, warm, vis = timed(grid, pts, nrm)
        wrong = int(np.sum(shadowed & (vis > 1e-3)) + np.sum(~shadowed & (vis < 0.999)))
        pick = rng.choice(N, 2000, replace=False)
        diff = float(np.max(np.abs(reference(grid, pts[pick], nrm[pick], off) - vis[pick])))
        print(f"| plane (half shadowed) | {N} | {nt} | {first:.3f} | {warm:.3f} | {wrong} of {N} "
              f"(shadowed max T {vis[shadowed].max():.1e}, lit min T "
              f"{vis[~shadowed].min():.4f}) | {diff:.1e} |")
        pts, nrm, fg, sph = view
        first, warm, vis = timed(grid, pts, nrm)
        gap = _segment_sphere(pts.astype(np.float64))
        sure = fg & ~sph & (np.abs(gap) > margin)
        wrong = int(np.sum(sure & ((gap < 0) != (vis < 0.5))))
        pick = rng.choice(np.flatnonzero(fg), 2000, replace=False)
        diff = float(np.max(np.abs(reference(grid, pts[pick], nrm[pick], off) - vis[pick])))
        print(f"| 800x800 view ({int(fg.sum())} fg, {int(sph.sum())} sphere) | {N} | {nt} | "
              f"{first:.3f} | {warm:.3f} | {wrong} of {int(sure.sum())} plane px | "
              f"{diff:.1e} |")
        if fgrid is not None:
            first, warm, vis = timed(fgrid, pts, nrm)
            wrong = int(np.sum(sure & ((gap < 0) != (vis < 0.5))))
            diff = float(np.max(np.abs(reference(fgrid, pts[pick], nrm[pick], off)
                                       - vis[pick])))
            print(f"| same points, field {args.ckpt.name} {fgrid.sigma.shape} (grid built in "
                  f"{build:.3f} s) | {N} | {nt} | {first:.3f} | {warm:.3f} | {wrong} of "
                  f"{int(sure.sum())} plane px | {diff:.1e} |")
    print()
    print("first call: the process's first includes loading the kernels from numba's cache, "
          "or compiling them when it is cold")
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
