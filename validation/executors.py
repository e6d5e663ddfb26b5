"""Run cells serially or on Dask (``--workers N``, ``--scheduler ADDRESS``); resume from the
store.

A `Spec` is the picklable recipe of an evaluation `Context` (backend settings, base scene,
NeRF checkpoints, work folders, run key); each process builds its context once
(`context`) and keeps it for every cell it runs. `run_cell` evaluates one cell, or loads it
when a previous run saved it, and saves it (atomically) where it ran. `run_cells` runs a list
in one of three ways with one progress bar:

- serial (the default): in this process, in order;
- ``workers = N``: a local Dask cluster of N single-threaded worker processes on 127.0.0.1,
  stopped at the end;
- ``scheduler = ADDRESS``: an existing cluster (`dask scheduler` + `dask worker`, started
  from the repository root so that ``validation`` imports, and sharing this file system).

A worker killed mid-cell loses only that cell: Dask runs it again on another worker, and what
it saved before (geometry, cache entries) is either complete or absent. The documents come
back in the order of ``cells`` whichever way they ran, so the outputs are the same.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from core.scene import Scene
from validation.backend import Backend
from validation.cases import Cell
from validation.evaluate import Context, evaluate
from validation.geometry import Geometry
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
    train_albedo: tuple[float, float, float]
    threads: int = 0  # per-process compute threads (0: leave as they are)
    models: dict[str, Any] = field(default_factory=dict, compare=False)  # preloaded


_CONTEXTS: dict[tuple[str, int], Context] = {}


def context(spec: Spec) -> Context:
    """This process's evaluation context for ``spec`` (built on first use; one per run key
    and backend object)."""
    key = (spec.run_key, id(spec.backend))
    ctx = _CONTEXTS.get(key)
    if ctx is None:
        b = spec.backend
        if spec.threads and hasattr(b, "set_threads"):
            b.set_threads(spec.threads)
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
    from validation.outputs.images import save_cell_images

    def save(cell, truth, relit, nerf_rgb):
        save_cell_images(Path(spec.images) / cell.name, truth, relit, nerf_rgb)
    return save


def run_cell(spec: Spec, cell: Cell, folder: str) -> dict[str, Any]:
    """The saved document of ``cell`` under ``folder``, evaluating it first if absent."""
    store = JsonStore(folder, spec.run_key)
    doc = store.load(cell.name)
    if doc is None:
        doc = evaluate(cell, context(spec), _save_images(spec) if cell.grid else None)
        doc["cell"] = cell.name
        doc["grid"] = cell.grid
        doc["worker"] = os.getpid()
        store.save(cell.name, doc)
    return doc


def interleave_views(cells: list[Cell]) -> list[Cell]:
    """The cells in the order workers should start them: the first cell of every view, then
    the second of every view, ... so that concurrent workers build different views'
    geometry instead of waiting on one view's lock."""
    by_view: dict[tuple, list[Cell]] = {}
    for c in cells:
        by_view.setdefault((c.camera.name, c.camera.w, c.k), []).append(c)
    queues = list(by_view.values())
    out = []
    for i in range(max((len(q) for q in queues), default=0)):
        out += [q[i] for q in queues if i < len(q)]
    return out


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

        spec_f = client.scatter(spec, broadcast=True)
        futures = {client.submit(run_cell, spec_f, c, str(folder), pure=False,
                                 priority=-rank, key=f"{desc}-{spec.run_key}-{c.name}"): c
                   for rank, c in enumerate(interleave_views(todo))}
        for fut in as_completed(futures):
            c = futures[fut]
            docs[c.name] = fut.result()
            bar.set_postfix_str(c.name)
            bar.update(1)
    bar.close()
    return [docs[c.name] for c in cells]  # type: ignore[misc]
