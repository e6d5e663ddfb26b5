#!/usr/bin/env python3
"""Run the validation matrix and write ``DIR/metrics.csv``, ``DIR/metrics.json`` and
``DIR/report.html``.

    python validation/run_matrix.py [--preset quick|full] [--config M.toml] [--out DIR]
                                    [--workers N | --scheduler ADDRESS]

``--preset`` picks a shipped configuration (``validation/presets/``; default ``quick``),
``--config`` reads your own (the two are exclusive). ``--workers N`` runs the cells on a
local Dask cluster of N processes, ``--scheduler ADDRESS`` on an existing one; the default
is serial, and every way gives the same metrics. A killed run started again with the same
configuration and ``--out`` resumes where it stopped. Bad input exits 2 with one line, and
nothing is written to ``--out``. A configuration with ``[matrix] scenes = [...]`` (the
``shapes`` preset) runs one matrix per scene into ``--out``/<scene file stem>/ and writes an
index there (`validation.pipeline.run_scenes`). Run as a file from the repository root it
runs itself as the module ``validation.run_matrix`` (the same as ``python -m validation``).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

PROG = "run_matrix.py"


def parser():
    from core.cli import ArgumentParser
    from validation.config import preset_names

    p = ArgumentParser(prog=PROG, description="Run the relighting validation matrix against "
                       "Mitsuba and write metrics.csv, metrics.json and report.html.")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--preset", choices=preset_names(), default=None,
                   help="a shipped configuration (default: quick)")
    g.add_argument("--config", metavar="M.toml", help="a matrix configuration file")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default: out/<preset or config name>)")
    d = p.add_mutually_exclusive_group()
    d.add_argument("--workers", type=int, default=0, metavar="N",
                   help="run the cells on a local Dask cluster of N processes")
    d.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="run the cells on the Dask cluster at ADDRESS (tcp://host:port)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return p


def main(argv=None) -> int:
    import time

    from core.cli import UserError
    from core.scene import load_scene
    from validation.config import load_config, load_preset

    args = parser().parse_args(argv)
    if args.workers < 0:
        raise UserError(f"--workers: expected an integer >= 0, got {args.workers}")
    cfg = load_config(args.config) if args.config else load_preset(args.preset or "quick")
    from validation.pipeline import scene_configs

    one = [cfg] if not cfg.scenes else [c for _, c in scene_configs(cfg)]
    for c in one:
        load_scene(c.scene_path())  # a bad scene is refused before anything is written
    name = Path(args.config).stem if args.config else (args.preset or "quick")
    out = Path(args.out) if args.out else Path("out") / name
    if out.exists() and not out.is_dir():
        raise UserError(f"--out: {out} exists and is not a folder")

    from validation.pipeline import preflight
    from validation.pipeline import run as run_pipeline

    for c in one:
        preflight(c)
    if args.scheduler:
        _reach(args.scheduler)
    t0 = time.perf_counter()
    kw = {"progress": not args.no_progress, "workers": args.workers,
          "scheduler": args.scheduler,
          "log": lambda m: print(f"{PROG}: {m}", file=sys.stderr, flush=True)}
    if cfg.scenes:  # one matrix per scene into out/<stem>/, and an index
        from validation.pipeline import run_scenes

        run_scenes(cfg, out, **kw)
        print(f"{PROG}: wrote {out / 'metrics.csv'}, {out / 'report.html'} and one folder "
              f"per scene in {time.perf_counter() - t0:.0f} s")
        return 0
    run_pipeline(cfg, out, **kw)
    print(f"{PROG}: wrote {out / 'metrics.csv'}, {out / 'metrics.json'}, "
          f"{out / 'report.html'} in {time.perf_counter() - t0:.0f} s")
    return 0


def _reach(address: str) -> None:
    """Refuse an unreachable ``--scheduler`` before anything is written: at once where
    nothing listens at a ``tcp://host:port`` address (Dask's client would retry for its
    whole timeout), else after the client's 10 s."""
    import socket
    from urllib.parse import urlsplit

    from core.cli import UserError

    try:
        url = urlsplit(address)
        if url.scheme == "tcp" and url.hostname and url.port:
            socket.create_connection((url.hostname, url.port), timeout=10).close()
        from distributed import Client

        with Client(address, timeout="10s"):
            pass
    except (OSError, ValueError, TypeError) as e:
        raise UserError(f"--scheduler: cannot reach a Dask scheduler at {address!r} "
                        f"({type(e).__name__})") from None


def entry(argv=None) -> int:
    """The matrix command (``python -m validation``, the ``relight-matrix`` console script):
    `main` with bad input as one line and exit code 2."""
    from core.cli import run

    return run(main, argv, prog=PROG)


if __name__ == "__main__":
    if not __package__:  # run as a file: become the module (same process id, same argv)
        os.execv(sys.executable, [sys.executable, "-m", "validation.run_matrix",
                                  *sys.argv[1:]])
    sys.exit(entry())
