"""How far a reader follows the matrix configuration: stops and returns through the files.

    python -m scripts.trace_config [--preset quick | --config M.toml] [--every] [--out DIR]

It runs the matrix in this process (``validation.run_matrix.main``, serial) under
``sys.setprofile`` and records each call, into this repository's code, of a function that is
handed the configuration or a piece of it (an instance of a dataclass `validation.config`
defines: the matrix, its training, speed, sweeps, fit, lights and colours) among its
arguments, or as an attribute of ``self``. The files of those calls, in order, with runs of
one file merged, are the stops; a stop in a file already left before is a return. Calls
inside the configuration's own module (its parsing) are not stops: the trace follows the
configuration once it is made. The default configuration is the quick preset, what ``make
report`` runs; ``--config tiny`` is the tiny matrix of the real-pipeline tests
(`tests.tiny_matrix`), whose NeRF trains for a few seconds.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def trace(argv: list[str], every: bool = False) -> list[tuple[str, str]]:
    """The (file, function) calls that are handed the configuration, in order; ``every``:
    the first call of every function of `validation` the run makes, handed it or not."""
    import dataclasses

    from validation import config as config_module
    from validation import run_matrix

    # the configuration and its pieces: every dataclass `validation.config` defines
    pieces = tuple(c for c in vars(config_module).values() if isinstance(c, type)
                   and dataclasses.is_dataclass(c) and c.__module__ == config_module.__name__)

    calls: list[tuple[str, str]] = []
    first: set[tuple[str, str]] = set()
    skip = {str(ROOT / "validation" / "config.py")}

    def handed(frame) -> bool:
        code = frame.f_code
        names = code.co_varnames[:code.co_argcount + code.co_kwonlyargcount]
        for n in names:
            v = frame.f_locals.get(n)
            if isinstance(v, pieces):
                return True
            if n == "self" and any(isinstance(a, pieces)
                                   for a in vars(v).values() if hasattr(v, "__dict__")):
                return True
        return False

    def prof(frame, event, arg):
        if event != "call":
            return
        f = frame.f_code.co_filename
        if not f.startswith(str(ROOT)) or f in skip or any(
                part in f for part in ("/.venv/", "/tests/", "/scripts/")):
            return
        if every:
            key = (f, frame.f_code.co_qualname)
            if "/validation/" in f and key not in first:
                first.add(key)
                calls.append((str(Path(f).relative_to(ROOT)), frame.f_code.co_qualname))
        elif handed(frame):
            calls.append((str(Path(f).relative_to(ROOT)), frame.f_code.co_qualname))

    sys.setprofile(prof)
    try:
        run_matrix.main(argv)
    finally:
        sys.setprofile(None)
    return calls


def stops(calls: list[tuple[str, str]]) -> tuple[list[str], int]:
    """The stops (runs of one file merged) and how many of them return to a file left."""
    seq: list[str] = []
    for f, _ in calls:
        if not seq or seq[-1] != f:
            seq.append(f)
    seen: set[str] = set()
    returns = 0
    for f in seq:
        returns += f in seen
        seen.add(f)
    return seq, returns


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="trace_config", description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", default="quick", help="a shipped configuration (default: quick)")
    p.add_argument("--config", default=None, help="a matrix configuration file, or 'tiny'")
    p.add_argument("--out", default=None, help="output folder (default: a temporary one)")
    p.add_argument("--every", action="store_true",
                   help="every function of validation/ the run calls (its first call), not "
                   "only those handed the configuration")
    p.add_argument("--cache", default=".cache", help="cache folder of the tiny matrix")
    a = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        which = ["--preset", a.preset]
        if a.config == "tiny":
            from tests.tiny_matrix import CONFIG

            tiny = Path(tmp) / "tiny.toml"
            tiny.write_text(CONFIG.replace("{cache}", str(Path(a.cache).resolve())))
            which = ["--config", str(tiny)]
        elif a.config:
            which = ["--config", a.config]
        out = a.out or str(Path(tmp) / "out")
        calls = trace([*which, "--out", out, "--no-progress"], a.every)
    seq, returns = stops(calls)
    for i, f in enumerate(seq, 1):
        print(f"{i:3d}  {f}")
    print(f"stops {len(seq)}, returns {returns}, files {len(set(seq))}, calls {len(calls)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
