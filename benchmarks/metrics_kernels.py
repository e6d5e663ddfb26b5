"""The per-image metric kernels, timed against a git revision: the SSIM kernel
(`core.ssim_kernel`) and `validation.prepass` at 800 x 800 x 3.

    python -m benchmarks.metrics_kernels                   # against main, 20 repetitions
    python -m benchmarks.metrics_kernels --against HEAD~1 --size 400 --reps 10

The revision's SSIM kernel (``core/ssim_kernel.py``, or ``validation/ssim.py`` where it has
no core one) and ``validation/prepass.py`` (``git show REV:...``) are loaded as modules of
their own from a temporary folder (their numba caches there too), importing today's
`core.kernels` (the twin-compile helper, which decides no arithmetic); both sides are
compiled before timing. Timed, per call: ``ssim_map`` of a test image
against a `TruthStats`, ``TruthStats.of`` (the truth's window means, once per truth), and
``prepass`` of a float32 image (sRGB and ``shadow``). Images: a random truth in [0, 1] and
the truth plus N(0, 0.05) noise, clipped (the prepass image spans -0.1 to 1.1, so it clips
both ways). A repetition is ``--batch`` calls (CPU time is counted, and a loaded machine
schedules, in 4 ms ticks), old and new batches taking turns; the table gives the median over
``--reps`` repetitions of wall time and of CPU time (``time.process_time``: every thread of
the process) per call, the load average before and after, and whether both sides return
the same bits. A second table times the measurement's helpers against the code they
replaced: `validation.metrics.digest` against sha1, `validation.region_stats` against numpy's
gathers and reductions.
"""

from __future__ import annotations

import argparse
import importlib.util
import inspect
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
# {module: its paths, newest first}
MODULES = {"ssim": ("core/ssim_kernel.py", "validation/ssim.py"),
           "prepass": ("validation/prepass.py",)}


def _show(rev: str, paths: tuple[str, ...]) -> str:
    """The first of ``paths`` that exists at ``rev``, as it is there."""
    for rel in paths:
        got = subprocess.run(["git", "-C", str(ROOT), "show", f"{rev}:{rel}"],
                             capture_output=True, text=True)
        if got.returncode == 0:
            return got.stdout
    raise SystemExit(f"--against {rev}: none of {', '.join(paths)} there")


def load_revision(rev: str, folder: Path) -> dict:
    """{module: the module as it is at git revision ``rev``}, loaded from ``folder``."""
    out = {}
    for key, paths in MODULES.items():
        src = _show(rev, paths).replace("from validation.kernels import variants",
                                        "from core.kernels import variants")
        name = f"rev_{key}"
        path = folder / f"{name}.py"
        path.write_text(src)
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
        out[key] = mod
    return out


def ssim_map(m, st, y):
    """``m.ssim_map`` of ``y`` at data range 1, whether ``m`` takes the range or not."""
    if "data_range" in inspect.signature(m.ssim_map).parameters:
        return m.ssim_map(st, y, data_range=1.0)
    return m.ssim_map(st, y)


def timed(fs, reps: int, batch: int) -> list[tuple[float, float]]:
    """[(median wall ms, median CPU ms) per call] of each of ``fs`` over ``reps`` batches,
    the functions' batches interleaved (so a change of load falls on both)."""
    wall = [[] for _ in fs]
    cpu = [[] for _ in fs]
    for _ in range(reps):
        for k, f in enumerate(fs):
            w, c = time.perf_counter(), time.process_time()
            for _ in range(batch):
                f()
            wall[k].append((time.perf_counter() - w) / batch)
            cpu[k].append((time.process_time() - c) / batch)
    return [(1e3 * float(np.median(w)), 1e3 * float(np.median(c)))
            for w, c in zip(wall, cpu, strict=True)]


