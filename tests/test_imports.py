"""The packages import one way: no import cycles, and no upward imports.

The layers, lowest first: ``core``; ``reference`` and ``nerf``; ``relight``; ``validation``.
A module imports only its own package or a lower layer (``reference`` and ``nerf`` not each
other), imports inside functions included. The graph is read from the source (`ast`), so
the test imports nothing it checks; each rule is shown to bite on a graph built to break it.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("core", "reference", "nerf", "relight", "validation")
RANK = {"core": 0, "reference": 1, "nerf": 1, "relight": 2, "validation": 3}


def _modules(root: Path) -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for p in sorted((root / pkg).rglob("*.py")):
            parts = list(p.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = p
    return out


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """{module: the modules of these packages it imports}, from the source."""
    mods = _modules(root)

    def resolve(name: str) -> str | None:
        parts = name.split(".")
        while parts:
            if ".".join(parts) in mods:
                return ".".join(parts)
            parts.pop()
        return None

    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, p in mods.items():
        pkg = m.split(".") if p.name == "__init__.py" else m.split(".")[:-1]
        for node in ast.walk(ast.parse(p.read_text(), str(p))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = (".".join(pkg[:len(pkg) - node.level + 1] + [node.module or ""])
                        .strip(".") if node.level else node.module or "")
                names = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base
                         for a in node.names]
            else:
                continue
            graph[m] |= {t for n in names if (t := resolve(n)) and t != m}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while (w := stack.pop()) != v:
                on.discard(w)
                comp.append(w)
            on.discard(v)
            if comp:
                out.append(sorted([v, *comp]))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def upward(graph: dict[str, set[str]]) -> list[str]:
    """Every import of a higher layer, or of the sibling layer (reference <-> nerf)."""
    bad = []
    for a, targets in graph.items():
        pa = a.split(".")[0]
        for b in sorted(targets):
            pb = b.split(".")[0]
            if pa != pb and RANK[pb] >= RANK[pa]:
                bad.append(f"{a} -> {b}")
    return bad


def test_no_import_cycles():
    assert cycles(import_graph()) == []


def test_no_upward_imports():
    assert upward(import_graph()) == []


def test_the_rules_bite_on_a_broken_graph():
    g = import_graph()
    g["nerf.grid"] = g["nerf.grid"] | {"nerf.field"}  # nerf.field imports nerf.grid
    assert any({"nerf.field", "nerf.grid"} <= set(c) for c in cycles(g))
    g = import_graph()
    g["core.scene"] = g["core.scene"] | {"validation.config"}
    g["reference.dataset"] = g["reference.dataset"] | {"nerf.data"}
    assert upward(g) == ["core.scene -> validation.config", "reference.dataset -> nerf.data"]


def imported_test_modules(source: str) -> set[str]:
    """The ``test_*`` modules that ``source`` (a module's text) imports."""
    out = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("test_")}
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("test_"):
            out.add(node.module)
    return out




def test_no_test_module_imports_another():
    """What tests share lives in tests/conftest.py (fixtures) or a helper module (not
    ``test_*``), so a test module's collection never runs another's module-level code."""
    bad = {p.name: imported_test_modules(p.read_text())
           for p in sorted((ROOT / "tests").glob("*.py"))}
    assert {k: v for k, v in bad.items() if v} == {}
    assert imported_test_modules("import numpy\nfrom test_x import y\n") == {"test_x"}  # it bites
    assert imported_test_modules("import test_y as t\nfrom toy_field import f\n") == {"test_y"}
