"""A triangle mesh of the scene: a PLY file placed in the world, with a Phong material.

    >>> m = load_mesh({"file": "torus.ply", "translate": [0, 0, 0.25]}, base=Path("scenes"))
    >>> m.vertices.shape, m.faces.shape, m.normals.shape      # (V, 3), (F, 3), (V, 3)

World vertices are ``R_z(rotate_z_deg) (scale * v) + translate`` (float64, read-only).
Normals are the PLY's own (rotated, unit length) when it has ``nx, ny, nz``, else smooth vertex
normals as Mitsuba computes them (``Mesh::recompute_vertex_normals``: the unit face normals
summed with the face's angle at the vertex as weight, then normalised). Numpy only.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from core import fields
from core.fields import SceneError
from core.ply import PlyError, read_ply

# the shared field checks (`core.fields`), raising SceneError
number = partial(fields.number, error=SceneError)
vec3 = partial(fields.vec3, error=SceneError)

MESH_KEYS = ("file", "translate", "rotate_z_deg", "scale", "albedo", "specular", "shininess")


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def angle_weighted_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """(V, 3) unit vertex normals: sum over faces of unit face normal x corner angle.
    v (V, 3) float64, f (F, 3) int. A vertex in no face (or a degenerate fan) gets 0."""
    p = v[f]  # (F, 3, 3)
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    fn_len = np.linalg.norm(fn, axis=-1, keepdims=True)
    fn = np.divide(fn, fn_len, out=np.zeros_like(fn), where=fn_len > 0)
    out = np.zeros_like(v)
    for j in range(3):
        d0 = p[:, (j + 1) % 3] - p[:, j]
        d1 = p[:, (j + 2) % 3] - p[:, j]
        d0 /= np.maximum(np.linalg.norm(d0, axis=-1, keepdims=True), 1e-300)
        d1 /= np.maximum(np.linalg.norm(d1, axis=-1, keepdims=True), 1e-300)
        angle = np.arccos(np.clip(np.sum(d0 * d1, axis=-1), -1.0, 1.0))
        np.add.at(out, f[:, j], fn * angle[:, None])
    length = np.linalg.norm(out, axis=-1, keepdims=True)
    return np.divide(out, length, out=np.zeros_like(out), where=length > 0)


@dataclass(frozen=True)
class Mesh:
    """One ``[[mesh]]`` entry. ``source_*`` are the PLY's arrays as read; ``vertices``,
    ``normals`` (V, 3) float64 and ``faces`` (F, 3) int64 are the world-space ones (derived,
    read-only). Equality and hashing use the file's digest, the placement and the material."""

    file: str
    source_vertices: np.ndarray = field(repr=False, compare=False)
    source_faces: np.ndarray = field(repr=False, compare=False)
    source_normals: np.ndarray | None = field(repr=False, compare=False)
    digest: str = ""  # sha256 of the file's bytes (first 16 hex digits)
    translate: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotate_z_deg: float = 0.0
    scale: float = 1.0
    albedo: tuple[float, float, float] = (0.2, 0.6, 0.3)
    specular: float = 0.3
    shininess: float = 15.0
    name: str = field(default="mesh[0]", compare=False)
    vertices: np.ndarray = field(init=False, repr=False, compare=False)
    faces: np.ndarray = field(init=False, repr=False, compare=False)
    normals: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        s, n = object.__setattr__, self.name
        s(self, "translate", vec3(f"{n}.translate", self.translate))
        s(self, "rotate_z_deg", number(f"{n}.rotate_z_deg", self.rotate_z_deg))
        s(self, "scale", number(f"{n}.scale", self.scale, lo=0.0, lo_open=True))
        s(self, "albedo", vec3(f"{n}.albedo", self.albedo, lo=0.0, hi=1.0))
        s(self, "specular", number(f"{n}.specular", self.specular, lo=0.0))
        s(self, "shininess", number(f"{n}.shininess", self.shininess, lo=1.0))
        a = math.radians(self.rotate_z_deg)
        rot = np.array([[math.cos(a), -math.sin(a), 0.0], [math.sin(a), math.cos(a), 0.0],
                        [0.0, 0.0, 1.0]])
        v = (self.scale * np.asarray(self.source_vertices, np.float64)) @ rot.T \
            + np.asarray(self.translate)
        f = np.asarray(self.source_faces, np.int64)
        if self.source_normals is None:
            nrm = angle_weighted_normals(v, f)
        else:
            nrm = np.asarray(self.source_normals, np.float64) @ rot.T
            length = np.linalg.norm(nrm, axis=-1, keepdims=True)
            nrm = np.divide(nrm, length, out=np.zeros_like(nrm), where=length > 0)
        s(self, "vertices", _readonly(v))
        s(self, "faces", _readonly(f))
        s(self, "normals", _readonly(nrm))

    @property
    def has_normals(self) -> bool:
        """Whether the PLY carries its own vertex normals."""
        return self.source_normals is not None

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo (3,), hi (3,)) of the world-space vertices."""
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    def to_dict(self) -> dict[str, Any]:
        return {"file": self.file, "translate": list(self.translate),
                "rotate_z_deg": self.rotate_z_deg, "scale": self.scale,
                "albedo": list(self.albedo), "specular": self.specular,
                "shininess": self.shininess}


def load_mesh(spec: dict[str, Any], base: Path, name: str = "mesh[0]") -> Mesh:
    """A `Mesh` from one ``[[mesh]]`` table; ``file`` is relative to ``base`` (the scene
    file's folder). Raises `core.fields.SceneError` naming ``<name>.<key>``."""
    if not isinstance(spec, dict):
        raise SceneError(f"{name}: expected a table, got {spec!r}")
    for k in spec:
        if k not in MESH_KEYS:
            raise SceneError(f"{name}.{k}: unknown key; expected one of {', '.join(MESH_KEYS)}")
    if "file" not in spec:
        raise SceneError(f"{name}.file: missing; expected the path of a PLY file")
    if not isinstance(spec["file"], str) or not spec["file"]:
        raise SceneError(f"{name}.file: expected a path, got {spec['file']!r}")
    path = (Path(base) / spec["file"]).resolve()
    try:
        v, f, nrm = read_ply(path)
    except PlyError as e:
        raise SceneError(f"{name}.file: cannot read the PLY mesh {spec['file']!r}: {e}") \
            from None
    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    rest = {k: spec[k] for k in MESH_KEYS[1:] if k in spec}
    return Mesh(file=str(path), source_vertices=_readonly(v), source_faces=_readonly(f),
                source_normals=None if nrm is None else _readonly(nrm), digest=digest,
                name=name, **rest)
