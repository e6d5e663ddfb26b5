"""The run's sources: its NeRFs and the scenes fitted from them, built once and cached.

NeRFs. Two sources share one dataset: ``nerf`` (photometric RGBA only, depth weight 0) and
``nerf+depth`` (the dataset's depth maps as supervision too, ``training.depth_weight``).
Both train to ``training.steps`` (a fixed step count, so a run gives the same NeRF every
time); ``training.budget_s`` is a cap, and `TrainedNerf.cap_hit` says when it cut training
short. Entries (`validation.store.Cache`) are keyed by everything that produced them (scene
under the training light, view count, resolution, seeds, steps, budget, NeRF options, and a
digest of the code of ``core``, ``reference`` and ``nerf``), verified on load, rebuilt if
they do not verify, and built once when several processes ask at the same time.

Fits (``[fit] enabled``). Each NeRF source whose checkpoint has a label head is fitted once:
`relight.fit.fit_scene` on ``fit.views`` training views of its RGBA dataset, with the
training light's intensity given (``fit.intensity``, default the scene file's: to the fit
albedo and intensity are one product, so DESIGN.md gives the intensity). The result is a
cache entry (kind ``fit``) keyed on the checkpoint's digest, the dataset's key, the fit
settings and the code; a run copies it into its folder as ``fit_<source>.toml`` (``+``
written ``_``). `recovery_block` scores it against the true scene under the training light
(`relight.fit.compare.recovery_errors`, each error beside its `TARGETS` entry): the
``recovery`` block of metrics.json, one per source, and the report's table. The cases that
relight the recovered scene are made in `validation.cases`.

Processes. After the shared dataset is built here, the first source that is not cached
trains in this process and every other one in a child process of its own (``spawn``, one
torch thread each: `nerf.train.set_threads`), so on a 2-core machine two NeRFs take the wall
time of one; each process goes on to its source's fit as soon as its NeRF is done. Every
build goes through `validation.store.Cache.get_or_build`, so the per-key locks hold: another
run (or process) asking for the same entry waits and then reads it. Training is the same
code with the same seed and step count in whichever process, so the weights are bitwise the
ones a sequential run gives (``tests/test_sources.py``).

    build_sources(cfg, capture, backend, sources) -> ({source: TrainedNerf},
                                                     {source: Fitted}, {stage: seconds})

Every function here is handed the capture: the scene the NeRFs are trained on (the matrix's
scene under ``training.light``, `validation.cases.training_scene`), ``scene`` or ``capture``.
"""

from __future__ import annotations

import json
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from core.atomic import atomic_write_text
from core.children import Child
from core.scene import Scene
from validation.backend import Backend, RealBackend
from validation.config import MatrixConfig
from validation.store import Cache, dumps, entry_digest, loads

CKPT = "model.ckpt"
STATS = "stats.json"
FIT_FILE = "fit.toml"
FIT_DOC = "fit.json"
# the recovery targets: world units for shapes and light, per channel for the albedo,
# relative for the ambient, k_s and N; the plane's extent has none
TARGETS = {"centre": 0.01, "radius": 0.01, "height": 0.01, "albedo": 0.02, "light": 0.05,
           "ambient_rel": 0.10, "specular_rel": 0.20, "shininess_rel": 0.25}


# -- NeRFs ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class TrainedNerf:
    dataset: Path  # verified dataset entry
    checkpoint: Path  # the checkpoint file inside a verified entry
    digest: str  # digest of the checkpoint entry's contents
    stats: dict[str, Any]  # what nerf.train returned (training curve, steps, seconds)
    dataset_s: float  # seconds spent building the dataset in this run (0 if cached)
    train_s: float  # seconds spent training in this run (0 if cached)
    source: str = "nerf"  # nerf | nerf+depth
    steps_asked: int | None = None  # the fixed step count asked for (None: nerf's default)

    @property
    def cap_hit(self) -> bool:
        """True if the time budget stopped training before the asked step count."""
        if "budget_hit" in self.stats:
            return bool(self.stats["budget_hit"])
        steps = self.stats.get("steps")
        return self.steps_asked is not None and isinstance(steps, int) and \
            steps < self.steps_asked

    def summary(self) -> dict[str, Any]:
        return {"source": self.source, "stats": self.stats, "checkpoint_digest": self.digest,
                "dataset_s": self.dataset_s, "train_s": self.train_s,
                "steps_asked": self.steps_asked, "cap_hit": self.cap_hit}


