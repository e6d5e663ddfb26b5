"""Finished work persisted one small file at a time, so a killed run resumes where it stopped.

`JsonStore` keeps one JSON document per name (a matrix cell, a sweep, the speed series); every
document carries the run's key and is ignored when the key differs (another configuration,
other code, another NeRF). `save_npz` / `load_npz` do the same for arrays. All writes are
atomic (`core.atomic`): a file is either complete or absent. `locked(path)` is an exclusive
per-key lock between processes (``fcntl.flock``; the kernel drops it when its holder dies, so
a killed worker never leaves a key locked): the first to take it builds, the others wait and
then find the result.

`Cache` is a content-keyed cache of expensive build products (training datasets, NeRF
checkpoints, fits) shared between runs.

An entry is a folder ``ROOT/<kind>/<hash>/`` where ``hash`` is the sha256 of everything that
produced it (a JSON-able key: parameters, scene, code digest). Its ``manifest.json`` holds the
key and the sha256 of every file; an entry is used only if it verifies. Builds happen in a
private ``.<hash>.<pid>.partial`` folder renamed into place when complete, so a killed build
leaves no entry, only a partial folder that a later run removes once its owner is gone.
A build holds the key's lock (``ROOT/.locks/.<kind>-<hash>.lock``): concurrent runs or workers
that need the same entry build it once, the others wait for it.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import io
import json
import math
import os
import shutil
import tempfile
from collections.abc import Callable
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


# -- the cache of build products ---------------------------------------------------------
MANIFEST = "manifest.json"


def key_hash(key: Any) -> str:
    """16 hex digits of sha256 over the canonical JSON of ``key``."""
    text = json.dumps(key, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def file_digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _files(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): file_digest(p)
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name != MANIFEST}


def verify(entry: Path) -> bool:
    """True if ``entry`` has a manifest whose every file is present with its digest."""
    try:
        man = json.loads((entry / MANIFEST).read_text())
        files = man["files"]
        if not isinstance(files, dict) or not files:
            return False
        present = {str(p.relative_to(entry)) for p in entry.rglob("*")
                   if p.is_file() and p.name != MANIFEST}
        if present != set(files):
            return False
        return all(file_digest(entry / rel) == dig for rel, dig in files.items())
    except (OSError, ValueError, KeyError, TypeError):
        return False


def entry_digest(entry: Path) -> str:
    """A short digest of a verified entry's contents (its manifest's file digests)."""
    man = json.loads((entry / MANIFEST).read_text())
    return key_hash(man["files"])


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class Cache:
    """``Cache(root).get_or_build(kind, key, build)`` -> the verified entry folder."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    def path(self, kind: str, key: Any) -> Path:
        return self.root / kind / key_hash(key)

    def clean_partials(self, kind: str) -> None:
        """Remove partial builds whose process is gone (killed runs)."""
        folder = self.root / kind
        if not folder.is_dir():
            return
        for p in folder.glob(".*.partial"):
            parts = p.name.split(".")
            pid = int(parts[2]) if len(parts) > 3 and parts[2].isdigit() else -1
            if pid < 0 or not _pid_alive(pid) or pid == os.getpid():
                shutil.rmtree(p, ignore_errors=True)

    def lookup(self, kind: str, key: Any) -> Path | None:
        p = self.path(kind, key)
        return p if verify(p) else None

    def get_or_build(self, kind: str, key: Any, build: Callable[[Path], None]) -> Path:
        """The entry for ``key``; if absent or not verifying, ``build(folder)`` makes it.

        ``build`` fills an empty folder; a manifest is added and the folder moved into place.
        """
        entry = self.path(kind, key)
        if verify(entry):
            return entry
        with locked(self.root / ".locks" / f".{kind}-{entry.name}.lock"):
            if verify(entry):  # built by whoever held the lock before us
                return entry
            return self._build(kind, key, entry, build)

    def _build(self, kind: str, key: Any, entry: Path, build: Callable[[Path], None]) -> Path:
        self.clean_partials(kind)
        entry.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(dir=entry.parent,
                                    prefix=f".{entry.name}.{os.getpid()}.", suffix=".partial"))
        try:
            work = tmp / "entry"
            work.mkdir()
            build(work)
            files = _files(work)
            if not files:
                raise RuntimeError(f"cache: the build of {kind} produced no files")
            atomic_write_text(work / MANIFEST, json.dumps({"kind": kind, "key": key,
                                                           "files": files}, indent=1,
                                                          default=str))
            if entry.exists():  # a stale or corrupt entry: move it aside, then drop it
                stale = tmp / "stale"
                os.replace(entry, stale)
            try:
                os.replace(work, entry)
            except OSError:
                if not verify(entry):  # someone else won a race with a good entry, else fail
                    raise
        finally:
            with contextlib.suppress(OSError):
                shutil.rmtree(tmp)
        return entry
