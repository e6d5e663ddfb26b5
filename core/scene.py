"""The scene: a sphere resting on a square ground plane, lit by one point light.

One frozen, validated description used by `reference`, `relight`, `nerf` and `validation`.
It is read from the TOML file of the contract (``docs/DESIGN.md``); every key shown
there is accepted with its default, every other key is an error naming it. Importing this
module imports neither Mitsuba nor torch.

    >>> scene = load_scene("scene.toml")
    >>> moved = scene.replace(light_position=(0.0, 0.0, 5.0), sphere_albedo=(0.1, 0.2, 0.9))
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from core.tomlfile import read_toml

Vec3 = tuple[float, float, float]


class SceneError(ValueError):
    """An invalid scene; the message names the field and what was expected."""


def _vec3(name: str, value: Any, *, lo: float | None = None, hi: float | None = None) -> Vec3:
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise SceneError(f"{name}: expected a list of 3 numbers, got {value!r}")
    if len(value) != 3:
        raise SceneError(f"{name}: expected a list of 3 numbers, got {len(value)} values")
    return tuple(_num(f"{name}[{i}]", v, lo=lo, hi=hi) for i, v in enumerate(value))  # type: ignore[return-value]


def _num(name: str, value: Any, *, lo: float | None = None, hi: float | None = None,
         lo_open: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise SceneError(f"{name}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise SceneError(f"{name}: expected a finite number, got {v}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        op = ">" if lo_open else ">="
        raise SceneError(f"{name}: expected a number {op} {lo:g}, got {v:g}")
    if hi is not None and v > hi:
        raise SceneError(f"{name}: expected a number <= {hi:g}, got {v:g}")
    return v


@dataclass(frozen=True)
class Sphere:
    center: Vec3 = (0.0, 0.0, 0.5)
    radius: float = 0.5
    albedo: Vec3 = (0.8, 0.7, 0.05)  # linear RGB diffuse reflectance rho
    specular: float = 0.4  # k_s, weight of the normalised Phong lobe
    shininess: float = 20.0  # Phong exponent N

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "center", _vec3("sphere.center", self.center))
        s(self, "radius", _num("sphere.radius", self.radius, lo=0.0, lo_open=True))
        s(self, "albedo", _vec3("sphere.albedo", self.albedo, lo=0.0, hi=1.0))
        s(self, "specular", _num("sphere.specular", self.specular, lo=0.0))
        s(self, "shininess", _num("sphere.shininess", self.shininess, lo=1.0))


@dataclass(frozen=True)
class Plane:
    height: float = 0.0  # z of the ground plane
    extent: float = 4.0  # half side of the square centred at (0, 0, height)
    albedo: Vec3 = (0.8, 0.8, 0.8)

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "height", _num("plane.height", self.height))
        s(self, "extent", _num("plane.extent", self.extent, lo=0.0, lo_open=True))
        s(self, "albedo", _vec3("plane.albedo", self.albedo, lo=0.0, hi=1.0))


@dataclass(frozen=True)
class Light:
    position: Vec3 = (0.0, 2.5, 1.5)
    intensity: Vec3 = (8.0, 8.0, 8.0)  # radiant intensity I, W/sr, linear RGB

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "position", _vec3("light.position", self.position))
        s(self, "intensity", _vec3("light.intensity", self.intensity, lo=0.0))


@dataclass(frozen=True)
class Ambient:
    radiance: Vec3 = (0.05, 0.05, 0.05)  # A; the ambient term is rho * A

    def __post_init__(self) -> None:
        object.__setattr__(self, "radiance", _vec3("ambient.radiance", self.radiance, lo=0.0))


_SECTIONS = {"sphere": Sphere, "plane": Plane, "light": Light, "ambient": Ambient}


@dataclass(frozen=True)
class Scene:
    """Sphere on a plane under a point light. Validated on construction.

    Raises `SceneError` (a `ValueError`) naming the field for: wrong types or lengths,
    non-finite or negative values, a sphere below the plane (``center.z - radius < height``),
    a light inside the sphere or not above the plane.
    """

    sphere: Sphere = field(default_factory=Sphere)
    plane: Plane = field(default_factory=Plane)
    light: Light = field(default_factory=Light)
    ambient: Ambient = field(default_factory=Ambient)

    def __post_init__(self) -> None:
        for name, cls in _SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                raise SceneError(f"{name}: expected a {cls.__name__}, got {getattr(self, name)!r}")
        sp, pl, li = self.sphere, self.plane, self.light
        bottom = sp.center[2] - sp.radius
        if bottom < pl.height - 1e-12:
            raise SceneError(
                f"sphere.center: sphere below the plane (center.z - radius = {bottom:g} < "
                f"plane.height = {pl.height:g}); expected center.z >= height + radius")
        if li.position[2] <= pl.height:
            raise SceneError(
                f"light.position: not above the plane (z = {li.position[2]:g} <= "
                f"plane.height = {pl.height:g}); expected z > height")
        dist = math.dist(li.position, sp.center)
        if dist <= sp.radius:
            raise SceneError(
                f"light.position: inside the sphere (distance to centre {dist:g} <= radius "
                f"{sp.radius:g}); expected a point outside it")

    # -- construction -----------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Scene:
        """Build from the TOML structure; unknown sections or keys are errors naming them."""
        if not isinstance(data, dict):
            raise SceneError(f"scene: expected a table of sections, got {type(data).__name__}")
        parts = {}
        for key, value in data.items():
            if key not in _SECTIONS:
                raise SceneError(
                    f"{key}: unknown section; expected one of {', '.join(_SECTIONS)}")
            sec = _SECTIONS[key]
            if not isinstance(value, dict):
                raise SceneError(f"{key}: expected a table, got {value!r}")
            allowed = [f.name for f in fields(sec)]
            for k in value:
                if k not in allowed:
                    raise SceneError(
                        f"{key}.{k}: unknown key; expected one of {', '.join(allowed)}")
            parts[key] = sec(**value)
        return cls(**parts)

    def to_dict(self) -> dict[str, dict[str, Any]]:
        return {name: {k: list(v) if isinstance(v, tuple) else v
                       for k, v in asdict(getattr(self, name)).items()} for name in _SECTIONS}

    def to_toml(self) -> str:
        """TOML text that `load_scene` reads back to an equal scene."""
        lines = []
        for name, sec in self.to_dict().items():
            lines.append(f"[{name}]")
            for k, v in sec.items():
                val = "[" + ", ".join(repr(float(x)) for x in v) + "]" if isinstance(v, list) \
                    else repr(float(v))
                lines.append(f"{k} = {val}")
            lines.append("")
        return "\n".join(lines)

    def replace(self, **changes: Any) -> Scene:
        """A copy with fields changed, named ``<section>_<key>``: ``light_position=...``."""
        sections: dict[str, dict[str, Any]] = {}
        for key, value in changes.items():
            sec, _, k = key.partition("_")
            if sec not in _SECTIONS or k not in [f.name for f in fields(_SECTIONS[sec])]:
                raise SceneError(f"{key}: unknown field; expected <section>_<key>, "
                                 f"e.g. light_position")
            sections.setdefault(sec, {})[k] = value
        return replace(self, **{s: replace(getattr(self, s), **kv) for s, kv in sections.items()})

    # -- derived quantities used everywhere ---------------------------------------------------
    @property
    def key(self) -> str:
        """A short stable hash of every value, for caches."""
        import hashlib

        return hashlib.sha256(self.to_toml().encode()).hexdigest()[:16]


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene TOML file. Raises `SceneError` with a one-line message."""
    return Scene.from_dict(read_toml(path, what="scene", error=SceneError))
