"""Finished work persisted one small file at a time, so a killed run resumes where it stopped.

`JsonStore` keeps one JSON document per name (a matrix cell, a sweep, the speed series); every
document carries the run's key and is ignored when the key differs (another configuration,
other code, another NeRF). `save_npz` / `load_npz` do the same for arrays. All writes are
atomic (`core.atomic`): a file is either complete or absent. `locked(path)` is an exclusive
per-key lock between processes (``fcntl.flock``; the kernel drops it when its holder dies, so
a killed worker never leaves a key locked): the first to take it builds, the others wait and
then find the result.
"""

from __future__ import annotations

import contextlib
import fcntl
import io
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from core.atomic import atomic_write_bytes, atomic_write_text


def _encode(x: Any) -> Any:
    """JSON cannot hold inf/nan portably: floats become strings "inf", "-inf", "nan"."""
    if isinstance(x, float) and not math.isfinite(x):
        return repr(x)
    if isinstance(x, dict):
        return {k: _encode(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_encode(v) for v in x]
    if isinstance(x, np.generic):
        return _encode(x.item())
    return x


def _decode(x: Any) -> Any:
    if isinstance(x, str) and x in ("inf", "-inf", "nan"):
        return float(x)
    if isinstance(x, dict):
        return {k: _decode(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_decode(v) for v in x]
    return x


def dumps(data: Any) -> str:
    return json.dumps(_encode(data), indent=1, sort_keys=False)


def loads(text: str) -> Any:
    return _decode(json.loads(text))


class JsonStore:
    """``folder/<name>.json`` documents stamped with ``run_key``."""

    def __init__(self, folder: str | Path, run_key: str) -> None:
        self.folder = Path(folder)
        self.run_key = run_key

    def path(self, name: str) -> Path:
        return self.folder / f"{name}.json"

    def load(self, name: str) -> dict[str, Any] | None:
        """The saved document, or None if absent, unreadable or from another run."""
        try:
            doc = loads(self.path(name).read_text())
        except (OSError, ValueError):
            return None
        if not isinstance(doc, dict) or doc.get("run_key") != self.run_key:
            return None
        return doc.get("data")

    def save(self, name: str, data: dict[str, Any]) -> None:
        atomic_write_text(self.path(name), dumps({"run_key": self.run_key, "data": data}))


@contextlib.contextmanager
def locked(path: str | Path):
    """Hold an exclusive lock on the file ``path`` (created if absent) for the block."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing drops the lock


def save_npz(path: str | Path, run_key: str, **arrays: np.ndarray) -> None:
    """``arrays`` under ``run_key``, atomically; not compressed (a view's geometry at
    800 x 800, k = 3 is about 130 MB: zlib took seconds of CPU to write it and again in every
    process that read it)."""
    buf = io.BytesIO()
    np.savez(buf, __run_key__=np.array(run_key), **arrays)
    atomic_write_bytes(path, buf.getvalue())


def load_npz(path: str | Path, run_key: str) -> dict[str, np.ndarray] | None:
    """The arrays saved under ``run_key``, or None."""
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["__run_key__"]) != run_key:
                return None
            return {k: z[k] for k in z.files if k != "__run_key__"}
    except (OSError, ValueError, KeyError, EOFError):
        return None
