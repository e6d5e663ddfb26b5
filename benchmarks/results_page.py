"""The stamp and the writing of a results page (``docs/results/*.md``), shared by every
benchmark that writes one (``--markdown OUT``) and by ``scripts/readme_table.py``.

A page says when (UTC), on what code (the git commit's short hash, ``+dirty`` when the
working tree differs from it), on what machine (CPU model, cores, RAM, GPU none / present),
under what load (the 1-minute load average at the start and at the end) and by which exact
command it was made, so that anyone can tell what a number was measured on and make it
again. The page is written atomically (`core.atomic`): a failed run leaves the old one.

    stamp = results_page.start("benchmarks.relight", argv)   # before measuring
    ...
    results_page.write_page(args.markdown, "Relighting speed", stamp, body)
"""

from __future__ import annotations

import datetime as _dt
import os
import shlex
import statistics
import subprocess
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from core.atomic import atomic_write_text

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Stamp:
    """What a page is stamped with; ``load_end`` is filled in when the page is written."""

    command: str
    date: str
    commit: str
    machine: str
    load_start: str
    load_end: str = ""


def command_line(module: str, argv: Sequence[str]) -> str:
    """The command that regenerates a page: ``python -m MODULE ARGS`` (shell-quoted)."""
    return shlex.join(["python", "-m", module, *argv])


def start(module: str, argv: Sequence[str], command: str | None = None) -> Stamp:
    """The stamp at the start of a measurement: call it before measuring anything."""
    return Stamp(command=command or command_line(module, argv),
                 date=_dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
                 commit=git_commit(), machine=machine(), load_start=loadavg())


def git_commit(root: Path = ROOT) -> str:
    """Short hash of HEAD, ``+dirty`` if tracked or untracked (not ignored) files differ;
    ``unknown`` without git. Reads only: ``--no-optional-locks`` keeps git from refreshing
    the index."""
    def git(*args: str) -> str:
        return subprocess.run(["git", "--no-optional-locks", "-C", str(root), *args],
                              check=True, capture_output=True, text=True, timeout=60).stdout

    try:
        head = git("rev-parse", "--short", "HEAD").strip()
        dirty = bool(git("status", "--porcelain").strip())
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine() or "unknown CPU"


def ram_gib() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return int(line.split()[1]) / 2 ** 20
    except (OSError, ValueError, IndexError):
        pass
    return None


def gpu() -> str:
    """``none`` or ``present`` (an NVIDIA device node or driver; the test
    `core.mitsuba_env.cuda_available` makes)."""
    from core.mitsuba_env import cuda_available

    return "present" if cuda_available() else "none"


def machine() -> str:
    ram = ram_gib()
    return (f"{cpu_model()}, {os.cpu_count()} cores, "
            f"{'unknown' if ram is None else f'{ram:.0f} GiB'} RAM, GPU {gpu()}")


def loadavg() -> str:
    """The 1-, 5- and 15-minute load averages."""
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "unknown"


def spread(values: Iterable[float], fmt: str = "{:.2f}") -> str:
    """``min / median / max`` of repeated measurements."""
    v = sorted(values)
    if not v:
        return "-"
    return " / ".join(fmt.format(x) for x in (v[0], statistics.median(v), v[-1]))


def md_table(header: Sequence[str], rows: Iterable[Sequence[object]]) -> str:
    """A markdown table (cells as given, ``|`` escaped)."""
    def line(cells: Sequence[object]) -> str:
        return "| " + " | ".join(str(c).replace("|", "\\|") for c in cells) + " |"

    return "\n".join([line(header), "|" + "---|" * len(header), *(line(r) for r in rows)])


def stamp_block(stamp: Stamp) -> str:
    """The page's header table."""
    return md_table(["", ""], [
        ["date", stamp.date],
        ["commit", f"`{stamp.commit}`"],
        ["machine", stamp.machine],
        ["load average (1, 5, 15 min)", f"{stamp.load_start} at the start, "
                                        f"{stamp.load_end or loadavg()} at the end"],
        ["regenerate", f"`{stamp.command}` (`make results` regenerates every page)"],
    ])


def render(title: str, stamp: Stamp, body: str) -> str:
    return (f"# {title}\n\n{stamp_block(stamp)}\n\n"
            f"Written by the command above; edits by hand are lost when it runs again.\n\n"
            f"{body.strip()}\n")


def write_page(path: str | Path, title: str, stamp: Stamp, body: str) -> Path:
    """Stamp the load at the end and write the page atomically; returns its path."""
    stamp.load_end = loadavg()
    path = Path(path)
    atomic_write_text(path, render(title, stamp, body))
    return path
