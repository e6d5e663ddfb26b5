"""What the whole test run shares: how idle threads wait, the ``slow`` marker's rule for the
browser tests, one trained NeRF per scene and recipe, built once per run, and the fixtures of
the helper modules (``kernel_history`` from tests/drjit_history.py, ``fake_nerf`` from
tests/fake_nerf.py). No test module imports another (tests/test_imports.py).

Idle threads: OpenMP (torch's and numba's ``omp`` threading layer) spins a waiting thread for
a while by default. With two xdist workers on two cores, each with two threads, and the
subprocesses the tests start, the spinning threads take the cores from the ones with work:
two concurrent runs of ``test_nerf_geometry_march.py`` and ``test_nerf_visibility.py``
(numba kernels cached) took 23.3 s of CPU and 41.5 s each, against 2.7 s and 6.1 s with
``OMP_WAIT_POLICY=PASSIVE``, other jobs running beside them. It only changes how a thread waits,
not what is computed. Set here, before any worker or subprocess loads an OpenMP runtime (they
inherit it); a value already in the environment wins.

Shared NeRFs: `trained_nerf` renders a Mitsuba dataset and trains a NeRF on it once per run
for each (scene, recipe), in a folder of the run's temporary directory that every xdist
worker of the run sees, under a file lock (the first worker to need it builds it, the
others wait for it and load it). `tiny_runs` does the same for the tiny matrix's runs
(tests/tiny_matrix.py), which the SIGKILL tests and the browser's matrix report share.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import pytest  # noqa: E402 (after the environment above)
from drjit_history import kernel_history  # noqa: E402, F401 (a fixture for every test)
from fake_nerf import fake_nerf  # noqa: E402, F401 (the stand-in ``nerf`` package)

# Module fixtures whose tests are all `slow` by the marker's definition (pyproject.toml):
# the browser (tests/test_browser.py, whose own marks miss three of its tests), Mitsuba
# datasets above 64 px (test_relight_fit's truth_data: 30 views at 100 px), a pipeline run or
# a benchmark built through the command line (about 10 s each with numba's kernels cached).
SLOW_FIXTURES = {"browser", "matrix_report", "score_report", "benchmark_report",
                 "truth_data", "one_run", "fit_run", "bench", "tiny_runs"}
# Slow tests in files that do not import pytest: two fresh processes that relight (5 s).
SLOW_TESTS = {"tests/test_relight_cache.py::test_every_method_kernel_loads_from_the_cache"}


# The files xdist hands out first (`make test` keeps this order: --no-loadscope-reorder), the
# longest first so that the two workers finish together (longest processing time first); every
# other file follows in collection order. Seconds each in a clean-clone `make test` (cold
# caches): 62, 55, 44, 42, 30, 26, 25, 25, 24, 24, 21, 20. tests/test_validation_thresholds.py
# comes late: it shares the runs test_browser.py makes (`tiny_runs`), so it finds them made.
FIRST = ("test_relight_fit.py", "test_browser.py", "test_nerf_shadow_front.py",
         "test_relight_shapes.py", "test_relight_closed_form.py", "test_validation_pipeline.py",
         "test_relight_priors.py", "test_relight_cache.py", "test_sources.py",
         "test_validation_units.py", "test_relight_cli.py", "test_sweeps_degenerate.py")
LAST = ("test_validation_thresholds.py",)


def _rank(item) -> int:
    name = item.path.name
    if name in FIRST:
        return FIRST.index(name)
    return len(FIRST) + 1 if name in LAST else len(FIRST)


def pytest_collection_modifyitems(config, items):
    items.sort(key=_rank)  # stable: a file's tests keep their order
    for item in items:
        if (SLOW_FIXTURES & set(getattr(item, "fixturenames", ()))
                or item.nodeid.split("[")[0] in SLOW_TESTS):
            item.add_marker(pytest.mark.slow)


def run_shared_dir(tmp_path_factory) -> Path:
    """A folder of this run that every xdist worker shares (each worker's own base temp is
    ``<run>/popen-gwN``; without xdist, the run's base temp)."""
    base = tmp_path_factory.getbasetemp()
    root = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    return root / "shared"


def _build_nerf(folder: Path, scene, views: int, res: int, k: int, seed: int, steps: int,
                config: dict, extras: bool) -> None:
    import nerf
    from reference.dataset import write_dataset

    write_dataset(scene, folder / "data", views=views, res=res, seed=seed, k=k, extras=extras)
    stats = nerf.train(folder / "data", folder / "m.pt", budget_s=None, steps=steps,
                       seed=seed, config=config, progress=False)
    (folder / "stats.json").write_text(json.dumps(stats, default=str))


@pytest.fixture(scope="session")
def trained_nerf(tmp_path_factory):
    """``get(scene, *, views, res, steps, config, seed=0, k=2, extras=True)`` ->
    ``(folder, stats)``: the folder holds ``data/`` (the Mitsuba dataset,
    `reference.dataset.write_dataset`) and ``m.pt`` (`nerf.train` for ``steps`` steps, no
    time budget); ``stats`` is what training returned (JSON round trip). Built once per run
    for each scene and recipe."""
    from validation.store import key_hash, locked

    shared = run_shared_dir(tmp_path_factory) / "nerf"

    def get(scene, *, views: int, res: int, steps: int, config: dict, seed: int = 0,
            k: int = 2, extras: bool = True) -> tuple[Path, dict]:
        recipe = {"scene": scene.to_dict(), "views": views, "res": res, "k": k, "seed": seed,
                  "steps": steps, "config": config, "extras": extras}
        folder = shared / key_hash(recipe)
        done = folder / "stats.json"
        with locked(shared / f".{folder.name}.lock"):
            if not done.exists():
                shutil.rmtree(folder, ignore_errors=True)  # a build that failed half-way
                _build_nerf(folder, scene, views, res, k, seed, steps, config, extras)
        return folder, json.loads(done.read_text())

    return get


@pytest.fixture(scope="session")
def tiny_runs(tmp_path_factory) -> dict:
    """`tiny_matrix.run_all`'s folders and what it saw, run once per test run."""
    from tiny_matrix import run_all

    from validation.store import locked

    folder = run_shared_dir(tmp_path_factory) / "tiny"
    done = folder / "seen.json"
    with locked(folder.parent / ".tiny.lock"):
        if not done.exists():
            shutil.rmtree(folder, ignore_errors=True)  # a build that failed half-way
            seen = run_all(folder)
            done.write_text(json.dumps(seen))
    return json.loads(done.read_text())
