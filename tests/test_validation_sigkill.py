"""`run_matrix.py` killed with SIGKILL and started again (slow).

1. Killed while the NeRF trains (a fresh cache): every cache entry left verifies, the partial
   build is not an entry, and the restarted run finishes.
2. Killed after its first finished cell: the restarted run skips the saved cells and ends
   with exactly the metrics (PSNR, SSIM, max-abs error) of an uninterrupted run.
All runs after the first kill use the NeRF its restart trained (the cache), so they agree bit
for bit however many steps the wall-clock budget allowed.
"""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from validation.cache import verify

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "validation" / "run_matrix.py"

CONFIG = """
[matrix]
resolution = 24
supersample = 2
views = 1
grid_cells = 1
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
views = 12
resolution = 24
budget_s = 8
[speed]
spp = [1]
[sweeps]
enabled = false
"""


def _start(cfg: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(SCRIPT), "--config", str(cfg), "--out",
                             str(out), "--no-progress"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _finish(cfg: Path, out: Path) -> None:
    p = _start(cfg, out)
    _, err = p.communicate(timeout=600)
    assert p.returncode == 0, err[-2000:]


def _kill_when(p: subprocess.Popen, ready, timeout: float = 300.0) -> bool:
    """SIGKILL ``p`` as soon as ``ready()``; False if it ended first."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if p.poll() is not None:
            return False
        if ready():
            os.kill(p.pid, signal.SIGKILL)
            p.communicate()
            return True
        time.sleep(0.02)
    os.kill(p.pid, signal.SIGKILL)
    p.communicate()
    raise AssertionError("the run never reached the point to kill it at")


def _metrics(out: Path) -> list[tuple]:
    with open(out / "metrics.csv") as f:
        return sorted((r["light"], r["colour"], r["view"], r["method"], r["geometry"],
                       r["component"], r["region"], r["psnr"], r["ssim"], r["max_abs_err"])
                      for r in csv.DictReader(f))


def _entries_verify(cache: Path) -> None:
    for kind in cache.iterdir():
        for entry in kind.iterdir():
            if not entry.name.startswith("."):
                assert verify(entry), f"corrupt cache entry {entry}"


@pytest.mark.slow
def test_sigkill_and_restart(tmp_path):
    cache = tmp_path / "cache"
    cfg = tmp_path / "m.toml"
    cfg.write_text(CONFIG.format(cache=cache))

    # 1. kill during NeRF training
    out_a = tmp_path / "a"
    p = _start(cfg, out_a)
    killed = _kill_when(p, lambda: any((cache / "nerf").glob(".*.partial")))
    assert killed, "the run finished before it could be killed in training"
    _entries_verify(cache)
    assert not [e for e in (cache / "nerf").iterdir() if not e.name.startswith(".")]
    _finish(cfg, out_a)
    _entries_verify(cache)
    assert not list((cache / "nerf").glob(".*.partial")), "stale partial build kept"

    # 2. an uninterrupted run and a run killed after its first cell, restarted
    out_u, out_k = tmp_path / "u", tmp_path / "k"
    _finish(cfg, out_u)
    p = _start(cfg, out_k)
    killed = _kill_when(p, lambda: len(list((out_k / "cells").glob("*.json"))) >= 1)
    assert killed, "the run finished before it could be killed after its first cell"
    n_saved = len(list((out_k / "cells").glob("*.json")))
    assert 1 <= n_saved < 6 and not (out_k / "metrics.csv").exists()
    _finish(cfg, out_k)
    assert _metrics(out_k) == _metrics(out_u)
    assert _metrics(out_a) == _metrics(out_u)  # the same cached NeRF
    _entries_verify(cache)
