"""The tiny matrix of the real-pipeline tests (tests/test_validation_thresholds.py,
tests/test_browser.py), and its runs, made once per test run (``tiny_runs`` in
tests/conftest.py).

`CONFIG`: 32x32 pixels, supersample 2, one view, two lights x three sphere colours, a small
NeRF trained for a 4 s wall-clock budget (nothing is asserted of its images; a longer budget
only made the runs longer). ``{cache}``: the cache folder.

`run_all`: ``validation/run_matrix.py`` on it, killed while its NeRF trains (a fresh cache),
started again and killed after its first finished cell, started again to the end (``killed``),
and run once more from the start to the end into another folder (``uninterrupted``, the same
cache: the NeRF the first restart trained). What was seen between the steps comes back as
JSON values.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "validation" / "run_matrix.py"

CONFIG = """
[matrix]
resolution = 32
supersample = 2
views = 1
grid_cells = 6
geometries = ["analytic", "oracle", "nerf"]
priors = ["shapes", "none"]
cache_dir = "{cache}"
[[lights]]
name = "report"
position = [0.0, 2.5, 1.5]
[[lights]]
name = "zenith"
position = [0.0, 0.0, 5.0]
[[colours]]
name = "yellow"
albedo = [0.8, 0.7, 0.05]
[[colours]]
name = "blue"
albedo = [0.1, 0.25, 0.8]
[[colours]]
name = "red"
albedo = [0.85, 0.1, 0.1]
[training]
views = 16
resolution = 32
budget_s = 4
[training.nerf]
res = 48
coarse_levels = 1
upsample_at = [0.3]
[speed]
spp = [1, 4]
[sweeps]
enabled = false
"""


def start(cfg: Path, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(SCRIPT), "--config", str(cfg), "--out",
                             str(out), "--no-progress", *extra], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(cfg: Path, out: Path) -> None:
    p = start(cfg, out)
    _, err = p.communicate(timeout=600)
    assert p.returncode == 0, err[-2000:]


def kill_when(p: subprocess.Popen, ready, timeout: float = 300.0) -> bool | str:
    """SIGKILL ``p`` as soon as ``ready()``: True; if it ended first, what it said."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if p.poll() is not None:
            _, err = p.communicate()
            return f"exit {p.returncode}: {err.strip()[-600:]}"
        if ready():
            os.kill(p.pid, signal.SIGKILL)
            p.communicate()
            return True
        time.sleep(0.02)
    os.kill(p.pid, signal.SIGKILL)
    p.communicate()
    raise AssertionError("the run never reached the point to kill it at")


def bad_entries(cache: Path) -> list[str]:
    from validation.store import verify

    return [str(e) for kind in cache.iterdir() for e in kind.iterdir()
            if not e.name.startswith(".") and not verify(e)]


def run_all(tmp: Path) -> dict:
    """The killed-and-restarted run and the uninterrupted one in ``tmp``, and what was seen
    between: folders as strings, lists of paths as lists of strings."""
    tmp.mkdir(parents=True, exist_ok=True)
    cache = tmp / "cache"
    cfg = tmp / "m.toml"
    cfg.write_text(CONFIG.format(cache=cache))
    out_k, out_u = tmp / "killed", tmp / "uninterrupted"
    seen: dict[str, object] = {"cfg": str(cfg), "killed": str(out_k),
                               "uninterrupted": str(out_u)}

    p = start(cfg, out_k)  # 1. killed while the NeRF trains
    seen["killed_in_training"] = kill_when(p, lambda: any((cache / "nerf").glob(".*.partial")))
    seen["bad_after_training_kill"] = bad_entries(cache)
    seen["nerf_entries_after_training_kill"] = [
        str(e) for e in (cache / "nerf").iterdir() if not e.name.startswith(".")]

    p = start(cfg, out_k)  # 2. restarted, killed after its first finished cell
    seen["killed_after_cell"] = kill_when(
        p, lambda: len(list((out_k / "cells").glob("*.json"))) >= 1)
    seen["cells_saved"] = len(list((out_k / "cells").glob("*.json")))
    seen["csv_after_kill"] = (out_k / "metrics.csv").exists()
    seen["bad_after_cell_kill"] = bad_entries(cache)
    seen["partials_left"] = [str(e) for e in (cache / "nerf").glob(".*.partial")]

    finish(cfg, out_k)  # 3. restarted to the end
    finish(cfg, out_u)
    seen["bad_at_end"] = bad_entries(cache)
    return seen
