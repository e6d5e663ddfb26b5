"""`run_matrix.py` killed with SIGKILL and started again (slow).

One run is killed while its NeRF trains (a fresh cache: every entry left verifies, the partial
build is no entry), started again and killed after its first finished cell, then started
again to the end: it skips the saved cells and ends with exactly the metrics (PSNR, SSIM,
max-abs error) of an uninterrupted run. Both use the NeRF the first restart trained (the
cache), so they agree bit for bit however many steps the wall-clock budget allowed.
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
budget_s = 5
[training.nerf]
res = 32
coarse_levels = 1
upsample_at = [0.3]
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
    out_k, out_u = tmp_path / "killed", tmp_path / "uninterrupted"

    # 1. killed while the NeRF trains: no entry but verified ones, no half-built checkpoint
    p = _start(cfg, out_k)
    killed = _kill_when(p, lambda: any((cache / "nerf").glob(".*.partial")))
    assert killed, "the run finished before it could be killed in training"
    _entries_verify(cache)
    assert not [e for e in (cache / "nerf").iterdir() if not e.name.startswith(".")]

    # 2. restarted, killed again after its first finished cell
    p = _start(cfg, out_k)
    killed = _kill_when(p, lambda: len(list((out_k / "cells").glob("*.json"))) >= 1)
    assert killed, "the run finished before it could be killed after its first cell"
    n_saved = len(list((out_k / "cells").glob("*.json")))
    assert 1 <= n_saved < 6 and not (out_k / "metrics.csv").exists()
    _entries_verify(cache)
    assert not list((cache / "nerf").glob(".*.partial")), "stale partial build kept"

    # 3. restarted to the end, against an uninterrupted run on the same (cached) NeRF
    _finish(cfg, out_k)
    _finish(cfg, out_u)
    assert _metrics(out_k) == _metrics(out_u)
    _entries_verify(cache)
