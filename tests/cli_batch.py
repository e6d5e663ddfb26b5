"""Many command lines in one Python process, each run as ``python -m MODULE ARGS...`` runs it.

    python tests/cli_batch.py JOBS.json RESULTS.json

`run_batch` does so from a test. ``JOBS.json`` is a list of ``{"module": M, "args": [...]}``;
``RESULTS.json`` gets, for each job in order, ``{"returncode": N, "stdout": S, "stderr": S}``.
Each job runs with `runpy.run_module` (``__main__`` of the module, ``sys.argv`` as the
interpreter sets it), with file descriptors 1 and 2 redirected to files, so everything the
command and the libraries it loads print is caught as a subprocess would catch it.
``SystemExit`` gives the exit code as the interpreter would (``None`` 0, a message 1 after
printing it), and any other exception a traceback on stderr and 1.

Why: tests/test_bad_input.py and tests/test_relight_cli.py run about seventy refusals of the
commands; as one process each, every refusal paid an interpreter start and the imports of
torch, Mitsuba and numba (about 1 s each). The commands' module entry and their file entry are
compared in real processes by tests/test_entry_points.py.
"""

from __future__ import annotations

import json
import os
import runpy
import sys
import tempfile
import traceback


def _exit_code(e: SystemExit) -> int:
    if e.code is None:
        return 0
    if isinstance(e.code, int):
        return e.code
    print(e.code, file=sys.stderr)
    return 1


def run_one(module: str, args: list[str]) -> dict:
    """Run ``python -m module *args`` in this process; its exit code, stdout and stderr."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        sys.stdout.flush()
        sys.stderr.flush()
        saved = os.dup(1), os.dup(2)
        os.dup2(out.fileno(), 1)
        os.dup2(err.fileno(), 2)
        argv = sys.argv
        sys.argv = [module, *args]
        try:
            runpy.run_module(module, run_name="__main__", alter_sys=True)
            code = 0
        except SystemExit as e:
            code = _exit_code(e)
        except BaseException:  # what the interpreter does with an uncaught exception
            traceback.print_exc()
            code = 1
        finally:
            sys.argv = argv
            for stream in (sys.stdout, sys.stderr):
                if not stream.closed:
                    stream.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
        out.seek(0)
        err.seek(0)
        return {"returncode": code, "stdout": out.read().decode(errors="replace"),
                "stderr": err.read().decode(errors="replace")}


def run_batch(jobs: list[dict], folder, env: dict | None = None) -> list[dict]:
    """``jobs`` (``{"module": M, "args": [...]}``) run by this file in one new process from the
    repository root (``env``: its environment, default this one's); their results in order
    (files ``jobs.json``, ``results.json`` in ``folder``)."""
    import subprocess
    from pathlib import Path

    folder = Path(folder)
    root = Path(__file__).resolve().parent.parent
    (folder / "jobs.json").write_text(json.dumps(jobs))
    r = subprocess.run([sys.executable, __file__, str(folder / "jobs.json"),
                        str(folder / "results.json")], cwd=root, env=env,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return json.loads((folder / "results.json").read_text())


def main(argv: list[str]) -> int:
    jobs_path, results_path = argv
    sys.path.insert(0, os.getcwd())  # as ``python -m`` puts the working folder first
    with open(jobs_path) as f:
        jobs = json.load(f)
    results = [run_one(j["module"], j["args"]) for j in jobs]
    with open(results_path, "w") as f:
        json.dump(results, f)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
