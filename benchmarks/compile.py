"""What a fresh ``make report`` spends compiling numba kernels, in CPU seconds.

    python -m benchmarks.compile [--preset quick] [--keep DIR] [--markdown docs/results/compile.md]

It clones this checkout's HEAD into a temporary folder (no numba cache, no NeRF cache: what a
user's first run meets), runs ``python -m validation --preset P`` there with a
``sitecustomize`` that listens to numba's ``numba:compile`` events in every process the run
starts (the matrix, its NeRF sources' children, its warm-up children), and sums, per process
and per kernel (and per signature, in ``--keep``'s ``compile.jsonl``), the CPU seconds spent
compiling, and in how many processes each kernel was compiled: the outermost event of each
thread only, so a kernel that compiles the functions it calls is counted once. Kernels loaded
from the disk cache fire no event. The run's wall seconds and every process's CPU seconds are
given beside it (the run's own ``resource.getrusage`` of its children).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

HOOK = r'''
import os
if os.environ.get("COMPILE_LOG"):
    import atexit, importlib.abc, importlib.util, json, sys, threading, time
    _tot = {"compile_s": 0.0, "events": 0, "kernels": {}}
    _local = threading.local()

    def _install():
        from numba.core import event as ev

        class Outermost(ev.Listener):
            def on_start(self, event):
                depth = getattr(_local, "depth", 0)
                if depth == 0:
                    _local.t0 = time.thread_time()
                _local.depth = depth + 1

            def on_end(self, event):
                _local.depth -= 1
                if _local.depth == 0:
                    dt = time.thread_time() - _local.t0
                    _tot["compile_s"] += dt
                    _tot["events"] += 1
                    d = event.data or {}
                    f = getattr(d.get("dispatcher"), "py_func", None)
                    name = (f"{f.__module__}.{f.__qualname__}" if f is not None
                            else str(d.get("dispatcher")))
                    _tot["kernels"][name] = _tot["kernels"].get(name, 0.0) + dt
                    sig = name + str(tuple(str(a) for a in d.get("args", ())))
                    _tot.setdefault("signatures", {})
                    _tot["signatures"][sig] = _tot["signatures"].get(sig, 0.0) + dt

        ev.register("numba:compile", Outermost())

    class _Hook(importlib.abc.MetaPathFinder):
        def find_spec(self, name, path, target=None):
            if name != "numba":
                return None
            sys.meta_path.remove(self)
            spec = importlib.util.find_spec("numba")
            run = spec.loader.exec_module

            def exec_module(m):
                run(m)
                _install()
            spec.loader.exec_module = exec_module
            return spec

    sys.meta_path.insert(0, _Hook())

    def _dump():
        if _tot["events"]:
            with open(os.environ["COMPILE_LOG"], "a") as fh:
                fh.write(json.dumps({"pid": os.getpid(), "argv": sys.argv[:4], **_tot}) + "\n")
    atexit.register(_dump)
'''


def run(preset: str, keep: str | None) -> dict:
    """Clone, run the preset with the hook, and return the totals."""
    tmp = Path(keep) if keep else Path(tempfile.mkdtemp(prefix="compile-bench-"))
    tmp.mkdir(parents=True, exist_ok=True)
    clone = tmp / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    hook = tmp / "hook"
    hook.mkdir(exist_ok=True)
    (hook / "sitecustomize.py").write_text(HOOK)
    log = tmp / "compile.jsonl"
    log.unlink(missing_ok=True)
    env = {**os.environ, "COMPILE_LOG": str(log), "PYTHONPATH": str(hook)}
    env.pop("NUMBA_CACHE_DIR", None)
    t0 = time.perf_counter()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    subprocess.run([sys.executable, "-m", "validation", "--preset", preset, "--out",
                    str(tmp / "out"), "--no-progress"], cwd=clone, env=env, check=True,
                   stdout=subprocess.DEVNULL)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall = time.perf_counter() - t0
    procs = [json.loads(line) for line in log.read_text().splitlines()] if log.exists() else []
    kernels: dict[str, float] = {}
    where: dict[str, int] = {}  # kernel -> processes that compiled it (1: compiled once)
    for p in procs:
        for k, v in p["kernels"].items():
            kernels[k] = kernels.get(k, 0.0) + v
            where[k] = where.get(k, 0) + 1
    return {"wall_s": wall,
            "cpu_s": (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime),
            "compile_s": sum(p["compile_s"] for p in procs), "processes": procs,
            "kernels": dict(sorted(kernels.items(), key=lambda kv: -kv[1])),
            "processes_per_kernel": where,
            "folder": str(tmp)}


def table(res: dict, preset: str) -> str:
    lines = [f"Fresh clone, `python -m validation --preset {preset}`: {res['wall_s']:.0f} s "
             f"wall, {res['cpu_s']:.0f} s CPU over every process, of which compiling numba "
             f"kernels **{res['compile_s']:.1f} s CPU** ({len(res['processes'])} processes "
             f"compiled).", "", "| process | compile CPU s | kernels compiled |",
             "|---|---:|---:|"]
    for p in sorted(res["processes"], key=lambda p: -p["compile_s"]):
        lines.append(f"| `{' '.join(p['argv'])[:60]}` (pid {p['pid']}) | {p['compile_s']:.1f} "
                     f"| {p['events']} |")
    twice = sorted(k for k, n in res["processes_per_kernel"].items() if n > 1)
    lines += ["", f"{len(res['kernels'])} kernels compiled, "
              f"{len(twice)} of them in more than one process"
              + (f" ({', '.join(f'`{k}`' for k in twice)})" if twice else "") + ".", "",
              "| kernel | compile CPU s | processes |", "|---|---:|---:|"]
    for k, v in list(res["kernels"].items())[:15]:
        lines.append(f"| `{k}` | {v:.1f} | {res['processes_per_kernel'][k]} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.compile",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("--preset", default="quick")
    p.add_argument("--keep", default=None, help="work folder to keep (default: a temporary one)")
    p.add_argument("--markdown", default=None, help="write the results page here")
    a = p.parse_args(argv)
    from benchmarks import results_page

    stamp = results_page.start("benchmarks.compile", sys.argv[1:] if argv is None else argv)
    res = run(a.preset, a.keep)
    text = table(res, a.preset)
    print(text)
    if a.markdown:
        results_page.write_page(a.markdown, "Compiling in a fresh make report", stamp, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
