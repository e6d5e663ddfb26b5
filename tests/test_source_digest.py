"""`core.source_digest`: prose edits keep the digest, code edits change it."""

from __future__ import annotations

from pathlib import Path

from core.source_digest import code_text, source_digest

CODE = '''"""Module doc."""
def f(x):
    """Doc of f."""
    return x + 1  # a comment
'''


def test_docstrings_and_comments_do_not_count():
    edited = CODE.replace("Module doc.", "Another doc,\nlonger.").replace("# a comment", "")
    edited = edited.replace('"""Doc of f."""', '"""Doc of f, rewritten."""')
    assert code_text(edited) == code_text(CODE)


def test_code_edits_count():
    assert code_text(CODE.replace("x + 1", "x + 2")) != code_text(CODE)
    # a function whose only statement is its docstring still differs from one that returns
    only_doc = 'def g():\n    """Doc."""\n'
    assert code_text(only_doc) != code_text("def g():\n    return None\n")


def test_folder_digest(tmp_path: Path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "a.py").write_text(CODE)
    before = source_digest([pkg], tmp_path)
    (pkg / "a.py").write_text(CODE.replace("Doc of f.", "What f is."))
    assert source_digest([pkg], tmp_path) == before
    (pkg / "b.py").write_text("y = 1\n")
    assert source_digest([pkg], tmp_path) != before
