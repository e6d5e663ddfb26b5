"""The NeRF the matrix relights: its training dataset and checkpoint, built once and cached.

Both are keyed by everything that produced them (scene under the training light, view count,
resolution, seeds, budget, NeRF options, and a digest of the code of ``core``, ``reference``
and ``nerf``), verified on load (`validation.cache.verify`) and rebuilt if they do not verify.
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


def training_scene(cfg: MatrixConfig, scene: Scene) -> Scene:
    return scene if cfg.training.light is None else scene.replace(
        light_position=cfg.training.light)


def dataset_key(cfg: MatrixConfig, scene: Scene, backend: Backend) -> dict[str, Any]:
    t = cfg.training
    return {"scene": training_scene(cfg, scene).to_dict(), "views": t.views,
            "resolution": t.resolution, "seed": t.seed,
            "code": backend.source_digest(("core", "reference"))}


def nerf_key(cfg: MatrixConfig, scene: Scene, backend: Backend, budget_s: float | None = None
             ) -> dict[str, Any]:
    t = cfg.training
    return {"dataset": dataset_key(cfg, scene, backend),
            "budget_s": t.budget_s if budget_s is None else budget_s, "seed": t.seed,
            "nerf": t.nerf, "code": backend.source_digest(("core", "nerf"))}


def is_cached(cfg: MatrixConfig, scene: Scene, backend: Backend) -> bool:
    """True if the NeRF for ``cfg`` is in the cache and verifies (nothing to train)."""
    return Cache(cfg.cache_path()).lookup("nerf", nerf_key(cfg, scene, backend)) is not None


def get_nerf(cfg: MatrixConfig, scene: Scene, backend: Backend,
             budget_s: float | None = None, log=print) -> TrainedNerf:
    """The cached (or freshly built) dataset and NeRF for ``cfg``."""
    cache = Cache(cfg.cache_path())
    t = cfg.training
    spent = {"dataset": 0.0, "train": 0.0}

    def build_dataset(folder: Path) -> None:
        log(f"building the training dataset: {t.views} views at {t.resolution}x{t.resolution}")
        t0 = time.perf_counter()
        out = folder / "data"
        backend.build_dataset(training_scene(cfg, scene), t.views, t.resolution, t.seed, out)
        spent["dataset"] = time.perf_counter() - t0

    data = cache.get_or_build("datasets", dataset_key(cfg, scene, backend), build_dataset)
    budget = t.budget_s if budget_s is None else budget_s

    def build_nerf(folder: Path) -> None:
        log(f"training the NeRF: budget {budget:g} s")
        t0 = time.perf_counter()
        stats = backend.train_nerf(data / "data", folder / CKPT, budget, t.seed, dict(t.nerf))
        spent["train"] = time.perf_counter() - t0
        atomic_write_text(folder / STATS, json.dumps(stats, indent=1))

    entry = cache.get_or_build("nerf", nerf_key(cfg, scene, backend, budget), build_nerf)
    stats = json.loads((entry / STATS).read_text())
    return TrainedNerf(data / "data", entry / CKPT, entry_digest(entry), stats,
                       spent["dataset"], spent["train"])
