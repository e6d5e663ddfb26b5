"""Reading a TOML file with one-line errors: the scene, the matrix config, a NeRF config."""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any


def read_toml(path: str | Path, *, what: str, error: type[Exception]) -> dict[str, Any]:
    """Parse the TOML file ``path``; raise ``error`` with a one-line message starting with
    ``what`` when it is missing, unreadable or malformed."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise error(f"{what}: file not found: {path}") from None
    except OSError as e:
        raise error(f"{what}: cannot read {path}: {e.strerror}") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise error(f"{what}: malformed TOML in {path}: {e}") from None
