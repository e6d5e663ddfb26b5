"""A digest of Python source that changes when the code does, not when its prose does.

Cached build products (NeRF checkpoints, fitted scenes, numba kernels) are keyed by the code
that produced them. The digest hashes each module's syntax tree with its docstrings left out
(comments never reach the tree), so rewriting a docstring or a comment keeps every cache entry,
while any change to what runs makes a new one. A process keeps each file's tree text by
the digest of its bytes, so asking again (a run asks once per cache it keys) parses only the
files that changed.
"""

from __future__ import annotations

import ast
import hashlib
from collections.abc import Iterable
from pathlib import Path

_DOC_OWNERS = (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)


def code_text(source: str) -> str:
    """The syntax tree of ``source`` without docstrings, as text (no line numbers)."""
    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (isinstance(node, _DOC_OWNERS) and body and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree, include_attributes=False)


_TEXT: dict[bytes, str] = {}  # sha256 of a file's bytes -> its code_text


def _file_text(p: Path) -> str:
    raw = p.read_bytes()
    key = hashlib.sha256(raw).digest()
    if key not in _TEXT:
        _TEXT[key] = code_text(raw.decode("utf-8"))
    return _TEXT[key]


def source_digest(folders: Iterable[Path], root: Path) -> str:
    """sha256 (16 hex) over every ``*.py`` under ``folders``: each file's path relative to
    ``root`` and its `code_text`."""
    h = hashlib.sha256()
    for folder in folders:
        for p in sorted(Path(folder).rglob("*.py")):
            if "__pycache__" in p.parts:
                continue
            h.update(str(p.relative_to(root)).encode())
            h.update(_file_text(p).encode())
    return h.hexdigest()[:16]
