"""A content-keyed cache of expensive build products (training datasets, NeRF checkpoints).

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
import hashlib
import json
import os
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from core.atomic import atomic_write_text
from validation.store import locked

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