def loadavg() -> str:
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def same(a, b) -> bool:
    a = a if isinstance(a, tuple) else (a,)
    b = b if isinstance(b, tuple) else (b,)
    return all(np.array_equal(u, v) for u, v in zip(a, b, strict=True))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--against", default="main", help="git revision to compare (main)")
    ap.add_argument("--size", type=int, default=800, help="image side (800)")
    ap.add_argument("--reps", type=int, default=20, help="repetitions (20)")
    ap.add_argument("--batch", type=int, default=5, help="calls per repetition (5)")
    args = ap.parse_args(argv)
    if args.size < 7 or args.reps < 1 or args.batch < 1:
        ap.error("--size must be >= 7, --reps and --batch >= 1")
    import numba

    from core import ssim_kernel as new_ssim
    from validation import prepass as new_pre

    with tempfile.TemporaryDirectory() as tmp:
        old = load_revision(args.against, Path(tmp))
        old_ssim, old_pre = old["ssim"], old["prepass"]
        rng = np.random.default_rng(0)
        shape = (args.size, args.size, 3)
        truth = rng.uniform(0, 1, shape)
        test = np.clip(truth + rng.normal(0, 0.05, shape), 0, 1)
        raw = (truth * 1.2 - 0.1 + rng.normal(0, 0.01, shape)).astype(np.float32)
        t_d = new_pre.encode(truth, False)
        st_old, st_new = old_ssim.TruthStats.of(truth), new_ssim.TruthStats.of(truth)
        cases = [
            ("ssim_map", lambda m, st: ssim_map(m, st, test), (old_ssim, st_old),
             (new_ssim, st_new)),
            ("TruthStats.of", lambda m, st: (lambda s: (s.ux, s.uxx))(m.TruthStats.of(truth)),
             (old_ssim, None), (new_ssim, None)),
            ("prepass sRGB", lambda m, st: m.prepass(raw, truth, t_d, False), (old_pre, None),
             (new_pre, None)),
            ("prepass shadow", lambda m, st: m.prepass(raw, truth, truth, True),
             (old_pre, None), (new_pre, None)),
        ]
        print(f"{args.size} x {args.size} x 3, {numba.get_num_threads()} numba threads, "
              f"{args.reps} x {args.batch} calls, against {args.against}; load {loadavg()}")
        print(f"{'kernel':<16}{'old wall':>10}{'old CPU':>9}{'new wall':>10}{'new CPU':>9}"
              f"{'speed-up':>10}  same bits")
        for name, call, (mo, so), (mn, sn) in cases:
            eq = same(call(mo, so), call(mn, sn))  # also the warm-up (compiles)
            pair = [lambda f=call, m=mo, s=so: f(m, s), lambda f=call, m=mn, s=sn: f(m, s)]
            (ow, oc), (nw, nc) = timed(pair, args.reps, args.batch)
            print(f"{name:<16}{ow:>8.1f}ms{oc:>7.1f}ms{nw:>8.1f}ms{nc:>7.1f}ms"
                  f"{ow / nw:>9.2f}x  {eq}")
        helpers(test, args.reps, args.batch)
        print(f"load after: {loadavg()}")
    return 0


def helpers(img: np.ndarray, reps: int, batch: int) -> None:
    """The measurement's helpers against the numpy and hashlib code they replaced: the
    image digest against sha1, one region's statistics against four gathers and reductions
    (a random fifth of the pixels, and every pixel)."""
    import hashlib

    from validation.metrics import digest
    from validation.region_stats import region_stats

    rng = np.random.default_rng(1)
    h, w = img.shape[:2]
    sq, smap, err = rng.random((h, w)), rng.uniform(-1, 1, (h, w)), rng.random((h, w))
    bad = rng.random((h, w)) < 0.001
    idx = np.flatnonzero(rng.random((h, w)) < 0.2)

    def numpy_stats(ix):
        take = (lambda a: a) if ix is None else (lambda a: a.ravel().take(ix))
        return (float(take(sq).mean()), float(take(smap).mean()), float(take(err).max()),
                int(take(bad).sum()))

    print(f"{'helper':<22}{'before':>10}{'CPU':>9}{'now':>10}{'CPU':>9}{'speed-up':>10}"
          f"  max rel diff")
    rows = [("digest (sha1 before)",
             lambda: hashlib.sha1(np.ascontiguousarray(img).view(np.uint8)).hexdigest(),
             lambda: digest(img), None)]
    for label, ix in (("region stats, 1/5", idx), ("region stats, all", None)):
        rows.append((label, lambda ix=ix: numpy_stats(ix),
                     lambda ix=ix: region_stats(sq, smap, err, bad, ix), ix))
    for name, before, now, _ in rows:
        a, b = before(), now()  # also the warm-up (compiles)
        diff = ("-" if isinstance(a, str) else
                f"{max(abs(x - y) / max(abs(x), 1e-300) for x, y in zip(a, b, strict=True)):.1e}")
        (ow, oc), (nw, nc) = timed([before, now], reps, batch)
        print(f"{name:<22}{ow:>8.1f}ms{oc:>7.1f}ms{nw:>8.1f}ms{nc:>7.1f}ms{ow / nw:>9.2f}x"
              f"  {diff}")


if __name__ == "__main__":
    sys.exit(main())