def dataset_key(cfg: MatrixConfig, scene: Scene, backend: Backend) -> dict[str, Any]:
    t = cfg.training
    return {"scene": scene.to_dict(), "views": t.views,
            "resolution": t.resolution, "seed": t.seed,
            "code": backend.source_digest(("core", "reference"))}


def snapshot_budgets(cfg: MatrixConfig, source: str, budget_s: float | None = None
                     ) -> tuple[float, ...]:
    """The budget sweep's budgets (``sweeps.nerf_budgets_s``) that ``source``'s own run
    gives as snapshots (`nerf.train`: a budget that caps a fixed step count only cuts the
    same run short): the ``nerf`` source's main run, when training has a fixed step count.
    Otherwise () and each budget is a run of its own (`budget_nerfs`)."""
    s = cfg.sweeps
    if (source != "nerf" or budget_s is not None or not (s.enabled and s.nerf_budgets_s)
            or not cfg.training.nerf_options(source).get("steps")):
        return ()
    return tuple(s.nerf_budgets_s)


def snapshot_file(budget_s: float) -> str:
    return f"snapshot_{budget_s:g}s.ckpt"


def nerf_key(cfg: MatrixConfig, scene: Scene, backend: Backend, budget_s: float | None = None,
             source: str = "nerf") -> dict[str, Any]:
    t = cfg.training
    key = {"dataset": dataset_key(cfg, scene, backend),
           "budget_s": t.budget_s if budget_s is None else budget_s, "seed": t.seed,
           "nerf": t.nerf_options(source), "code": backend.source_digest(("core", "nerf"))}
    if snaps := snapshot_budgets(cfg, source, budget_s):
        key["snapshots_s"] = list(snaps)
    return key


def is_cached(cfg: MatrixConfig, scene: Scene, backend: Backend, source: str = "nerf"
              ) -> bool:
    """True if the NeRF ``source`` for ``cfg`` is in the cache and verifies."""
    return Cache(cfg.cache_path()).lookup(
        "nerf", nerf_key(cfg, scene, backend, source=source)) is not None


def get_dataset(cfg: MatrixConfig, scene: Scene, backend: Backend, log=print
                ) -> tuple[Path, float]:
    """The cached (or freshly built) training dataset entry for ``cfg``, and the seconds
    spent building it in this call (0 if cached)."""
    t = cfg.training
    spent = [0.0]

    def build_dataset(folder: Path) -> None:
        log(f"building the training dataset: {t.views} views at {t.resolution}x{t.resolution}")
        t0 = time.perf_counter()
        out = folder / "data"
        backend.build_dataset(scene, t.views, t.resolution, t.seed, out)
        spent[0] = time.perf_counter() - t0

    entry = Cache(cfg.cache_path()).get_or_build("datasets", dataset_key(cfg, scene, backend),
                                                  build_dataset)
    return entry, spent[0]


