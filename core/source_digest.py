"""A digest of Python source that changes when the code does, not when its prose does.

Cached build products (NeRF checkpoints, fitted scenes, numba kernels) are keyed by the code
that produced them. The digest hashes each module's syntax tree with its docstrings left out
(comments never reach the tree), so rewriting a docstring or a comment keeps every cache entry,
while any change to what runs makes a new one.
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


def source_digest(folders: Iterable[Path], root: Path) -> str:
    """sha256 (16 hex) over every ``*.py`` under ``folders``: each file's path relative to
    ``root`` and its `code_text`."""
    h = hashlib.sha256()
    for folder in folders:
        for p in sorted(Path(folder).rglob("*.py")):
            if "__pycache__" in p.parts:
                continue
            h.update(str(p.relative_to(root)).encode())
            h.update(code_text(p.read_text(encoding="utf-8")).encode())
    return h.hexdigest()[:16]
