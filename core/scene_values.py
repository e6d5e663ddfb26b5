"""The scene file's error and value checks: `SceneError`, one number, a list of three.

Every section of the scene validates its values with these, `core.scene`'s and
`core.mesh`'s alike, so they sit below both (the mesh is part of the scene, and the scene
module imports it). Messages name the field and what was expected.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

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
