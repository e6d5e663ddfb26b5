"""Command-line plumbing shared by every command: one-line errors, exit code 2."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence


class UserError(ValueError):
    """Bad input from the user: printed as one line, exit code 2."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse whose errors are one line (``prog: error: ...``) and exit 2."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def run(main: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None,
        prog: str = "") -> int:
    """Call ``main(argv)``; turn bad input (`ValueError` and kin) into one line and exit 2."""
    try:
        return int(main(argv) or 0)
    except (ValueError, FileNotFoundError) as e:  # SceneError, CameraError, UserError ...
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        print(f"{prog or 'error'}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog or 'error'}: interrupted", file=sys.stderr)
        return 130
