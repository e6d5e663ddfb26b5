"""Running a project command the way a user does: ``python -m MODULE ARGS`` from the
repository root, in a process of its own, so its seconds count everything the user waits
for (imports and kernel compiles included). Shared by the benchmarks that time whole
commands (`benchmarks.benchmark_nerf`, `benchmarks.nerf_seeds`)."""

from __future__ import annotations

import shlex
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_module(who: str, args: list[str], log: Path) -> float:
    """Run ``python -m ARGS`` from the repository root, its output appended to ``log``
    after the command line; its wall seconds. A failure exits (SystemExit) with one line
    naming ``who``, the command and the log."""
    t0 = time.perf_counter()
    with open(log, "a") as f:
        f.write("$ python -m " + shlex.join(args) + "\n")
        f.flush()
        r = subprocess.run([sys.executable, "-m", *args], cwd=ROOT, stdout=f, stderr=f)
    if r.returncode:
        raise SystemExit(f"{who}: `python -m {shlex.join(args)}` failed (see {log})")
    return time.perf_counter() - t0
