"""The NeRFs the matrix relights: their training dataset and checkpoints, built once, cached.

Two sources share one dataset: ``nerf`` (photometric RGBA only, depth weight 0) and
``nerf+depth`` (the dataset's depth maps as supervision too, ``training.depth_weight``).
Both train to ``training.steps`` (a fixed step count, so a run gives the same NeRF every
time); ``training.budget_s`` is a cap, and `TrainedNerf.cap_hit` says when it cut training
short. Entries are keyed by everything that produced them (scene under the training light,
view count, resolution, seeds, steps, budget, NeRF options, and a digest of the code of
``core``, ``reference`` and ``nerf``), verified on load (`validation.cache.verify`), rebuilt
if they do not verify, and built once when several processes ask at the same time.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from core.atomic import atomic_write_text
from core.scene import Scene
from validation.backend import Backend
from validation.cache import Cache, entry_digest
from validation.config import MatrixConfig

CKPT = "model.ckpt"
STATS = "stats.json"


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


def training_scene(cfg: MatrixConfig, scene: Scene) -> Scene:
    return scene if cfg.training.light is None else scene.replace(
        light_position=cfg.training.light)


def dataset_key(cfg: MatrixConfig, scene: Scene, backend: Backend) -> dict[str, Any]:
    t = cfg.training
    return {"scene": training_scene(cfg, scene).to_dict(), "views": t.views,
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
        backend.build_dataset(training_scene(cfg, scene), t.views, t.resolution, t.seed, out)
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
