"""Run cells serially or on Dask (``--workers N``, ``--scheduler ADDRESS``); resume from the
store.

A `Spec` is the picklable recipe of an evaluation `Context` (backend settings, base scene,
NeRF checkpoints, work folders, run key), built once per process (`context`). `run_cell`
evaluates one cell, or loads it when a previous run saved it, and saves it (atomically) where
it ran. `run_cells` runs a list in one of three ways with one progress bar:

- serial (the default): in this process, in order;
- ``workers = N``: a local Dask cluster of N one-thread workers (127.0.0.1), stopped at the end;
- ``scheduler = ADDRESS``: an existing cluster (`dask scheduler` + `dask worker`, started
  from the repository root so that ``validation`` imports, and sharing this file system).

On Dask the cells of one view and light (the matrix's colours) are one task (`cell_groups`:
what a colour does not change is measured once, as serially). Each view's geometry per source
(a NeRF render, the run's costliest step) is its own task, built once by one worker before the
cells, which load it from the work folder (only small dicts travel). Each worker takes its
host's share of the cores for numba, Dr.Jit and torch (`host_threads`): the nanny's
OMP_NUM_THREADS=1 alone would leave numba and Dr.Jit one thread per core in every worker.

A worker killed mid-cell loses only the cells it had not saved: Dask runs their group again
on another worker (the saved ones load), and what it saved before (geometry, cache entries)
is either complete or absent. The documents come back in the order of ``cells`` whichever
way they ran, so the outputs are the same.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from core.scene import Scene
from validation.backend import Backend
from validation.cases import Cell
from validation.evaluate import Context, Geometry, evaluate
from validation.store import JsonStore


@dataclass(frozen=True)
class Spec:
    backend: Backend
    base: Scene
    checkpoints: dict[str, str]  # NeRF source -> checkpoint path
    work: str  # per-view geometry folder
    images: str | None  # report images folder (None: none)
    run_key: str
    train_light: tuple[float, float, float]
    train_albedo: tuple[tuple[float, float, float], ...]  # every object's (objects.materials)
    threads: int = 0  # per-process compute threads (0: leave as they are)
    host_threads: dict[str, int] = field(default_factory=dict, compare=False)  # Dask
    models: dict[str, Any] = field(default_factory=dict, compare=False)  # preloaded


_CONTEXTS: dict[tuple[str, int], Context] = {}
_THREADS: dict[str, int] = {}  # {"n": compute threads this process was set to}


def set_threads(backend: Backend, n: int) -> None:
    """Give this process ``n`` compute threads (numba, Dr.Jit, torch) once; 0 leaves them.
    Dask's nanny starts workers with OMP_NUM_THREADS=1 (torch single-threaded) while numba
    and Dr.Jit still take every core: each worker gets its share of the host instead."""
    if n and _THREADS.get("n") != n and hasattr(backend, "set_threads"):
        backend.set_threads(n)
        _THREADS["n"] = n


def context(spec: Spec) -> Context:
    """This process's evaluation context for ``spec`` (built on first use; one per run key
    and backend object)."""
    key = (spec.run_key, id(spec.backend))
    ctx = _CONTEXTS.get(key)
    if ctx is None:
        b = spec.backend
        set_threads(b, _threads(spec))
        models = {s: spec.models.get(s) or b.load_nerf(Path(p))
                  for s, p in spec.checkpoints.items()}
        geo = Geometry(b, b.reference(spec.base), models, Path(spec.work), spec.run_key)
        ctx = Context(b, geo.ref, geo, spec.train_light, spec.train_albedo)
        _CONTEXTS.clear()  # one run at a time per process
        _CONTEXTS[key] = ctx
    return ctx


def _save_images(spec: Spec):
    if spec.images is None:
        return None
    from validation.outputs.gallery import save_cell_images

    def save(cell, truth, relit, nerf_rgb):
        save_cell_images(Path(spec.images) / cell.name, truth, relit, nerf_rgb)
    return save


def run_cell(spec: Spec, cell: Cell, folder: str, *after: Any) -> dict[str, Any]:
    """The saved document of ``cell`` under ``folder``, evaluating it first if absent
    (``after``: what Dask ran first, its view's geometry; unused).
    ``doc["process"]``: where and when it ran (pid, wall-clock start/end, seconds spent
    building this process's context first, compute threads)."""
    store = JsonStore(folder, spec.run_key)
    doc = store.load(cell.name)
    if doc is None:
        start = time.time()
        t0 = time.perf_counter()
        ctx = context(spec)
        ctx_s = time.perf_counter() - t0
        doc = evaluate(cell, ctx, _save_images(spec) if cell.grid else None)
        doc["cell"] = cell.name
        doc["grid"] = cell.grid
        doc["worker"] = os.getpid()
        doc["process"] = {"pid": os.getpid(), "start": start, "end": time.time(),
                          "context_s": ctx_s, "threads": _THREADS.get("n", 0)}
        store.save(cell.name, doc)
    return doc


def run_group(spec: Spec, cells: list[Cell], folder: str, *after: Any) -> list[dict[str, Any]]:
    """`run_cell` for each of ``cells`` in order, in this process (``after``: unused, the
    geometry the group waited for). A killed worker loses only the cells it had not saved:
    Dask runs the group again and the saved ones are loaded."""
    return [run_cell(spec, c, folder) for c in cells]


def cell_groups(cells: list[Cell]) -> list[list[Cell]]:
    """``cells`` in order, in runs that share a view and a light (a matrix cell's colours):
    a colour changes neither the specular nor the shadow, so one process measures those
    once (`validation.metrics` reuses a measurement it has made) and traces prior
    ``none``'s shadow rays once (`validation.evaluate`); split over workers, each would
    redo them. Sweep cells are groups of one."""
    groups: list[list[Cell]] = []
    last = None
    for c in cells:
        key = ((c.camera.name, c.k, c.labels.get("light"), c.labels.get("view"))
               if c.kind == "matrix" else None)
        if key is not None and key == last:
            groups[-1].append(c)
        else:
            groups.append([c])
        last = key
    return groups


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _host(address: str) -> str:
    return address.rsplit(":", 1)[0]


def host_threads(client) -> dict[str, int]:
    """{worker address: compute threads}: each host's cores shared evenly among the task
    threads of its workers (at least 1)."""
    info = client.scheduler_info(n_workers=-1)["workers"]
    cores = client.run(_cores)
    per_host: Counter[str] = Counter()
    for a, w in info.items():
        per_host[_host(a)] += w.get("nthreads", 1)
    return {a: max(1, c // max(1, per_host[_host(a)])) for a, c in cores.items()}


def _threads(spec: Spec) -> int:
    """This process's compute threads: ``spec.threads``, else its host's share when it is
    a Dask worker (a worker the nanny restarts finds its host's value too), else 0."""
    if spec.threads or not spec.host_threads:
        return spec.threads
    try:
        from distributed import get_worker

        return spec.host_threads.get(_host(get_worker().address), 0)
    except (ImportError, ValueError):
        return 0


def geometry_jobs(cells: list[Cell]) -> dict[tuple, list[Cell]]:
    """{(view name, w, h, k, source): the cells that need it}: each view's geometry, one
    entry per source (``oracle``, each NeRF), in first-use order."""
    from validation.evaluate import _source

    jobs: dict[tuple, list[Cell]] = {}
    for c in cells:
        for src in dict.fromkeys(_source(x) for x in c.cases if x.geometry != "analytic"):
            jobs.setdefault((c.camera.name, c.camera.w, c.camera.h, c.k, src), []).append(c)
    return jobs


def build_geometry(spec: Spec, cell: Cell, source: str) -> dict[str, Any]:
    """Build (or find saved) ``source``'s maps of ``cell``'s view in this process, saved
    under the run's work folder for every worker: {"pid", "seconds"} (nothing big travels)."""
    t0 = time.perf_counter()
    context(spec).geometry.maps(cell.camera, cell.k, source)
    return {"pid": os.getpid(), "seconds": time.perf_counter() - t0}


# The serial run's children: relight's kernels in one, the metrics' and the NeRF's in the
# other, side by side while the NeRFs train, so that compiling is not left to one core once
# they are done.
CHILD_PARTS = (("relight",), ("metrics", "nerf"))


def warm_up(backend: Backend, methods: tuple[str, ...], parts: tuple[str, ...] | None = None,
            resolution: int | None = None) -> dict[str, Any]:
    """Import what cells need and compile (or load) their kernels in this process:
    ``backend.warm_up(methods, parts, resolution)`` where the backend has one (``parts``
    None: all; ``resolution``: the largest image side, None any). {"pid", "seconds"}."""
    t0 = time.perf_counter()
    hook = getattr(backend, "warm_up", None)
    if hook is not None:
        hook(tuple(methods), **({} if parts is None else {"parts": tuple(parts)}),
             resolution=resolution)
    return {"pid": os.getpid(), "seconds": time.perf_counter() - t0}


def start_warm_up(backend: Backend, methods: tuple[str, ...], client=None,
                  resolution: int | None = None) -> list[Any]:
    """`warm_up` started where the cells will run, ahead of them; returns its futures.
    On Dask (``client``): one task on every worker, each pinned to its worker (the cells
    submitted later queue behind it there). Serial: one child process per `CHILD_PARTS`
    entry (`core.children.Child`, dying with this process), whose kernels numba caches on
    disk for this process to load; the children that could not start are left out."""
    if client is not None:
        workers = list(client.scheduler_info(n_workers=-1)["workers"])
        return [client.submit(warm_up, backend, tuple(methods), workers=[w],
                              allow_other_workers=False, pure=False, key=f"warm-up-{w}-{i}")
                for i, w in enumerate(workers)]
    from core.children import Child

    children = []
    for part in CHILD_PARTS:
        try:
            children.append(Child(warm_up, (backend, tuple(methods), part, resolution),
                                  f"compiling {'+'.join(part)}"))
        except OSError:
            pass
    return children


def wait_warm_up(children: list[Any], timeout: float = 600.0) -> str | None:
    """None if every serial warm-up child (`start_warm_up`) compiled, else why not (the
    cells then compile what is missing themselves)."""
    if not children:
        return "not started"
    why = None
    t_end = time.monotonic() + timeout
    for child in children:
        try:
            child.result(max(0.0, t_end - time.monotonic()))
        except Exception as e:  # noqa: BLE001 - reported, and the cells compile instead
            why = why or f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
    return why


@contextlib.contextmanager
def dask_client(workers: int = 0, scheduler: str | None = None) -> Iterator[Any]:
    """None (serial), a client of a local cluster of ``workers`` processes, or of the
    cluster at ``scheduler``."""
    if not workers and not scheduler:
        yield None
        return
    from distributed import Client, LocalCluster

    if scheduler:
        with Client(scheduler, timeout="30s") as client:
            yield client
        return
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                      host="127.0.0.1", dashboard_address=None, silence_logs=40) as cluster, \
            Client(cluster) as client:
        yield client


def _value(x: Any) -> Any:
    """``x``: a task whose result is its argument (`run_cells`' spec)."""
    return x


def run_cells(cells: list[Cell], spec: Spec, folder: Path, client=None,
              progress: bool = True, desc: str = "matrix") -> list[dict[str, Any]]:
    """Every cell's document, in the order of ``cells``; saved ones are not run again."""
    from tqdm import tqdm

    store = JsonStore(folder, spec.run_key)
    docs: dict[str, dict[str, Any] | None] = {c.name: store.load(c.name) for c in cells}
    todo = [c for c in cells if docs[c.name] is None]
    bar = tqdm(total=len(cells), initial=len(cells) - len(todo), desc=desc, unit="cell",
               disable=not progress, leave=False)
    if client is None:
        for c in todo:
            bar.set_postfix_str(c.name)
            docs[c.name] = run_cell(spec, c, str(folder))
            bar.update(1)
    elif todo:
        from distributed import as_completed

        threads = host_threads(client)
        spec = replace(spec, host_threads={_host(a): n for a, n in threads.items()})
        # the spec as a task's result, not scattered data: a killed worker's copy is
        # recomputed from the task, where scattered data would be lost with it (Dask:
        # "caused the cluster to lose scattered data, which can't be recovered")
        spec_f = client.submit(_value, spec, pure=False, key=f"{desc}-{spec.run_key}-spec")
        # each view's geometry (the costliest part: a NeRF render per source) is one task,
        # run first, spread over the workers; a cell waits for its view's and then loads
        # them from the work folder
        geo = {}
        needs: dict[str, list[Any]] = {c.name: [] for c in todo}
        for rank, (job, users) in enumerate(geometry_jobs(todo).items()):
            geo[job] = client.submit(build_geometry, spec_f, users[0], job[-1], pure=False,
                                     priority=2 * len(todo) - rank,
                                     key=f"{desc}-{spec.run_key}-geo-{'-'.join(map(str, job))}")
            for c in users:
                needs[c.name].append(geo[job])
        groups = cell_groups(todo)
        futures = {client.submit(run_group, spec_f, g, str(folder),
                                 *dict.fromkeys(f for c in g for f in needs[c.name]),
                                 pure=False, priority=len(groups) - rank,
                                 key=f"{desc}-{spec.run_key}-{g[0].name}+{len(g)}"): g
                   for rank, g in enumerate(groups)}
        for fut in as_completed(futures):
            for c, doc in zip(futures[fut], fut.result(), strict=True):
                docs[c.name] = doc
                bar.set_postfix_str(c.name)
                bar.update(1)
    bar.close()
    return [docs[c.name] for c in cells]  # type: ignore[misc]
