"""The scene recovered from each NeRF (``relight fit``): fitted once, cached, scored, relit.

With ``[fit] enabled``, each NeRF source of the run (``nerf``, ``nerf+depth``) whose
checkpoint has a label head is fitted once: `relight.fit.fit_scene` on ``fit.views`` training
views of its RGBA dataset, with the training light's intensity given (``fit.intensity``,
default the scene file's: to the fit albedo and intensity are one product, so DESIGN.md gives
the intensity). The result is a cache entry (kind ``fit``, `validation.cache`) keyed on the
checkpoint's digest, the dataset's key, the fit settings and the code; a run copies it into
its folder as ``fit_<source>.toml`` (``+`` written ``_``).

`recovery_block` scores it against the true scene under the training light
(`relight.fit.compare.recovery_errors`, each error beside its `TARGETS` entry): the
``recovery`` block of metrics.json, one per source, and the report's table.

`add_recovered_cases` gives every matrix cell two more cases per fitted source, geometry
``recovered:<source>``: what a user with only the capture gets. The scene the relight is
given is the recovered one, edited to the cell's light position and sphere colour; the truth
stays the true scene's (Mitsuba), as for every case.

- prior ``shapes``: ``exact`` in closed form on the recovered shapes (the fitted scene's own
  analytic geometry), with its recovered materials, ambient and intensity;
- prior ``none``: ``exact`` on the source's own field (its depth, normals, labels and
  transmittance, as ``<source> / none``), with the recovered materials, ambient and
  intensity instead of the scene file's.
"""

from __future__ import annotations

import time
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from core.atomic import atomic_write_text
from core.scene import Scene, SceneError
from validation.backend import Backend
from validation.cache import Cache, entry_digest
from validation.cases import Case, Cell
from validation.config import RECOVERED, MatrixConfig
from validation.store import dumps, loads
from validation.training import TrainedNerf, dataset_key, training_scene

RECOVERED_PRIORS = ("shapes", "none")  # the two cases per cell and fitted source
FIT_FILE = "fit.toml"
FIT_DOC = "fit.json"
# the recovery targets: world units for shapes and light, per channel for the albedo,
# relative for the ambient, k_s and N; the plane's extent has none
TARGETS = {"centre": 0.01, "radius": 0.01, "height": 0.01, "albedo": 0.02, "light": 0.05,
           "ambient_rel": 0.10, "specular_rel": 0.20, "shininess_rel": 0.25}


def recovered(source: str) -> str:
    """The geometry name of the scene recovered from ``source``: ``recovered:nerf``."""
    return RECOVERED + source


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


def fit_intensity(cfg: MatrixConfig, base: Scene) -> tuple[float, float, float]:
    """The intensity given to the fit: ``fit.intensity``, else the training light's true
    intensity from the scene file."""
    return tuple(cfg.fit.intensity or training_scene(cfg, base).light.intensity)


def fit_key(cfg: MatrixConfig, base: Scene, backend: Backend, trained: TrainedNerf
            ) -> dict[str, Any]:
    return {"checkpoint": trained.digest, "source": trained.source,
            "dataset": dataset_key(cfg, base, backend), "views": cfg.fit.views,
            "intensity": list(fit_intensity(cfg, base)),
            "code": backend.source_digest(("core", "relight", "nerf"))}


def get_fit(cfg: MatrixConfig, base: Scene, backend: Backend, trained: TrainedNerf,
            log=print) -> Fitted:
    """The cached (or freshly fitted) scene of ``trained``'s NeRF. A refused capture is
    cached too (the same inputs refuse again); its ``error`` says why."""
    inten = fit_intensity(cfg, base)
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

    entry = Cache(cfg.cache_path()).get_or_build("fit", fit_key(cfg, base, backend, trained),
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


def run_fits(cfg: MatrixConfig, base: Scene, backend: Backend,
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
    truth = training_scene(cfg, base)
    for src, t in trained.items():
        if not base.is_single_sphere:
            blocks[src] = {"source": src, "skipped": "the fit recovers one sphere on a "
                           "plane; this scene has more objects"}
            continue
        if not backend.has_labels(backend.load_nerf(t.checkpoint)):
            blocks[src] = {"source": src, "skipped": "its checkpoint has no label head"}
            continue
        f = done.get(src)
        if f is None:
            t0 = time.perf_counter()
            f = get_fit(cfg, base, backend, t, log)
            stages[f"fit_{src}_s"] = time.perf_counter() - t0
        if f.toml is not None:
            atomic_write_text(out / fit_file(src), f.toml)
        blocks[src] = recovery_block(f, truth, fit_intensity(cfg, base), cfg.fit.views)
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


def add_recovered_cases(cells: list[Cell], fits: dict[str, Fitted]
                        ) -> tuple[list[Cell], dict[str, int]]:
    """Each matrix cell with the ``recovered:<source>`` cases appended (`RECOVERED_PRIORS`,
    method ``exact``), and per source how many cells were left out because the edit made
    the recovered scene invalid (the cell's light inside the fitted sphere)."""
    out, invalid = [], dict.fromkeys(fits, 0)
    for cell in cells:
        extra = []
        for src, f in fits.items():
            try:
                scene = f.scene.replace(light_position=cell.scene.light.position,
                                        sphere_albedo=cell.scene.sphere.albedo)
            except SceneError:
                invalid[src] += 1
                continue
            extra += [Case(scene, cell.camera, cell.k, recovered(src), p, "exact")
                      for p in RECOVERED_PRIORS]
        out.append(replace(cell, cases=cell.cases + tuple(extra)))
    return out, invalid
