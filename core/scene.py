"""The scene: spheres and triangle meshes on a square ground plane, lit by one point light.

One frozen, validated description used by `reference`, `relight`, `nerf` and `validation`.
It is read from the TOML file of the contract (``docs/DESIGN.md``); every key shown
there is accepted with its default, every other key is an error naming it. Importing this
module imports neither Mitsuba nor torch.

    >>> scene = load_scene("scene.toml")
    >>> moved = scene.replace(light_position=(0.0, 0.0, 5.0), sphere_albedo=(0.1, 0.2, 0.9))
    >>> scene.spheres, scene.meshes        # tuples; scene.sphere is scene.spheres[0]
    >>> [(o.id, o.kind, o.name) for o in scene.objects()]   # (1, 'sphere', 'sphere'), ...

``[sphere]`` or ``[[sphere]]`` (any number, at least one) and ``[[mesh]]`` (`core.mesh`).
Field names in messages: the first sphere is ``sphere``, the others ``sphere[i]`` (i its
index in the file), meshes ``mesh[i]``. Object ids (`objects`): 0 nothing, 1 the first
sphere, 2 the plane, then 3, 4, ... the other spheres and then the meshes, in file order.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from functools import partial
from pathlib import Path
from typing import Any, NamedTuple

from core import fields as checks
from core.fields import SceneError, Vec3
from core.mesh import Mesh, load_mesh
from core.tomlfile import read_toml

# the shared field checks (`core.fields`), raising SceneError
number = partial(checks.number, error=SceneError)
vec3 = partial(checks.vec3, error=SceneError)

CONTACT_TOL = 1e-5
"""How far below the plane an object's lowest point may reach and still rest on it: this
fraction of the size of the numbers its lowest z and the plane's height are made from (a
sphere: |center.z| + radius + |height|; a mesh: |translate.z| + scale max |vertex z| +
|height|). A sphere resting on the plane, center.z = height + radius as ``relight fit``
writes it, moves by at most 5e-6 of that size when its numbers are rounded to 6 significant
digits, and float32 PLY coordinates by about 6e-8: both rest on it. A sphere or a mesh
sinking further is refused."""


@dataclass(frozen=True)
class Sphere:
    center: Vec3 = (0.0, 0.0, 0.5)
    radius: float = 0.5
    albedo: Vec3 = (0.8, 0.7, 0.05)  # linear RGB diffuse reflectance rho
    specular: float = 0.4  # k_s, weight of the normalised Phong lobe
    shininess: float = 20.0  # Phong exponent N

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "center", vec3("sphere.center", self.center))
        s(self, "radius", number("sphere.radius", self.radius, lo=0.0, lo_open=True))
        s(self, "albedo", vec3("sphere.albedo", self.albedo, lo=0.0, hi=1.0))
        s(self, "specular", number("sphere.specular", self.specular, lo=0.0))
        s(self, "shininess", number("sphere.shininess", self.shininess, lo=1.0))


@dataclass(frozen=True)
class Plane:
    height: float = 0.0  # z of the ground plane
    extent: float = 4.0  # half side of the square centred at (0, 0, height)
    albedo: Vec3 = (0.8, 0.8, 0.8)

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "height", number("plane.height", self.height))
        s(self, "extent", number("plane.extent", self.extent, lo=0.0, lo_open=True))
        s(self, "albedo", vec3("plane.albedo", self.albedo, lo=0.0, hi=1.0))


@dataclass(frozen=True)
class Light:
    position: Vec3 = (0.0, 2.5, 1.5)
    intensity: Vec3 = (8.0, 8.0, 8.0)  # radiant intensity I, W/sr, linear RGB

    def __post_init__(self) -> None:
        s = object.__setattr__
        s(self, "position", vec3("light.position", self.position))
        s(self, "intensity", vec3("light.intensity", self.intensity, lo=0.0))


@dataclass(frozen=True)
class Ambient:
    radiance: Vec3 = (0.05, 0.05, 0.05)  # A; the ambient term is rho * A

    def __post_init__(self) -> None:
        object.__setattr__(self, "radiance", vec3("ambient.radiance", self.radiance, lo=0.0))


_SECTIONS = {"sphere": Sphere, "plane": Plane, "light": Light, "ambient": Ambient}


def sphere_name(i: int) -> str:
    """The field name of the i-th sphere of the file: ``sphere``, ``sphere[1]``, ..."""
    return "sphere" if i == 0 else f"sphere[{i}]"


def _sinks(low: float, height: float, size: float) -> bool:
    """Whether a lowest point at z = ``low`` lies below the plane at ``height`` by more than
    `CONTACT_TOL` x ``size`` (the magnitudes the two are made from, summed)."""
    return low < height - CONTACT_TOL * size


def _sphere_above_plane(name: str, sp: Sphere, pl: Plane) -> None:
    """Refuse a sphere (field ``name``) that reaches below the plane (`CONTACT_TOL`)."""
    bottom = sp.center[2] - sp.radius
    if _sinks(bottom, pl.height, abs(sp.center[2]) + sp.radius + abs(pl.height)):
        raise SceneError(
            f"{name}.center: sphere below the plane (center.z - radius = {bottom:.10g} < "
            f"plane.height = {pl.height:.10g}); expected center.z >= height + radius")


def _light_outside_sphere(label: str, sp: Sphere, li: Light) -> None:
    """Refuse a light inside a sphere (``label``: "the sphere" or its field name)."""
    dist = math.dist(li.position, sp.center)
    if dist <= sp.radius:
        raise SceneError(
            f"light.position: inside {label} (distance to centre {dist:g} <= radius "
            f"{sp.radius:g}); expected a point outside it")


class SceneObject(NamedTuple):
    """One object of the scene: its id (mask and label value), kind (``sphere``, ``plane``,
    ``mesh``), field name (``sphere``, ``plane``, ``sphere[1]``, ``mesh[0]``) and the
    `Sphere`, `Plane` or `Mesh` itself (its ``albedo``; spheres and meshes also
    ``specular`` and ``shininess``)."""

    id: int
    kind: str
    name: str
    shape: Any


@dataclass(frozen=True)
class Scene:
    """Spheres and meshes on a plane under a point light. Validated on construction.

    ``sphere`` is the first sphere, ``more_spheres`` the others (``spheres`` gives all),
    ``meshes`` the `core.mesh.Mesh` objects. Raises `SceneError` (a `ValueError`) naming the
    field for: wrong types or lengths, non-finite or negative values, a sphere below the
    plane (``center.z - radius < height``) or a mesh below it (its lowest vertex), each
    beyond `CONTACT_TOL`, a light not above the plane, inside a sphere or inside a mesh's
    bounding box.
    """

    sphere: Sphere = field(default_factory=Sphere)
    plane: Plane = field(default_factory=Plane)
    light: Light = field(default_factory=Light)
    ambient: Ambient = field(default_factory=Ambient)
    more_spheres: tuple[Sphere, ...] = ()
    meshes: tuple[Mesh, ...] = ()

    def __post_init__(self) -> None:
        for name, cls in _SECTIONS.items():
            if not isinstance(getattr(self, name), cls):
                raise SceneError(f"{name}: expected a {cls.__name__}, got {getattr(self, name)!r}")
        object.__setattr__(self, "more_spheres", tuple(self.more_spheres))
        object.__setattr__(self, "meshes", tuple(self.meshes))
        for i, sp in enumerate(self.more_spheres, start=1):
            if not isinstance(sp, Sphere):
                raise SceneError(f"{sphere_name(i)}: expected a Sphere, got {sp!r}")
        for i, m in enumerate(self.meshes):
            if not isinstance(m, Mesh):
                raise SceneError(f"mesh[{i}]: expected a Mesh, got {m!r}")
        sp, pl, li = self.sphere, self.plane, self.light
        _sphere_above_plane(sphere_name(0), sp, pl)
        if li.position[2] <= pl.height:
            raise SceneError(
                f"light.position: not above the plane (z = {li.position[2]:g} <= "
                f"plane.height = {pl.height:g}); expected z > height")
        _light_outside_sphere("the sphere", sp, li)
        for i, other in enumerate(self.more_spheres, start=1):
            _sphere_above_plane(sphere_name(i), other, pl)
            _light_outside_sphere(sphere_name(i), other, li)
        for i, m in enumerate(self.meshes):
            lo, hi = m.bounds
            tz = m.translate[2]
            size = abs(tz) + max(abs(lo[2] - tz), abs(hi[2] - tz)) + abs(pl.height)
            if _sinks(float(lo[2]), pl.height, size):
                raise SceneError(
                    f"mesh[{i}].translate: mesh below the plane (lowest z = {lo[2]:.10g} < "
                    f"plane.height = {pl.height:.10g}); expected every vertex at z >= height")
            if all(lo[j] <= li.position[j] <= hi[j] for j in range(3)):
                box = ", ".join(f"[{a:g}, {b:g}]" for a, b in zip(lo, hi, strict=True))
                raise SceneError(
                    f"light.position: inside the bounding box of mesh[{i}] ({box}); "
                    f"expected a point outside it")

    # -- objects ------------------------------------------------------------------------------
    @property
    def spheres(self) -> tuple[Sphere, ...]:
        """Every sphere, the first (``sphere``) first."""
        return (self.sphere, *self.more_spheres)

    def objects(self) -> tuple[SceneObject, ...]:
        """Every object in id order: 1 first sphere, 2 plane, 3, ... other spheres, meshes."""
        objs = [SceneObject(1, "sphere", "sphere", self.sphere),
                SceneObject(2, "plane", "plane", self.plane)]
        for i, sp in enumerate(self.more_spheres, start=1):
            objs.append(SceneObject(len(objs) + 1, "sphere", sphere_name(i), sp))
        for i, m in enumerate(self.meshes):
            objs.append(SceneObject(len(objs) + 1, "mesh", f"mesh[{i}]", m))
        return tuple(objs)

    @property
    def is_single_sphere(self) -> bool:
        """One sphere and no mesh: the scene the 2022 report's tricks are defined for."""
        return not self.more_spheres and not self.meshes

    # -- construction -----------------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict[str, Any], base: str | Path = ".") -> Scene:
        """Build from the TOML structure; unknown sections or keys are errors naming them.
        ``base`` is the folder mesh files are relative to (the scene file's)."""
        if not isinstance(data, dict):
            raise SceneError(f"scene: expected a table of sections, got {type(data).__name__}")
        parts: dict[str, Any] = {}
        for key, value in data.items():
            if key == "mesh":
                tables = value if isinstance(value, list) else [value]
                parts["meshes"] = tuple(load_mesh(t, Path(base), f"mesh[{i}]")
                                        for i, t in enumerate(tables))
                continue
            if key not in _SECTIONS:
                raise SceneError(
                    f"{key}: unknown section; expected one of {', '.join(_SECTIONS)}, mesh")
            sec = _SECTIONS[key]
            if key == "sphere" and isinstance(value, list):
                if not value:
                    raise SceneError("sphere: expected at least one sphere")
                spheres = [_section(sphere_name(i), sec, t) for i, t in enumerate(value)]
                parts["sphere"], parts["more_spheres"] = spheres[0], tuple(spheres[1:])
                continue
            parts[key] = _section(key, sec, value)
        return cls(**parts)

    def to_dict(self) -> dict[str, Any]:
        """The TOML structure (a one-sphere, mesh-free scene gives exactly the four
        sections; more spheres make ``sphere`` a list, meshes add ``mesh``)."""
        def plain(obj):
            return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(obj).items()}
        out: dict[str, Any] = {name: plain(getattr(self, name)) for name in _SECTIONS}
        if self.more_spheres:
            out["sphere"] = [plain(s) for s in self.spheres]
        if self.meshes:
            out["mesh"] = [m.to_dict() for m in self.meshes]
        return out

    def to_toml(self) -> str:
        """TOML text that `load_scene` reads back to an equal scene (mesh files by their
        absolute path)."""
        def value(v):
            if isinstance(v, str):
                return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
            if isinstance(v, list):
                return "[" + ", ".join(repr(float(x)) for x in v) + "]"
            return repr(float(v))

        lines = []
        for name, sec in self.to_dict().items():
            tables = sec if isinstance(sec, list) else [sec]
            head = f"[[{name}]]" if isinstance(sec, list) else f"[{name}]"
            for t in tables:
                lines.append(head)
                lines += [f"{k} = {value(v)}" for k, v in t.items()]
                lines.append("")
        return "\n".join(lines)

    def replace(self, **changes: Any) -> Scene:
        """A copy with fields changed, named ``<section>_<key>``: ``light_position=...``
        (``sphere_*`` is the first sphere)."""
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
        """A short stable hash of every value (and of every mesh file's bytes), for caches."""
        import hashlib

        text = self.to_toml() + "".join(m.digest for m in self.meshes)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def _section(name: str, sec: type, value: Any):
    """``sec(**value)`` with unknown keys refused and messages naming ``name``."""
    if not isinstance(value, dict):
        raise SceneError(f"{name}: expected a table, got {value!r}")
    allowed = [f.name for f in fields(sec)]
    for k in value:
        if k not in allowed:
            raise SceneError(f"{name}.{k}: unknown key; expected one of {', '.join(allowed)}")
    if sec is not Sphere or name == "sphere":
        return sec(**value)
    try:
        return sec(**value)
    except SceneError as e:  # Sphere names itself "sphere."; this one is sphere[i]
        msg = str(e)
        raise SceneError(name + msg[len("sphere"):] if msg.startswith("sphere.") else msg) \
            from None


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene TOML file. Raises `SceneError` with a one-line message."""
    return Scene.from_dict(read_toml(path, what="scene", error=SceneError),
                           base=Path(path).parent)
