"""How long the benchmark scorer takes: ``python -m validation.score --benchmark`` end to end.

``python -m benchmarks.score [--res 400] [--conditions 4] [--views 8] [--repeats 3]
[--markdown PAGE]``: a benchmark of the default scene (2 lights x 2 colours = 4 conditions by
default, 8 evaluation views), a prediction of every component (the truth scaled per channel
by (0.8, 1.1, 0.9), so every alignment has work to do), then the scorer as a user runs it, in
a process of its own (imports and kernel loads included), every alignment and ``--erode 2``.
The first run is the cold figure (the numba cache may be cold); the spread is over the
repeats.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks import results_page

ROOT = Path(__file__).resolve().parents[1]
LIGHTS = [("report", (0.0, 2.5, 1.5)), ("side", (2.5, -1.0, 2.0)), ("zenith", (0.0, 0.0, 5.0)),
          ("low", (-2.5, 1.0, 0.8))]
COLOURS = [("yellow", (0.8, 0.7, 0.05)), ("blue", (0.1, 0.25, 0.8))]


def conditions_toml(n: int) -> str:
    n_l = max(1, min(len(LIGHTS), (n + 1) // 2))
    n_c = max(1, min(len(COLOURS), -(-n // n_l)))
    out = []
    for name, p in LIGHTS[:n_l]:
        out += ["[[lights]]", f'name = "{name}"', f"position = {list(p)}"]
    for name, a in COLOURS[:n_c]:
        out += ["[[colours]]", f'name = "{name}"', f"albedo = {list(a)}"]
    return "\n".join(out) + "\n"


def scaled_prediction(bench: Path, pred: Path) -> int:
    from core.imageio import read_exr, write_exr

    n = 0
    for cond in sorted((bench / "test").iterdir()):
        if cond.name == "geometry":
            continue
        for view in sorted(p for p in cond.iterdir() if p.is_dir()):
            for f in view.glob("*.exr"):
                img = read_exr(f)
                if img.ndim == 3:
                    img = (img * np.array([0.8, 1.1, 0.9])).astype(np.float32)
                write_exr(pred / cond.name / view.name / f.name, img)
            n += 1
    return n


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.score",
                                description=__doc__.splitlines()[0])
    p.add_argument("--res", type=int, default=400)
    p.add_argument("--conditions", type=int, default=4)
    p.add_argument("--views", type=int, default=8)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--markdown", metavar="PAGE")
    args = p.parse_args(argv)
    stamp = results_page.start("benchmarks.score", sys.argv[1:] if argv is None else argv)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "c.toml").write_text(conditions_toml(args.conditions))
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "reference", "benchmark", "--scene",
                        "scenes/default.toml", "--conditions", str(tmp / "c.toml"),
                        "--train-views", "4", "--test-views", str(args.views), "--res",
                        str(args.res), "--out", str(tmp / "B")], cwd=ROOT, check=True,
                       capture_output=True)
        t_bench = time.perf_counter() - t0
        pairs = scaled_prediction(tmp / "B", tmp / "P")
        times = []
        for i in range(args.repeats):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "validation.score", "--benchmark",
                            str(tmp / "B"), "--pred", str(tmp / "P"), "--out", str(tmp / f"O{i}"),
                            "--erode", "2"], cwd=ROOT, check=True, capture_output=True)
            times.append(time.perf_counter() - t0)
        rows = sum(1 for _ in open(tmp / "O0" / "metrics.csv")) - 1
    body = "\n".join([
        f"{pairs} condition x view pairs at {args.res} x {args.res}, every component (5), "
        f"every alignment (none, scale, channel, median), regions all, fg, fg_eroded "
        f"(`--erode 2`), sphere, plane: {rows} rows of metrics.csv. Each run is "
        "`python -m validation.score --benchmark B --pred P --out O --erode 2` in a process "
        "of its own: what a user waits for, imports included.",
        "",
        results_page.md_table(["", "seconds"], [
            ["first run", f"{times[0]:.1f}"],
            [f"min / median / max over {len(times)} runs", results_page.spread(times, "{:.1f}")],
            ["per condition x view pair (median)", f"{sorted(times)[len(times) // 2] / pairs:.2f}"],
            ["writing the benchmark itself (Mitsuba, 3 x 3 sub-samples)", f"{t_bench:.1f}"],
        ]),
    ])
    print(body)
    if args.markdown:
        results_page.write_page(args.markdown, "Scoring speed", stamp, body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
