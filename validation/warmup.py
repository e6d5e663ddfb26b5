"""Compile relight's kernels in a child process while the NeRF trains.

`relight`'s methods are numba kernels cached on disk (``cache=True``); on a fresh checkout the
first call of each compiles it, which takes tens of seconds on a small machine. The matrix
starts this child before building its NeRF, so the compilation overlaps the (wall-clock
budgeted) training and the matrix then loads the compiled kernels from numba's cache.
The child dies with its parent (Linux ``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parent.parent


def _die_with_parent() -> None:  # pragma: no cover - runs in the child
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def start(methods: tuple[str, ...]) -> subprocess.Popen | None:
    """Start compiling ``methods`` (analytic and depth geometry) in a child; None if it
    cannot start."""
    try:
        return subprocess.Popen([sys.executable, "-m", "validation.warmup", *methods],
                                cwd=REPO_ROOT, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True,
                                preexec_fn=_die_with_parent)
    except OSError:
        return None


def wait(child: subprocess.Popen | None, timeout: float = 600.0) -> str | None:
    """Wait for the child; None if it compiled, else why not (a failed or slow warm-up only
    means the matrix compiles the kernels itself)."""
    if child is None:
        return "not started"
    try:
        _, err = child.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        child.kill()
        child.communicate()
        return f"timed out after {timeout:g} s"
    if child.returncode != 0:
        tail = (err or "").strip().splitlines()[-1:] or ["no message"]
        return f"exit {child.returncode}: {tail[0]}"
    return None


def compile_kernels(methods: list[str]) -> None:
    """Call every method once on 8x8 pixels at supersample 2, without and with depth, with
    the argument types the matrix uses (float64 rays, depth and opacity)."""
    import numpy as np

    import relight
    from core.cameras import Camera, look_at
    from core.scene import Scene

    cam = Camera(look_at((3.0, -2.0, 2.0)), 8, 8)
    o, d = cam.rays(2)
    depth = np.full(o.shape[:2], 4.0)
    for m in methods:
        relight.relight(Scene(), o, d, method=m, supersample=2)
        relight.relight(Scene(), o, d, method=m, supersample=2, depth=depth,
                        opacity=np.ones_like(depth))


if __name__ == "__main__":
    compile_kernels(sys.argv[1:])
