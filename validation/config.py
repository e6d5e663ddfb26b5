"""The matrix configuration: what `run_matrix.py` renders, relights, measures and sweeps.

A TOML file validated like the scene (`core.scene`): every key below is accepted, every
other key is an error naming it, and a bad value is a one-line `ConfigError` naming the field.
Two presets ship in ``validation/presets/`` (``quick``, ``full``).

    [matrix]            resolution, supersample, views, view_seed, methods, geometries
                        (analytic, oracle, nerf = RGBA only, nerf+depth = with the depth
                        loss), priors (shapes, centre, none), min_view_angle_deg, scene
                        (path, relative to the repository root), scenes (instead of
                        scene: a list of scene files, each run as its own matrix into
                        OUT/<file stem>/, `validation.pipeline.run_scenes`), cache_dir, grid_cells
    [[lights]]          name, position               (at least one)
    [[colours]]         name, albedo, object         (at least one; ``object``: the object
                        recoloured, an id (1 the first sphere, 2 the plane, 3.. the others)
                        or a field name (sphere, plane, sphere[1], mesh[0]); default the
                        first sphere)
    [training]          light, views, resolution, seed, steps (a fixed step count: the
                        same NeRF every run), budget_s (a wall-clock cap; 0: none; the report
                        says when it cut training short), depth_weight (nerf+depth only),
                        nerf (table for nerf.train, checked when the config is read)
    [speed]             spp (Mitsuba samples per pixel, perfect squares), view, truth_spp
                        (>= 256: the curve's own truth), max_samples
    [sweeps]            enabled, resolution, supersample, elevation_deg, distance,
                        azimuth_deg, depth_noise, shininess, camera_elevation_deg,
                        resolutions, nerf_budgets_s (light distances are in sphere radii,
                        elevations about the sphere centre)
    [fit]               enabled, views (training views the scene fit uses, evenly spread
                        over the train split), intensity (the training light's intensity
                        given to the fit; default: the scene file's, since the fit cannot
                        tell albedo from intensity): `validation.sources`

Number lists may be written out, or as ``{linspace = [a, b, n]}`` / ``{geomspace = [a, b, n]}``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from core.fields import FieldError, boolean, integer, number, vec3
from core.tomlfile import read_toml

REPO_ROOT = Path(__file__).resolve().parent.parent
PRESET_DIR = Path(__file__).resolve().parent / "presets"
METHODS = ("exact", "approx", "stylized")
GEOMETRIES = ("analytic", "oracle", "nerf", "nerf+depth")
NERF_SOURCES = ("nerf", "nerf+depth")  # nerf: RGBA only; nerf+depth: also the depth maps
PRIORS = ("shapes", "centre", "none")
RECOVERED = "recovered:"  # geometry recovered:<source>: the scene fitted from it ([fit])


def fitted_source(geometry: str) -> str | None:
    """``nerf`` for ``recovered:nerf`` (`validation.sources`); None for other geometry."""
    return geometry[len(RECOVERED):] if geometry.startswith(RECOVERED) else None


class ConfigError(ValueError):
    """An invalid matrix configuration; the message names the field."""


# -- value checks: numbers, integers, vectors and booleans are `core.fields`' (raising
# ConfigError); the rest are the matrix's own
def _int(name: str, v: Any, *, lo: int = 1, hi: int | None = None) -> int:
    return integer(name, v, lo=lo, hi=hi, error=ConfigError)


def _num(name: str, v: Any, **bounds: Any) -> float:
    return number(name, v, **bounds, error=ConfigError)


def _vec3(name: str, v: Any, **bounds: Any) -> tuple[float, float, float]:
    return vec3(name, v, **bounds, error=ConfigError)


def _bool(name: str, v: Any) -> bool:
    return boolean(name, v, error=ConfigError)


def _str(name: str, v: Any) -> str:
    if not isinstance(v, str) or not v:
        raise ConfigError(f"{name}: expected a non-empty string, got {v!r}")
    return v


def _name(name: str, v: Any) -> str:
    s = _str(name, v)
    if not all(c.isalnum() or c in "-_" for c in s):
        raise ConfigError(f"{name}: expected letters, digits, '-' or '_', got {s!r}")
    return s


def _choices(name: str, v: Any, allowed: tuple[str, ...]) -> tuple[str, ...]:
    if not isinstance(v, list) or not v:
        raise ConfigError(f"{name}: expected a non-empty list, got {v!r}")
    for i, x in enumerate(v):
        if x not in allowed:
            raise ConfigError(f"{name}[{i}]: unknown value {x!r}; expected one of "
                              f"{', '.join(allowed)}")
    if len(set(v)) != len(v):
        raise ConfigError(f"{name}: duplicate entries in {v!r}")
    return tuple(v)


def _numlist(name: str, v: Any, *, lo: float | None = None, hi: float | None = None,
             allow_empty: bool = False) -> tuple[float, ...]:
    """A list of numbers, or ``{linspace = [a, b, n]}`` / ``{geomspace = [a, b, n]}``."""
    if isinstance(v, dict):
        if len(v) != 1 or next(iter(v)) not in ("linspace", "geomspace"):
            raise ConfigError(f"{name}: expected a list of numbers or a table with one key, "
                              f"linspace or geomspace, got {v!r}")
        kind, spec = next(iter(v.items()))
        if not isinstance(spec, list) or len(spec) != 3:
            raise ConfigError(f"{name}.{kind}: expected [start, stop, count], got {spec!r}")
        a = _num(f"{name}.{kind}[0]", spec[0])
        b = _num(f"{name}.{kind}[1]", spec[1])
        n = _int(f"{name}.{kind}[2]", spec[2])
        if kind == "geomspace" and (a <= 0 or b <= 0):
            raise ConfigError(f"{name}.geomspace: expected positive start and stop")
        if n == 1:
            vals = [a]
        elif kind == "linspace":
            vals = [a + (b - a) * i / (n - 1) for i in range(n)]
        else:
            vals = [a * (b / a) ** (i / (n - 1)) for i in range(n)]
        v = vals
    if not isinstance(v, list) or (not v and not allow_empty):
        raise ConfigError(f"{name}: expected a non-empty list of numbers, got {v!r}")
    return tuple(_num(f"{name}[{i}]", x, lo=lo, hi=hi) for i, x in enumerate(v))


def _table(name: str, v: Any, allowed: tuple[str, ...]) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise ConfigError(f"{name}: expected a table, got {v!r}")
    for k in v:
        if k not in allowed:
            raise ConfigError(f"{name}.{k}: unknown key; expected one of {', '.join(allowed)}")
    return v


# -- the configuration ---------------------------------------------------------------------
@dataclass(frozen=True)
class NamedLight:
    name: str
    position: tuple[float, float, float]


@dataclass(frozen=True)
class NamedColour:
    name: str
    albedo: tuple[float, float, float]
    object: int | str | None = None  # the object recoloured (None: the first sphere)


@dataclass(frozen=True)
class Training:
    light: tuple[float, float, float] | None = None  # None: the scene's light
    views: int = 40
    resolution: int = 100
    seed: int = 0
    budget_s: float = 90.0  # a cap on the wall clock; 0: none
    steps: int | None = None  # a fixed step count (reproducible); None: nerf's own cap
    depth_weight: float = 0.1  # the depth loss of the nerf+depth source (nerf: 0)
    nerf: dict[str, Any] = field(default_factory=dict)

    def nerf_options(self, source: str) -> dict[str, Any]:
        """The nerf.train config for one NeRF source: ``steps`` and the depth weight set."""
        opts = dict(self.nerf)
        if self.steps is not None:
            opts["steps"] = self.steps
        weight = self.nerf.get("depth_weight", self.depth_weight)
        opts["depth_weight"] = weight if source == "nerf+depth" else 0.0
        return opts


@dataclass(frozen=True)
class Speed:
    spp: tuple[int, ...] = (1, 4, 16, 64)
    view: int = 0  # which matrix view is timed
    truth_spp: int = 256  # the spp curve's own truth (>= 256 samples a pixel)
    max_samples: int = 41_000_000  # resolution^2 x truth_spp above this: a smaller series


@dataclass(frozen=True)
class Sweeps:
    enabled: bool = True
    resolution: int = 64
    supersample: int = 2
    elevation_deg: tuple[float, ...] = (90.0, 60.0, 30.0, 10.0, 0.0, -10.0)
    distance: tuple[float, ...] = (1.1, 1.6, 3.0, 6.0, 20.0, 200.0)  # sphere radii
    azimuth_deg: tuple[float, ...] = (90.0,)
    depth_noise: tuple[float, ...] = (0.0, 1e-3, 1e-2)
    shininess: tuple[float, ...] = (1.0, 20.0, 1000.0)
    camera_elevation_deg: tuple[float, ...] = (90.0, 30.0, 2.0)
    resolutions: tuple[float, ...] = (32.0, 64.0)
    nerf_budgets_s: tuple[float, ...] = ()


@dataclass(frozen=True)
class Fit:
    """``relight fit`` on each labelled NeRF source (`validation.sources`)."""

    enabled: bool = False
    views: int = 12  # training views the fit reads (evenly spread over the train split)
    intensity: tuple[float, float, float] | None = None  # None: the scene file's intensity


@dataclass(frozen=True)
class MatrixConfig:
    scene: str = "scenes/default.toml"
    resolution: int = 100
    supersample: int = 3
    views: int = 2
    view_seed: int = 1
    methods: tuple[str, ...] = METHODS
    geometries: tuple[str, ...] = GEOMETRIES
    cache_dir: str = ".cache"
    grid_cells: int = 2  # how many cells get image grids in the report
    priors: tuple[str, ...] = ("shapes",)  # what depth-based exact may take from the shapes
    min_view_angle_deg: float = 5.0  # every matrix view at least this far from training views
    lights: tuple[NamedLight, ...] = (NamedLight("report", (0.0, 2.5, 1.5)),)
    colours: tuple[NamedColour, ...] = (NamedColour("yellow", (0.8, 0.7, 0.05)),)
    training: Training = field(default_factory=Training)
    speed: Speed = field(default_factory=Speed)
    sweeps: Sweeps = field(default_factory=Sweeps)
    fit: Fit = field(default_factory=Fit)
    scenes: tuple[str, ...] = ()  # several scenes, one matrix each (`pipeline.run_scenes`)
    source: str = "defaults"  # where it was read from (not a TOML key)

    def largest_resolution(self) -> int:
        """The largest image side a cell of this run measures: the matrix's (the speed
        series' is at most it), and the sweeps' when they run."""
        sides = [self.resolution]
        if self.sweeps.enabled:
            sides += [self.sweeps.resolution, *(int(r) for r in self.sweeps.resolutions)]
        return max(sides)

    def scene_path(self) -> Path:
        p = Path(self.scene)
        return p if p.is_absolute() else REPO_ROOT / p

    def cache_path(self) -> Path:
        p = Path(self.cache_dir)
        return p if p.is_absolute() else REPO_ROOT / p

    def to_dict(self) -> dict[str, Any]:
        from dataclasses import asdict

        d = asdict(self)
        d.pop("source")
        if not d["scenes"]:  # keys only where used: a one-scene config keeps its run key
            d.pop("scenes")
        for c in d["colours"]:
            if c["object"] is None:
                c.pop("object")
        return d

    def for_scene(self, scene: str) -> MatrixConfig:
        """This configuration on one scene of ``scenes`` (a one-scene config)."""
        from dataclasses import replace

        return replace(self, scene=scene, scenes=())


_SECTIONS = ("matrix", "lights", "colours", "training", "speed", "sweeps", "fit")
_MATRIX_KEYS = ("scene", "scenes", "resolution", "supersample", "views", "view_seed", "methods",
                "geometries", "cache_dir", "grid_cells", "priors", "min_view_angle_deg")
_SWEEP_LISTS = {"elevation_deg": (-90.0, 90.0), "distance": (1.0, None),
                "azimuth_deg": (None, None), "depth_noise": (0.0, None),
                "shininess": (1.0, None), "camera_elevation_deg": (0.0, 90.0),
                "resolutions": (8.0, 2048.0), "nerf_budgets_s": (1.0, None)}


def _scenes(name: str, v: Any) -> tuple[str, ...]:
    """A non-empty list of scene paths with distinct file stems (their output folders)."""
    if not isinstance(v, list) or not v:
        raise ConfigError(f"{name}: expected a non-empty list of scene files, got {v!r}")
    paths = tuple(_str(f"{name}[{i}]", x) for i, x in enumerate(v))
    stems = [Path(p).stem for p in paths]
    for i, s in enumerate(stems):
        if s in stems[:i]:
            raise ConfigError(f"{name}[{i}]: file name {s!r} used twice (each scene writes "
                              f"OUT/<file stem>/)")
    return paths


def _object(name: str, v: Any) -> int | str:
    """An object id (>= 1) or a field name (``sphere``, ``plane``, ``sphere[1]``,
    ``mesh[0]``); whether the scene has it is checked against the scene
    (`core.conditions.resolve`)."""
    if isinstance(v, bool) or not isinstance(v, (int, str)) or v in ("", 0):
        raise ConfigError(f"{name}: expected an object id >= 1 or a name such as sphere, "
                          f"plane, sphere[1], mesh[0], got {v!r}")
    if isinstance(v, int) and v < 1:
        raise ConfigError(f"{name}: expected an object id >= 1, got {v}")
    return v


def config_from_dict(data: dict[str, Any], source: str = "<dict>") -> MatrixConfig:
    """Validate the TOML structure, the NeRF options included. Raises `ConfigError` naming
    the first bad field."""
    try:
        cfg = _from_dict(data, source)
    except FieldError as e:  # a check of core's that raised its own type (the scene's)
        raise ConfigError(str(e)) from None
    if any(g in NERF_SOURCES for g in cfg.geometries):
        check_nerf_options(cfg.training)
    return cfg


def check_nerf_options(t: Training) -> None:
    """``[training.nerf]`` as nerf.train will read it (imports the nerf package: torch)."""
    from nerf.config import ConfigError as NerfConfigError
    from nerf.config import NerfConfig

    for source in NERF_SOURCES:
        try:
            NerfConfig.from_dict(t.nerf_options(source))
        except (NerfConfigError, TypeError, ValueError) as e:
            msg = str(e).removeprefix("config.")
            raise ConfigError(f"training.nerf.{msg}") from None


def _from_dict(data: dict[str, Any], source: str) -> MatrixConfig:
    if not isinstance(data, dict):
        raise ConfigError("config: expected a table of sections")
    for k in data:
        if k not in _SECTIONS:
            raise ConfigError(f"{k}: unknown section; expected one of {', '.join(_SECTIONS)}")
    kw: dict[str, Any] = {"source": source}
    m = _table("matrix", data.get("matrix", {}), _MATRIX_KEYS)
    checks = {
        "scene": lambda n, v: _str(n, v), "cache_dir": lambda n, v: _str(n, v),
        "resolution": lambda n, v: _int(n, v, lo=8, hi=4096),
        "supersample": lambda n, v: _int(n, v, lo=1, hi=16),
        "views": lambda n, v: _int(n, v, lo=1, hi=1000),
        "view_seed": lambda n, v: _int(n, v, lo=0),
        "grid_cells": lambda n, v: _int(n, v, lo=0),
        "methods": lambda n, v: _choices(n, v, METHODS),
        "geometries": lambda n, v: _choices(n, v, GEOMETRIES),
        "priors": lambda n, v: _choices(n, v, PRIORS),
        "min_view_angle_deg": lambda n, v: _num(n, v, lo=0.0, hi=45.0),
        "scenes": _scenes,
    }
    for k, v in m.items():
        kw[k] = checks[k](f"matrix.{k}", v)
    if "scene" in m and "scenes" in m:
        raise ConfigError("matrix.scenes: give either scene or scenes, not both")

    for sec, cls, key, lo in (("lights", NamedLight, "position", None),
                              ("colours", NamedColour, "albedo", 0.0)):
        if sec not in data:
            continue
        items = data[sec]
        if not isinstance(items, list) or not items:
            raise ConfigError(f"{sec}: expected a non-empty array of tables ([[{sec}]])")
        out = []
        for i, it in enumerate(items):
            extra = ("object",) if sec == "colours" else ()
            t = _table(f"{sec}[{i}]", it, ("name", key, *extra))
            for req in ("name", key):
                if req not in t:
                    raise ConfigError(f"{sec}[{i}].{req}: missing")
            more = {"object": _object(f"{sec}[{i}].object", t["object"])} \
                if "object" in t else {}
            out.append(cls(_name(f"{sec}[{i}].name", t["name"]),
                           _vec3(f"{sec}[{i}].{key}", t[key], lo=lo,
                                 hi=1.0 if sec == "colours" else None), **more))
        names = [o.name for o in out]
        if len(set(names)) != len(names):
            raise ConfigError(f"{sec}: names must be unique, got {names}")
        kw[sec] = tuple(out)

    if "training" in data:
        t = _table("training", data["training"],
                   ("light", "views", "resolution", "seed", "budget_s", "steps",
                    "depth_weight", "nerf"))
        tk: dict[str, Any] = {}
        for k, v in t.items():
            n = f"training.{k}"
            if k == "light":
                tk[k] = _vec3(n, v)
            elif k in ("views",):
                tk[k] = _int(n, v, lo=2, hi=1000)
            elif k == "resolution":
                tk[k] = _int(n, v, lo=8, hi=4096)
            elif k == "seed":
                tk[k] = _int(n, v, lo=0)
            elif k == "steps":
                tk[k] = _int(n, v, lo=1)
            elif k == "depth_weight":
                tk[k] = _num(n, v, lo=0.0)
            elif k == "budget_s":
                tk[k] = _num(n, v, lo=0.0)
                if 0.0 < tk[k] < 1.0:
                    raise ConfigError(f"{n}: expected 0 (no time limit: nerf.steps caps "
                                      f"training) or at least 1 second, got {tk[k]:g}")
            else:
                if not isinstance(v, dict):
                    raise ConfigError(f"{n}: expected a table of nerf.train options, got {v!r}")
                tk[k] = dict(v)
        kw["training"] = Training(**tk)

    if "speed" in data:
        s = _table("speed", data["speed"], ("spp", "view", "truth_spp", "max_samples"))
        sk: dict[str, Any] = {}
        if "spp" in s:
            spp = s["spp"]
            if not isinstance(spp, list):
                raise ConfigError(f"speed.spp: expected a list of integers, got {spp!r}")
            vals = tuple(_int(f"speed.spp[{i}]", x, lo=1, hi=1024) for i, x in enumerate(spp))
            for i, x in enumerate(vals):
                if math.isqrt(x) ** 2 != x:
                    raise ConfigError(f"speed.spp[{i}]: expected a perfect square "
                                      f"(k x k stratified samples), got {x}")
            sk["spp"] = vals
        if "view" in s:
            sk["view"] = _int("speed.view", s["view"], lo=0)
        if "truth_spp" in s:
            sk["truth_spp"] = _int("speed.truth_spp", s["truth_spp"], lo=256, hi=4096)
            if math.isqrt(sk["truth_spp"]) ** 2 != sk["truth_spp"]:
                raise ConfigError(f"speed.truth_spp: expected a perfect square, got "
                                  f"{sk['truth_spp']}")
        if "max_samples" in s:
            sk["max_samples"] = _int("speed.max_samples", s["max_samples"], lo=256 * 64)
        kw["speed"] = Speed(**sk)

    if "sweeps" in data:
        allowed = ("enabled", "resolution", "supersample", *_SWEEP_LISTS)
        s = _table("sweeps", data["sweeps"], allowed)
        wk: dict[str, Any] = {}
        for k, v in s.items():
            n = f"sweeps.{k}"
            if k == "enabled":
                wk[k] = _bool(n, v)
            elif k == "resolution":
                wk[k] = _int(n, v, lo=8, hi=1024)
            elif k == "supersample":
                wk[k] = _int(n, v, lo=1, hi=8)
            else:
                lo, hi = _SWEEP_LISTS[k]
                wk[k] = _numlist(n, v, lo=lo, hi=hi,
                                 allow_empty=k in ("nerf_budgets_s",))
        if "resolutions" in wk and any(r != int(r) for r in wk["resolutions"]):
            raise ConfigError("sweeps.resolutions: expected whole numbers of pixels")
        kw["sweeps"] = Sweeps(**wk)

    if "fit" in data:
        kw["fit"] = _fit(data["fit"])

    cfg = MatrixConfig(**kw)
    if cfg.fit.enabled:
        _check_fit(cfg)
    if cfg.speed.view >= cfg.views:
        raise ConfigError(f"speed.view: expected an index < matrix.views = {cfg.views}, "
                          f"got {cfg.speed.view}")
    return cfg


def _fit(data: Any) -> Fit:
    f = _table("fit", data, ("enabled", "views", "intensity"))
    fk: dict[str, Any] = {}
    if "enabled" in f:
        fk["enabled"] = _bool("fit.enabled", f["enabled"])
    if "views" in f:
        fk["views"] = _int("fit.views", f["views"], lo=2, hi=1000)
    if "intensity" in f:
        inten = _vec3("fit.intensity", f["intensity"], lo=0.0)
        for i, x in enumerate(inten):
            if x <= 0.0:
                raise ConfigError(f"fit.intensity[{i}]: expected a number > 0, got {x:g}")
        fk["intensity"] = inten
    return Fit(**fk)


def _check_fit(cfg: MatrixConfig) -> None:
    """An enabled fit needs a NeRF source to fit and enough training views to read."""
    from reference.dataset import split_counts

    if not any(g in NERF_SOURCES for g in cfg.geometries):
        raise ConfigError("fit.enabled: the fit needs a NeRF source (nerf or nerf+depth) "
                          "in matrix.geometries")
    train = split_counts(cfg.training.views)["train"]
    if cfg.fit.views > train:
        raise ConfigError(f"fit.views: expected at most the {train} training views of "
                          f"training.views = {cfg.training.views}, got {cfg.fit.views}")


def load_config(path: str | Path) -> MatrixConfig:
    """Read and validate a matrix TOML file. Raises `ConfigError` with one line."""
    data = read_toml(path, what="config", error=ConfigError)
    return config_from_dict(data, source=str(Path(path)))


def preset_names() -> list[str]:
    return sorted(p.stem for p in PRESET_DIR.glob("*.toml"))


def load_preset(name: str) -> MatrixConfig:
    """One of the shipped presets (``quick``, ``full``)."""
    path = PRESET_DIR / f"{name}.toml"
    if not path.is_file():
        raise ConfigError(f"preset: unknown preset {name!r}; expected one of "
                          f"{', '.join(preset_names())}")
    return load_config(path)