def get_nerf(cfg: MatrixConfig, scene: Scene, backend: Backend,
             budget_s: float | None = None, log=print, source: str = "nerf") -> TrainedNerf:
    """The cached (or freshly built) dataset and NeRF ``source`` for ``cfg``."""
    cache = Cache(cfg.cache_path())
    t = cfg.training
    data, dataset_s = get_dataset(cfg, scene, backend, log)
    spent = {"dataset": dataset_s, "train": 0.0}
    budget = t.budget_s if budget_s is None else budget_s
    opts = t.nerf_options(source)
    snaps = snapshot_budgets(cfg, source, budget_s)

    def build_nerf(folder: Path) -> None:
        steps = opts.get("steps")
        log((f"training the NeRF ({source}): {steps or 'default'} steps, a cap of "
             f"{budget:g} s" if budget else f"training the NeRF ({source}): {steps} steps")
            + (f", snapshots at {', '.join(f'{b:g}' for b in snaps)} s" if snaps else ""))
        t0 = time.perf_counter()
        stats = backend.train_nerf(data / "data", folder / CKPT, budget, t.seed, opts,
                                   **({"snapshots": {b: folder / snapshot_file(b)
                                                     for b in snaps}} if snaps else {}))
        spent["train"] = time.perf_counter() - t0
        atomic_write_text(folder / STATS, json.dumps(stats, indent=1))

    entry = cache.get_or_build("nerf", nerf_key(cfg, scene, backend, budget, source),
                               build_nerf)
    stats = json.loads((entry / STATS).read_text())
    return TrainedNerf(data / "data", entry / CKPT, entry_digest(entry), stats,
                       spent["dataset"], spent["train"], source, opts.get("steps"))


def budget_nerfs(cfg: MatrixConfig, scene: Scene, backend: Backend, main: TrainedNerf | None,
                 log=print) -> dict[str, TrainedNerf]:
    """{"budget=<s>": NeRF} for the budget sweep: the snapshots of ``main`` (the ``nerf``
    source's run, `snapshot_budgets`), costing no training of their own, or else one cached
    run per budget. Each snapshot's digest is its run's plus its budget (the entry's digest
    covers every file in it)."""
    out: dict[str, TrainedNerf] = {}
    taken = {float(x["budget_s"]): x for x in (main.stats.get("snapshots", ())
                                                if main is not None else ())}
    for b in cfg.sweeps.nerf_budgets_s:
        snap = taken.get(float(b))
        if snap is not None and main is not None:
            stats = {k: v for k, v in main.stats.items() if k not in ("snapshots", "curve")}
            stats |= {k: snap[k] for k in ("steps", "seconds", "psnr", "budget_hit")}
            stats |= {"budget_s": b, "snapshot_of": main.source}
            out[f"budget={b:g}"] = TrainedNerf(main.dataset, main.checkpoint.parent / snap["file"],
                                               f"{main.digest}@{b:g}s", stats, 0.0, 0.0,
                                               main.source, main.steps_asked)
        else:
            out[f"budget={b:g}"] = get_nerf(cfg, scene, backend, budget_s=b, log=log)
    return out


# -- fits -----------------------------------------------------------------------------------
def target(error: str) -> float | None:
    """The target of one `recovery_errors` entry (``albedo_sphere_r`` -> the albedo's)."""
    return TARGETS["albedo"] if error.startswith("albedo_") else TARGETS.get(error)


@dataclass(frozen=True)
class Fitted:
    """One source's fit: ``scene`` (None where the fit refused the capture: ``error``),
    the scene file ``toml`` as written, its ``notes`` and ``stats`` (stage seconds, CPU
    seconds), ``digest`` of the cache entry and ``fit_s`` spent fitting in this run (0 if
    cached)."""

    source: str
    scene: Scene | None
    toml: str | None
    notes: tuple[str, ...] = ()
    stats: dict[str, Any] = field(default_factory=dict)
    error: str | None = None
    digest: str = ""
    fit_s: float = 0.0
    wall_s: float = 0.0  # the fit's wall seconds when it was built (cached or not)


def fit_intensity(cfg: MatrixConfig, capture: Scene) -> tuple[float, float, float]:
    """The intensity given to the fit: ``fit.intensity``, else the training light's true
    intensity from the scene file."""
    return tuple(cfg.fit.intensity or capture.light.intensity)


def fit_key(cfg: MatrixConfig, capture: Scene, backend: Backend, trained: TrainedNerf
            ) -> dict[str, Any]:
    return {"checkpoint": trained.digest, "source": trained.source,
            "dataset": dataset_key(cfg, capture, backend), "views": cfg.fit.views,
            "intensity": list(fit_intensity(cfg, capture)),
            "code": backend.source_digest(("core", "relight", "nerf"))}


