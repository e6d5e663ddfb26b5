"""The NeRF sources of a run, each trained and then fitted in its own process, concurrently.

The sources (``nerf``, ``nerf+depth``) share one dataset and nothing else: after the dataset
is built here (`validation.training.get_nerf` builds it once, under its cache lock), the
first source that is not cached trains in this process and every other one in a child
process of its own (``spawn``, one torch thread each: `nerf.train.set_threads`), so on the
project's 2-core machine two NeRFs take the wall time of one. Each process goes on to its
source's scene fit (`validation.recovery.get_fit`, ``[fit]``) as soon as its NeRF is done.

Every build still goes through `validation.cache.Cache.get_or_build`, so the per-key locks
hold as before: another run (or process) asking for the same entry waits and then reads it.
Training is the same code with the same seed and step count in whichever process, so the
weights are bitwise the ones a sequential run gives (``tests/test_sources.py``).
``parallel=False`` runs everything here, one source after the other.

    build_sources(cfg, base, backend, sources) -> ({source: TrainedNerf},
                                                  {source: Fitted}, {stage: seconds})
"""

from __future__ import annotations

import multiprocessing
import time

from core.scene import Scene
from validation.backend import Backend, RealBackend, die_with_parent
from validation.config import MatrixConfig
from validation.recovery import Fitted, get_fit
from validation.training import TrainedNerf, get_dataset, get_nerf, is_cached


def _fit_wanted(cfg: MatrixConfig, base: Scene, backend: Backend, t: TrainedNerf) -> bool:
    """True if `validation.recovery.run_fits` fits ``t`` (the checks it makes first)."""
    return (cfg.fit.enabled and base.is_single_sphere and
            backend.has_labels(backend.load_nerf(t.checkpoint)))


def build_source(cfg: MatrixConfig, base: Scene, backend: Backend, source: str,
                 log=print) -> tuple[TrainedNerf, Fitted | None, dict[str, float]]:
    """One source, cached or built: its NeRF, then its fit where [fit] asks for one, and
    the seconds of each (``train_<source>_s``, ``fit_<source>_s``)."""
    t = get_nerf(cfg, base, backend, log=log, source=source)
    stages = {f"train_{source}_s": t.train_s}
    fit = None
    if _fit_wanted(cfg, base, backend, t):
        t0 = time.perf_counter()
        fit = get_fit(cfg, base, backend, t, log)
        stages[f"fit_{source}_s"] = time.perf_counter() - t0
    return t, fit, stages


def _child(conn, cfg: MatrixConfig, base: Scene, source: str) -> None:
    """`build_source` in a child process (no progress bar: the parent draws its own); sends
    ("ok", result) or ("error", exception) down ``conn``."""
    die_with_parent()
    try:
        res = build_source(cfg, base, RealBackend(progress=False), source,
                           log=lambda msg: print(f"[{source}] {msg}", flush=True))
        conn.send(("ok", res))
    except BaseException as e:  # noqa: BLE001 - the parent raises it
        conn.send(("error", e))
        raise
    finally:
        conn.close()


def _start(cfg: MatrixConfig, base: Scene, source: str):
    """A started child building ``source``, and the end of its pipe this process reads."""
    ctx = multiprocessing.get_context("spawn")
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(send, cfg, base, source), daemon=True,
                       name=f"build-{source}")
    proc.start()
    send.close()  # this process keeps only the reading end: EOF when the child is gone
    return proc, recv


def _result(proc, recv, source: str):
    """What the child sent; its exception raised here, or a RuntimeError if it died."""
    try:
        status, value = recv.recv()
    except EOFError:
        proc.join()
        raise RuntimeError(f"the process building {source} died (exit {proc.exitcode}) "
                           f"before it sent its result") from None
    finally:
        recv.close()
    proc.join()
    if status == "error":
        raise value
    return value


def build_sources(cfg: MatrixConfig, base: Scene, backend: Backend, sources: list[str],
                  log=print, parallel: bool | None = None
                  ) -> tuple[dict[str, TrainedNerf], dict[str, Fitted], dict[str, float]]:
    """Every source's NeRF and fit (see the module docstring), and the stage seconds:
    ``dataset_build_s``, ``train_<source>_s``, ``fit_<source>_s``. ``parallel`` None:
    child processes only for a `RealBackend` (a test's fake backend lives here)."""
    if parallel is None:
        parallel = isinstance(backend, RealBackend)
    trained: dict[str, TrainedNerf] = {}
    fits: dict[str, Fitted] = {}
    stages: dict[str, float] = {}
    if not sources:
        return trained, fits, stages
    todo = [s for s in sources if not is_cached(cfg, base, backend, s)]
    # the shared dataset first, here: no child builds it (and this process's renderer has
    # its kernels compiled)
    stages["dataset_build_s"] = get_dataset(cfg, base, backend, log)[1] if todo else 0.0
    here = todo[0] if todo else None
    results: dict[str, tuple[TrainedNerf, Fitted | None, dict[str, float]]] = {}
    children = {}
    try:
        if parallel:
            children = {s: _start(cfg, base, s) for s in todo if s != here}
        for s in [here, *sources]:  # this process's own first, then what is left
            if s is not None and s not in children and s not in results:
                results[s] = build_source(cfg, base, backend, s, log)
        for s in list(children):
            results[s] = _result(*children.pop(s), s)
    finally:  # an error here: the other builds stop (their partial entries are removed
        for proc, recv in children.values():  # by the next build of the same key)
            proc.terminate()
            proc.join()
            recv.close()
    for s in sources:  # in the order asked, whichever process built them
        t, f, st = results[s]
        trained[s] = t
        if f is not None:
            fits[s] = f
        stages.update(st)
    return trained, fits, stages
