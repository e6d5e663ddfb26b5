"""The one pixel loop, bound per method, is loaded from numba's disk cache by a new process.

`relight.methods.base.bind` compiles the loop once per method under a name of its own; a
closure or a dispatcher argument would miss the cache in every new process (measured, see
that module). Two fresh processes relight with every method and supersample 1 and 2: the
second must find every kernel in the cache and compile none.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

PROBE = """
import json, numpy as np, relight
from core.cameras import Camera, look_at
from relight.methods.base import _BOUND
cam = Camera(look_at((2.8, -2.0, 2.2)), 8, 6)
for k in (1, 2):
    o, d = cam.rays(k, dtype=np.float32)
    for m in ("exact", "approx", "stylized"):
        relight.relight(relight.load_scene("scenes/default.toml"), o, d, method=m,
                        supersample=k)
print(json.dumps({f.__name__: [sum(f.stats.cache_hits.values()),
                               sum(f.stats.cache_misses.values())] for f in _BOUND.values()}))
"""


def probe() -> dict[str, list[int]]:
    r = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                       cwd=ROOT, timeout=900)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_every_method_kernel_loads_from_the_cache():
    probe()  # compiles what is not cached yet
    second = probe()
    assert len(second) == 6, second  # 3 methods x (k = 1, k > 1)
    assert len({name.rsplit("_", 1)[0] for name in second}) == 6  # one cache name each
    for name, (hits, misses) in second.items():
        assert hits == 1 and misses == 0, (name, hits, misses)