def get_fit(cfg: MatrixConfig, capture: Scene, backend: Backend, trained: TrainedNerf,
            log=print) -> Fitted:
    """The cached (or freshly fitted) scene of ``trained``'s NeRF. A refused capture is
    cached too (the same inputs refuse again); its ``error`` says why."""
    inten = fit_intensity(cfg, capture)
    spent = {"fit": 0.0}

    def build(folder: Path) -> None:
        log(f"fitting the scene from the NeRF ({trained.source}): {cfg.fit.views} training "
            f"views, intensity {' '.join(f'{x:g}' for x in inten)} given")
        t0 = time.perf_counter()
        doc = dict(backend.fit_scene(trained.checkpoint, trained.dataset, inten,
                                     cfg.fit.views))
        spent["fit"] = time.perf_counter() - t0
        doc["wall_s"] = spent["fit"]
        text = doc.pop("toml", None)
        if text is not None:
            head = [f"# recovered by relight fit from the {trained.source} NeRF and "
                    f"{cfg.fit.views} of its training views (RGBA + labels), intensity "
                    f"given"] + [f"# note: {n}" for n in doc.get("notes", [])]
            atomic_write_text(folder / FIT_FILE, "\n".join(head) + "\n" + text)
        atomic_write_text(folder / FIT_DOC, dumps(doc))

    entry = Cache(cfg.cache_path()).get_or_build("fit", fit_key(cfg, capture, backend, trained),
                                                 build)
    doc = loads((entry / FIT_DOC).read_text())
    toml = (entry / FIT_FILE).read_text() if (entry / FIT_FILE).is_file() else None
    scene = Scene.from_dict(tomllib.loads(toml)) if toml is not None else None
    return Fitted(trained.source, scene, toml, tuple(doc.get("notes", [])),
                  doc.get("stats", {}), doc.get("error"), entry_digest(entry), spent["fit"],
                  float(doc.get("wall_s", 0.0)))


def fit_file(source: str) -> str:
    """The run folder's copy of ``source``'s recovered scene: ``fit_nerf_depth.toml``."""
    return f"fit_{source.replace('+', '_')}.toml"


def run_fits(cfg: MatrixConfig, capture: Scene, backend: Backend,
             trained: dict[str, TrainedNerf], out: Path, log=print,
             done: dict[str, Fitted] | None = None
             ) -> tuple[dict[str, Fitted], dict[str, dict[str, Any]], dict[str, float]]:
    """Fit every labelled NeRF source (``[fit]`` enabled): ({source: Fitted} of the fits
    that gave a scene, {source: recovery block}, {stage: seconds} of the fits made here).
    ``done``: fits already made (`validation.sources`), used as they are. Writes
    ``out/fit_<source>.toml``."""
    done = done or {}
    fits: dict[str, Fitted] = {}
    blocks: dict[str, dict[str, Any]] = {}
    stages: dict[str, float] = {}
    if not cfg.fit.enabled:
        return fits, blocks, stages
    for src, t in trained.items():
        if not capture.is_single_sphere:
            blocks[src] = {"source": src, "skipped": "the fit recovers one sphere on a "
                           "plane; this scene has more objects"}
            continue
        if not backend.has_labels(backend.load_nerf(t.checkpoint)):
            blocks[src] = {"source": src, "skipped": "its checkpoint has no label head"}
            continue
        f = done.get(src)
        if f is None:
            t0 = time.perf_counter()
            f = get_fit(cfg, capture, backend, t, log)
            stages[f"fit_{src}_s"] = time.perf_counter() - t0
        if f.toml is not None:
            atomic_write_text(out / fit_file(src), f.toml)
        blocks[src] = recovery_block(f, capture, fit_intensity(cfg, capture), cfg.fit.views)
        if f.scene is not None:
            fits[src] = f
    return fits, blocks, stages


