"""Lighting conditions: a light x a colour applied to a scene, as the matrix and the benchmark
name them.

A conditions file is TOML with the matrix config's tables (`validation.config`)::

    [[lights]]                 name, position, intensity (optional: the scene's)
    [[colours]]                name, albedo, object (optional: the first sphere; an id or a
                               field name of `core.scene.Scene.objects`)

Its other sections (``matrix``, ``training``, ``speed``, ``sweeps``, ``fit``) may be there and
are ignored, so a matrix config is a conditions file. Each light x colour is one `Condition`,
named ``<light>_<colour>``, in light-major order. A colour recolours its object only; every
other object keeps the scene file's albedo. Bad input is a `ConditionsError` naming the field.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from core.fields import vec3
from core.scene import Scene, SceneError, SceneObject, Vec3

MATRIX_SECTIONS = ("matrix", "training", "speed", "sweeps", "fit")


class ConditionsError(ValueError):
    """An invalid conditions file; the message names the field."""


def resolve(scene: Scene, obj: int | str | None, field: str = "object") -> SceneObject:
    """The object named by ``obj`` (an id, a field name, or None: the first sphere);
    ValueError naming ``field`` if the scene has no such object."""
    objs = scene.objects()
    if obj is None:
        return objs[0]
    for o in objs:
        if o.id == obj or o.name == obj:
            return o
    have = ", ".join(f"{o.id} ({o.name})" for o in objs)
    raise ValueError(f"{field}: the scene has no object {obj!r}; it has {have}")


def recolour(scene: Scene, obj: int | str | None, albedo: Vec3) -> Scene:
    """``scene`` with the albedo of object ``obj`` (see `resolve`) set to ``albedo``."""
    o = resolve(scene, obj)
    if o.id == 1:
        return scene.replace(sphere_albedo=albedo)
    if o.kind == "plane":
        return scene.replace(plane_albedo=albedo)
    if o.kind == "sphere":
        i = scene.more_spheres.index(o.shape)
        more = list(scene.more_spheres)
        more[i] = replace(o.shape, albedo=albedo)
        return replace(scene, more_spheres=tuple(more))
    i = [m.name for m in scene.meshes].index(o.name)
    meshes = list(scene.meshes)
    meshes[i] = replace(o.shape, albedo=albedo)
    return replace(scene, meshes=tuple(meshes))


@dataclass(frozen=True)
class Condition:
    """One light x colour: everything that changes from the capture's scene."""

    name: str                          # "<light>_<colour>"
    light: str
    colour: str
    position: Vec3                     # the point light's position
    intensity: Vec3                    # its radiant intensity (W/sr, linear RGB)
    ambient: Vec3                      # the ambient radiance A (the scene's)
    albedo: tuple[tuple[int, Vec3], ...]  # (object id, linear albedo) for every object

    def apply(self, scene: Scene) -> Scene:
        """``scene`` under this condition: its light and every object's albedo set."""
        out = scene.replace(light_position=self.position, light_intensity=self.intensity,
                            ambient_radiance=self.ambient)
        for oid, rho in self.albedo:
            out = recolour(out, oid, rho)
        return out

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Condition:
        """The condition `to_json` wrote (an entry of a benchmark's conditions.json)."""
        return cls(d["name"], d["light"], d["colour"], tuple(d["light_position"]),
                   tuple(d["intensity"]), tuple(d["ambient"]),
                   tuple(sorted((int(k), tuple(v)) for k, v in d["albedo"].items())))

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "light": self.light, "colour": self.colour,
                "light_position": list(self.position), "intensity": list(self.intensity),
                "ambient": list(self.ambient),
                "albedo": {str(i): list(a) for i, a in self.albedo}}


