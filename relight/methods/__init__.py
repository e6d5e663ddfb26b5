"""The registry of relighting methods: ``get(name)``, ``names()``, ``register(method)``.

Each method is one module defining ``METHOD`` (a `relight.methods.base.KernelMethod`);
adding one is a new module plus an entry in ``_MODULES`` (or a call to `register`).
Modules are imported on first use, so listing names compiles nothing.
"""

from __future__ import annotations

import importlib

from relight.methods.base import KernelMethod

_MODULES = {
    "exact": "relight.methods.exact",
    "approx": "relight.methods.approx",
    "stylized": "relight.methods.stylized",
}
_LOADED: dict[str, KernelMethod] = {}


def names() -> list[str]:
    return sorted(set(_MODULES) | set(_LOADED))


def register(method: KernelMethod) -> None:
    """Add (or replace) a method under ``method.name``."""
    _LOADED[method.name] = method


def get(name: str) -> KernelMethod:
    """The method called ``name``. Raises ValueError naming the known methods."""
    if name in _LOADED:
        return _LOADED[name]
    if not isinstance(name, str) or name not in _MODULES:
        raise ValueError(f"method: unknown method {name!r}; expected one of "
                         f"{', '.join(names())}")
    method = importlib.import_module(_MODULES[name]).METHOD
    _LOADED[name] = method
    return method


__all__ = ["KernelMethod", "get", "names", "register"]
