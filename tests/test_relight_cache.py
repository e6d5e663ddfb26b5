"""The one pixel loop, bound per method, is loaded from numba's disk cache by a new process.

`relight.methods.base.bind` compiles the loop once per method under a name of its own; a
closure or a dispatcher argument would miss the cache in every new process (measured, see
that module). Two fresh processes relight with every method and supersample 1 and 2: the
second must find every kernel in the cache and compile none. A process that loads a kernel
from the cache computes the same bits as the process that compiled it (`relight.jit`).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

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


# Relight with every method's k > 1 kernel in float64 (the analytic and oracle rows' dtype),
# then the twin: approx's sample bound under `relight.jit.KERNEL` (every fast-math flag).
# Saves the images and each kernel's cache hits and misses. Four compiles: the float32 kernels
# and k = 1 share the same options and template, and
# `test_every_method_kernel_loads_from_the_cache` loads them from the cache.
BITS = """
import dataclasses, json, sys, numpy as np, relight
from core.cameras import Camera, look_at
from relight.api import allocate
from relight.jit import KERNEL
from relight.methods.approx import METHOD as APPROX
from relight.methods.base import _BOUND
from relight.params import ANALYTIC
scene = relight.load_scene("scenes/default.toml")
cam = Camera(look_at((2.8, -2.0, 2.2)), 96, 80)
o, d = cam.rays(2, dtype=np.float64)
out = {}
for m in ("exact", "approx", "stylized"):
    r = relight.relight(scene, o, d, method=m, supersample=2)
    out.update({f"{m}_{c}": v for c, v in r.items()})
twin = dataclasses.replace(APPROX, name="approx_every_flag", options=KERNEL)
res = allocate(80, 96, np.float64)
twin.run(scene, o, d, {}, ANALYTIC, 2, res)
out.update({f"twin_{c}": v for c, v in res.items()})
np.savez(sys.argv[1], **out)
print(json.dumps({f.__name__: [sum(f.stats.cache_hits.values()),
                               sum(f.stats.cache_misses.values())] for f in _BOUND.values()}))
"""


@pytest.fixture(scope="module")
def compiled_and_loaded(tmp_path_factory):
    """The images of `BITS` from a process that compiles every kernel into an empty cache and
    from a second one that loads them all from it, with each process's hits and misses."""
    import os

    tmp = tmp_path_factory.mktemp("relight_bits")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp / "numba")}
    runs = []
    for name in ("compiled", "loaded"):
        r = subprocess.run([sys.executable, "-c", BITS, str(tmp / f"{name}.npz")],
                           capture_output=True, text=True, cwd=ROOT, env=env, timeout=900)
        assert r.returncode == 0, r.stderr
        with np.load(tmp / f"{name}.npz") as z:
            runs.append(({c: z[c] for c in z.files},
                         json.loads(r.stdout.strip().splitlines()[-1])))
    return runs


def differing(a: dict, b: dict) -> dict[str, int]:
    """Array name -> how many bytes of ``a``'s and ``b``'s arrays of that name differ."""
    assert a.keys() == b.keys()
    out = {n: int(np.count_nonzero(a[n].view(np.uint8) != b[n].view(np.uint8))) for n in a}
    return {n: c for n, c in out.items() if c}


@pytest.mark.slow
def test_a_kernel_loaded_from_the_cache_computes_the_bits_it_compiled_to(compiled_and_loaded):
    (first, first_stats), (second, second_stats) = compiled_and_loaded
    assert all(hits == 0 and misses >= 1 for hits, misses in first_stats.values()), first_stats
    assert all(hits >= 1 and misses == 0 for hits, misses in second_stats.values()), second_stats
    assert len(first_stats) == 4  # 3 methods (k > 1), the twin
    names = [n for n in first if not n.startswith("twin_")]
    assert len(names) == 3 * 6
    assert {n.split("_")[0] for n in names} == {"exact", "approx", "stylized"}
    assert differing({n: first[n] for n in names}, {n: second[n] for n in names}) == {}


@pytest.mark.slow
def test_the_twin_with_every_fast_math_flag_gets_other_bits(compiled_and_loaded):
    """The test above can fail: approx's sample under every fast-math flag computes other
    bits than approx's own options in some pixels of its diffuse, specular, composite and
    shadow, and the same comparison finds them (in the compiling process and in the loading
    one). Compiled serially (`core.threads`), the twin too gives one set of bits whether it
    was compiled or loaded."""
    (first, _), (second, _) = compiled_and_loaded
    comps = [n[len("twin_"):] for n in first if n.startswith("twin_")]
    for run in (first, second):
        diff = differing({c: run[f"approx_{c}"] for c in comps},
                         {c: run[f"twin_{c}"] for c in comps})
        assert diff and set(diff) <= {"diffuse", "specular", "composite", "shadow"}, diff
    twin = [n for n in first if n.startswith("twin_")]
    assert differing({n: first[n] for n in twin}, {n: second[n] for n in twin}) == {}
