"""Console scripts (``[project.scripts]`` of pyproject.toml): one per command, each the same
as its ``python -m`` form.

    relight-reference  = python -m reference        (render | dataset: Mitsuba truth)
    relight-nerf       = python -m nerf             (train | render)
    relight            = python -m relight          (relight cameras; fit)
    relight-matrix     = python -m validation       (= validation/run_matrix.py)
    relight-score      = python -m validation.score (score renders against a reference tree)

Each returns the exit code: 0 on success, 2 with one line on bad input.
"""

from __future__ import annotations

from core.cli import run


def reference() -> int:
    from reference.cli import entry

    return entry()


def nerf() -> int:
    from nerf.__main__ import PROG, main

    return run(main, prog=PROG)


def relight() -> int:
    from relight.cli import entry

    return entry()


def matrix() -> int:
    from validation.run_matrix import PROG, main

    return run(main, prog=PROG)


def score() -> int:
    from validation.score import entry

    return entry()
