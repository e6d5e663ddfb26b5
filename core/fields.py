"""Field checks shared by every input file: a number, an integer, three numbers, a boolean.

The scene and its meshes (`core.scene`, `core.mesh`), the NeRF's training config
(`nerf.config`) and the matrix config (`validation.config`) check their values with these, so
a field is refused with the same one-line message whichever file it is in: the message names
the field (``sphere.radius``, ``config.res``, ``matrix.resolution``) and what was expected.
Each check raises ``error`` (default `FieldError`), so a caller raises its own error type.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

Vec3 = tuple[float, float, float]


class FieldError(ValueError):
    """A refused value; the message names the field and what was expected."""


class SceneError(FieldError):
    """An invalid scene; the message names the field and what was expected."""


def number(name: str, value: Any, *, lo: float | None = None, hi: float | None = None,
           lo_open: bool = False, error: type[Exception] = FieldError) -> float:
    """``value`` as a finite float in [lo, hi] (``lo_open``: above ``lo``), else ``error``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise error(f"{name}: expected a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise error(f"{name}: expected a finite number, got {v}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        op = ">" if lo_open else ">="
        raise error(f"{name}: expected a number {op} {lo:g}, got {v:g}")
    if hi is not None and v > hi:
        raise error(f"{name}: expected a number <= {hi:g}, got {v:g}")
    return v


def integer(name: str, value: Any, *, lo: int = 1, hi: int | None = None,
            error: type[Exception] = FieldError) -> int:
    """``value`` as an int in [lo, hi] (``hi`` None: no upper bound), else ``error``; a bool
    or a float (even 6.0) is refused."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise error(f"{name}: expected an integer, got {value!r}")
    if value < lo or (hi is not None and value > hi):
        bound = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise error(f"{name}: expected an integer {bound}, got {value}")
    return int(value)


def vec3(name: str, value: Any, *, lo: float | None = None, hi: float | None = None,
         error: type[Exception] = FieldError) -> Vec3:
    """``value`` as three finite floats, each in [lo, hi] (named ``name[i]``), else
    ``error``."""
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise error(f"{name}: expected a list of 3 numbers, got {value!r}")
    if len(value) != 3:
        raise error(f"{name}: expected a list of 3 numbers, got {len(value)} values")
    return tuple(number(f"{name}[{i}]", v, lo=lo, hi=hi, error=error)  # type: ignore[return-value]
                 for i, v in enumerate(value))


def boolean(name: str, value: Any, *, error: type[Exception] = FieldError) -> bool:
    """``value`` if it is true or false, else ``error``."""
    if not isinstance(value, bool):
        raise error(f"{name}: expected true or false, got {value!r}")
    return value
