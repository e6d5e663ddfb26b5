#!/usr/bin/env python3
"""Run the validation matrix and write ``DIR/metrics.csv``, ``DIR/metrics.json`` and
``DIR/report.html``.

    python validation/run_matrix.py [--preset quick|full] [--config M.toml] [--out DIR]

``--preset`` picks a shipped configuration (``validation/presets/``; default ``quick``),
``--config`` reads your own (the two are exclusive). A killed run started again with the same
configuration and ``--out`` resumes where it stopped. Bad input exits 2 with one line, and
nothing is written to ``--out``.
"""

from __future__ import annotations

import sys
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from core.cli import ArgumentParser, UserError, run  # noqa: E402
from validation.config import load_config, load_preset, preset_names  # noqa: E402

PROG = "run_matrix.py"


def parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description="Run the relighting validation matrix against "
                       "Mitsuba and write metrics.csv, metrics.json and report.html.")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--preset", choices=preset_names(), default=None,
                   help="a shipped configuration (default: quick)")
    g.add_argument("--config", metavar="M.toml", help="a matrix configuration file")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="output folder (default: out/<preset or config name>)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return p


def main(argv=None) -> int:
    args = parser().parse_args(argv)
    cfg = load_config(args.config) if args.config else load_preset(args.preset or "quick")
    from core.scene import load_scene

    load_scene(cfg.scene_path())  # a bad scene is refused before anything is written
    name = Path(args.config).stem if args.config else (args.preset or "quick")
    out = Path(args.out) if args.out else Path("out") / name
    if out.exists() and not out.is_dir():
        raise UserError(f"--out: {out} exists and is not a folder")

    import time

    from validation.pipeline import run as run_pipeline

    t0 = time.perf_counter()
    run_pipeline(cfg, out, progress=not args.no_progress,
                 log=lambda m: print(f"{PROG}: {m}", file=sys.stderr, flush=True))
    print(f"{PROG}: wrote {out / 'metrics.csv'}, {out / 'metrics.json'}, "
          f"{out / 'report.html'} in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(run(main, prog=PROG))