def recovery_block(f: Fitted, truth: Scene, intensity, views: int) -> dict[str, Any]:
    """{"source", "file", "errors": {name: {"value", "target", "met"}}, "scene", "notes",
    "stats", "seconds", "cpu_seconds", "cached", "views", "intensity", "error"}."""
    from relight.fit.compare import recovery_errors

    block: dict[str, Any] = {"source": f.source, "views": views,
                             "intensity": list(intensity), "intensity_from":
                             "fit.intensity" if tuple(intensity) != tuple(
                                 truth.light.intensity) else "the true one, from the scene file",
                             "notes": list(f.notes), "stats": f.stats, "error": f.error,
                             "seconds": f.wall_s, "fit_s_this_run": f.fit_s,
                             "cpu_seconds": f.stats.get("cpu_seconds"),
                             "cached": f.fit_s == 0.0, "digest": f.digest}
    if f.scene is None:
        return block
    errs = recovery_errors(f.scene, truth)
    block["file"] = fit_file(f.source)
    block["scene"] = f.scene.to_dict()
    block["errors"] = {k: {"value": float(v), "target": target(k),
                           "met": None if target(k) is None else bool(v <= target(k))}
                       for k, v in errs.items()}
    return block


# -- processes ------------------------------------------------------------------------------
def _fit_wanted(cfg: MatrixConfig, capture: Scene, backend: Backend, t: TrainedNerf) -> bool:
    """True if `run_fits` fits ``t`` (the checks it makes first)."""
    return (cfg.fit.enabled and capture.is_single_sphere and
            backend.has_labels(backend.load_nerf(t.checkpoint)))


def build_source(cfg: MatrixConfig, capture: Scene, backend: Backend, source: str,
                 log=print) -> tuple[TrainedNerf, Fitted | None, dict[str, float]]:
    """One source, cached or built: its NeRF, then its fit where [fit] asks for one, and
    the seconds of each (``train_<source>_s``, ``fit_<source>_s``)."""
    t = get_nerf(cfg, capture, backend, log=log, source=source)
    stages = {f"train_{source}_s": t.train_s}
    fit = None
    if _fit_wanted(cfg, capture, backend, t):
        t0 = time.perf_counter()
        fit = get_fit(cfg, capture, backend, t, log)
        stages[f"fit_{source}_s"] = time.perf_counter() - t0
    return t, fit, stages


def _build_in_child(cfg: MatrixConfig, capture: Scene, source: str):
    """`build_source` in a child process (`core.children.Child`; no progress bar: the
    parent draws its own)."""
    return build_source(cfg, capture, RealBackend(progress=False), source,
                        log=lambda msg: print(f"[{source}] {msg}", flush=True))


def build_sources(cfg: MatrixConfig, capture: Scene, backend: Backend, sources: list[str],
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
    todo = [s for s in sources if not is_cached(cfg, capture, backend, s)]
    # the shared dataset first, here: no child builds it (and this process's renderer has
    # its kernels compiled)
    data, stages["dataset_build_s"] = (get_dataset(cfg, capture, backend, log) if todo
                                       else (None, 0.0))
    here = todo[0] if todo else None
    results: dict[str, tuple[TrainedNerf, Fitted | None, dict[str, float]]] = {}
    children = {}
    try:
        if parallel:
            others = [s for s in todo if s != here]
            if others and hasattr(backend, "warm_train"):
                # the trainer's kernels compiled once, here, for the children to load
                backend.warm_train(data / "data", cfg.training.nerf_options(others[0]),
                                   cfg.training.seed)
            children = {s: Child(_build_in_child, (cfg, capture, s), f"building {s}")
                        for s in others}
        for s in [here, *sources]:  # this process's own first, then what is left
            if s is not None and s not in children and s not in results:
                results[s] = build_source(cfg, capture, backend, s, log)
        for s in list(children):
            results[s] = children.pop(s).result()
    finally:  # an error here: the other builds stop (their partial entries are removed
        for child in children.values():  # by the next build of the same key)
            child.kill()
    for s in sources:  # in the order asked, whichever process built them
        t, f, st = results[s]
        trained[s] = t
        if f is not None:
            fits[s] = f
        stages.update(st)
    return trained, fits, stages
