"""One way in: every console script of pyproject.toml answers ``--help``; ``python -m
validation`` is the matrix command; nothing outside tests/ reaches into tests/ or outside the
repository, and the independent closed form imports neither Mitsuba nor torch."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPTS = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]


def py(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)


def tracked(*suffixes: str) -> list[Path]:
    """Files of the checkout outside tests/ (git's list; the tree itself without git)."""
    r = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True)
    if r.returncode == 0:
        files = [ROOT / f for f in r.stdout.splitlines()]
    else:
        skip = {".git", ".venv", "out", ".cache", "tests"}
        files = [p for p in ROOT.rglob("*") if p.is_file()
                 and not skip & set(p.relative_to(ROOT).parts)]
    return [f for f in files if f.is_file() and f.relative_to(ROOT).parts[0] != "tests"
            and (not suffixes or f.suffix in suffixes)]


@pytest.mark.parametrize("name", sorted(SCRIPTS))
@pytest.mark.slow
def test_console_script_answers_help(name):
    module, func = SCRIPTS[name].split(":")
    r = py("-c", f"import sys; sys.argv = [{name!r}, '--help']; from {module} import {func}; "
           f"sys.exit({func}())")
    assert r.returncode == 0 and "usage:" in r.stdout, r.stderr[-800:]


def test_console_script_bad_input_is_one_line_exit_2():
    module, func = SCRIPTS["relight-score"].split(":")
    r = py("-c", "import sys; sys.argv = ['relight-score', '--truth', '/nonexistent', "
           "'--pred', '/nonexistent', '--out', '/nonexistent/o']; "
           f"from {module} import {func}; sys.exit({func}())")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "--truth" in r.stderr


def test_python_m_validation_is_the_matrix_command():
    a, b = py("-m", "validation", "--help"), py("validation/run_matrix.py", "--help")
    assert a.returncode == 0 and a.stdout == b.stdout
    bad = py("-m", "validation", "--config", "/nonexistent/m.toml")
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr


def test_closed_form_imports_neither_mitsuba_nor_torch():
    r = py("-c", "import sys, reference.closed_form; "
           "print(sorted(m for m in ('mitsuba', 'drjit', 'torch') if m in sys.modules))")
    assert r.returncode == 0 and r.stdout.strip() == "[]", r.stderr


def test_benchmarks_neither_import_tests_nor_edit_sys_path():
    bad = [f"{p.relative_to(ROOT)}: {line.strip()}" for p in tracked(".py")
           if p.parts[len(ROOT.parts)] == "benchmarks"
           for line in p.read_text().splitlines()
           if "sys.path" in line or re.match(r"\s*(from|import)\s+tests\b", line)]
    assert not bad, bad


def test_nothing_outside_tests_points_outside_the_repository():
    needle = "../" + "shared"
    bad = [str(p.relative_to(ROOT)) for p in tracked()
           if needle in p.read_bytes().decode("utf-8", "replace")]
    assert not bad, bad
