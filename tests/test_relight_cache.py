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


def test_writable_and_read_only_inputs_share_one_kernel_variant():
    """numba types a read-only array apart from a writable one; the kernels get read-only
    views (`relight.arrays.readonly`), so camera rays (read-only), a caller's own copies and
    torch tensors (writable), with or without a depth map, compile one variant per dtype."""
    import numpy as np
    import torch
    from numba import njit

    import relight
    from core.cameras import Camera, look_at
    from reference import closed_form
    from relight.methods.base import _BOUND

    scene = relight.load_scene(ROOT / "scenes" / "default.toml")
    o, d = Camera(look_at((2.8, -2.0, 2.2)), 8, 6).rays(1, dtype=np.float32)
    depth = closed_form.shade_rays(scene, o.astype(np.float64), d.astype(np.float64))[
        "depth"].astype(np.float32)
    ro = [a.copy() for a in (o, d, depth)]
    for a in ro:
        a.flags.writeable = False
    relight.relight(scene, o, d)
    (kernel,) = [f for f in _BOUND.values() if f.__name__.startswith("pixels1_exact")]
    seen = set(kernel.signatures)
    for rays in [(o.copy(), d.copy()), tuple(ro[:2]), (torch.from_numpy(o.copy()),
                                                       torch.from_numpy(d.copy()))]:
        relight.relight(scene, *rays)
        for dm in (depth, ro[2]):  # writable, read-only
            relight.relight(scene, *rays, depth=dm)
    assert set(kernel.signatures) == seen, set(kernel.signatures) - seen

    # the twin: without the views, a read-only and a writable argument are two variants
    @njit
    def first(a):
        return a[0]

    first(ro[0].reshape(-1))
    first(o.copy().reshape(-1))
    assert len(first.signatures) == 2