def _table(name: str, v: Any, allowed: tuple[str, ...], required: tuple[str, ...]
           ) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise ConditionsError(f"{name}: expected a table, got {v!r}")
    for k in v:
        if k not in allowed:
            raise ConditionsError(f"{name}.{k}: unknown key; expected one of "
                                  f"{', '.join(allowed)}")
    for k in required:
        if k not in v:
            raise ConditionsError(f"{name}.{k}: missing")
    return v


def _name(field: str, v: Any) -> str:
    if not isinstance(v, str) or not v or not all(c.isalnum() or c in "-" for c in v):
        raise ConditionsError(f"{field}: expected a name of letters, digits and '-', got {v!r}")
    return v


def _items(data: dict[str, Any], sec: str) -> list[Any]:
    items = data.get(sec)
    if not isinstance(items, list) or not items:
        raise ConditionsError(f"{sec}: expected a non-empty array of tables ([[{sec}]])")
    return items


def _vec(field: str, v: Any, **bounds: float) -> Vec3:
    return vec3(field, v, **bounds, error=ConditionsError)


def conditions_from_dict(data: dict[str, Any], scene: Scene) -> list[Condition]:
    """Every light x colour of ``data`` (the TOML structure) as a `Condition` of ``scene``;
    `ConditionsError` naming the field for a bad table, an unknown object or a light the
    scene refuses (inside an object, not above the plane)."""
    if not isinstance(data, dict):
        raise ConditionsError("conditions: expected a table with [[lights]] and [[colours]]")
    for k in data:
        if k not in ("lights", "colours", *MATRIX_SECTIONS):
            raise ConditionsError(f"{k}: unknown section; expected lights, colours (and the "
                                  f"matrix config's {', '.join(MATRIX_SECTIONS)}, ignored)")
    lights = []
    for i, t in enumerate(_items(data, "lights")):
        f = f"lights[{i}]"
        t = _table(f, t, ("name", "position", "intensity"), ("name", "position"))
        pos = _vec(f"{f}.position", t["position"])
        inten = (_vec(f"{f}.intensity", t["intensity"], lo=0.0) if "intensity" in t
                 else scene.light.intensity)
        try:
            scene.replace(light_position=pos)
        except SceneError as e:
            raise ConditionsError(f"{f}.position: {str(e).partition(': ')[2]}") from None
        lights.append((_name(f"{f}.name", t["name"]), pos, inten))
    colours = []
    for i, t in enumerate(_items(data, "colours")):
        f = f"colours[{i}]"
        t = _table(f, t, ("name", "albedo", "object"), ("name", "albedo"))
        rho = _vec(f"{f}.albedo", t["albedo"], lo=0.0, hi=1.0)
        obj = t.get("object")
        if obj is not None and (isinstance(obj, bool) or not isinstance(obj, (int, str))):
            raise ConditionsError(f"{f}.object: expected an object id or field name, "
                                  f"got {obj!r}")
        try:
            oid = resolve(scene, obj, f"{f}.object").id
        except ValueError as e:
            raise ConditionsError(str(e)) from None
        colours.append((_name(f"{f}.name", t["name"]), oid, rho))
    for sec, names in (("lights", [n for n, *_ in lights]), ("colours", [n for n, *_ in colours])):
        if len(set(names)) != len(names):
            raise ConditionsError(f"{sec}: names must be unique, got {names}")
    base = {o.id: tuple(o.shape.albedo) for o in scene.objects()}
    out = []
    for lname, pos, inten in lights:
        for cname, oid, rho in colours:
            albedo = tuple(sorted({**base, oid: rho}.items()))
            out.append(Condition(f"{lname}_{cname}", lname, cname, pos, inten,
                                 tuple(scene.ambient.radiance), albedo))
    return out


def load_conditions(path: str | Path, scene: Scene) -> list[Condition]:
    """`conditions_from_dict` of the TOML file at ``path``."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConditionsError(f"{p}: no such file") from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConditionsError(f"{p}: unreadable: {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConditionsError(f"{p}: invalid TOML: {e}") from None
    return conditions_from_dict(data, scene)
