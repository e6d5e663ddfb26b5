"""One checkpoint file: ``torch.save`` of a dict, written atomically.

Keys: ``format`` (``FORMAT``), ``version`` (``VERSION``), ``config`` (NerfConfig as a dict),
``bounds`` ({lo, hi}), ``res`` (final grid resolution), ``state`` (the field's state dict),
``curve`` (list of {seconds, step, psnr}), ``stats`` (training summary), and from version 3
``inputs`` (what training read: {"rgba": true, "depth": bool, "labels": bool}),
``n_labels`` (ids of the label head, 0 without one) and ``bounds.near``.
Version 2 added ``depth_weight`` and ``depth_huber`` to the config. Older files still load:
missing config keys take their defaults (they only matter for training), keys this code no
longer has are dropped, and there is no label head.
"""

from __future__ import annotations

import io
from dataclasses import fields
from pathlib import Path

import torch

from core.atomic import atomic_write_bytes
from nerf.bounds import Box
from nerf.config import NerfConfig
from nerf.field import RadianceField

FORMAT = "nerf-relight-grid"
VERSION = 3
READABLE = (1, 2, 3)  # versions this code loads


class CheckpointError(ValueError):
    """A missing, foreign or damaged checkpoint; the message says which."""


def best_device() -> torch.device:
    return torch.device("cuda") if torch.cuda.is_available() else torch.device("cpu")


def save_checkpoint(path: str | Path, field: RadianceField, *, curve: list[dict],
                    stats: dict, inputs: dict[str, bool]) -> None:
    state = {k: v.detach().cpu() for k, v in field.state_dict().items()}
    blob = {"format": FORMAT, "version": VERSION, "config": field.config.to_dict(),
            "bounds": field.box.to_dict(), "res": field.res, "state": state,
            "curve": curve, "stats": stats, "inputs": dict(inputs),
            "n_labels": field.n_labels}
    buf = io.BytesIO()
    torch.save(blob, buf)
    atomic_write_bytes(path, buf.getvalue())


def read_checkpoint(path: str | Path) -> dict:
    """The checkpoint dict, checked for format and version."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint: file not found: {path}")
    try:
        blob = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any unpickling failure means a damaged file
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise CheckpointError(f"checkpoint: cannot read {path}: {msg}") from None
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint: {path} is not a {FORMAT} checkpoint")
    if blob.get("version") not in READABLE:
        raise CheckpointError(f"checkpoint: {path} has version {blob.get('version')!r}; "
                              f"this code reads versions {', '.join(map(str, READABLE))}")
    for key in ("config", "bounds", "res", "state", "curve", "stats"):
        if key not in blob:
            raise CheckpointError(f"checkpoint: {path} lacks {key!r}")
    return blob


def load_checkpoint(path: str | Path, device: str | torch.device | None = None
                    ) -> RadianceField:
    """The trained field, in eval mode, on ``device`` (default: CUDA when present, else CPU).

    The checkpoint's ``curve``, ``stats`` and ``inputs`` are attached as ``field.curve``,
    ``field.stats``, ``field.inputs`` (older files: inputs unknown, None).
    """
    blob = read_checkpoint(path)
    try:
        known = {f.name for f in fields(NerfConfig)}
        cfg = {k: v for k, v in blob["config"].items() if k in known}
        config = NerfConfig.from_dict(cfg | {"upsample_at": tuple(cfg["upsample_at"])})
        field = RadianceField(Box.from_dict(blob["bounds"]), config, res=int(blob["res"]),
                              n_labels=int(blob.get("n_labels", 0)))
        field.load_state_dict(blob["state"])
    except (ValueError, RuntimeError, KeyError, TypeError) as e:
        msg = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise CheckpointError(f"checkpoint: {path} does not match this model: {msg}") from None
    field.curve = blob["curve"]
    field.stats = blob["stats"]
    field.inputs = blob.get("inputs")
    return field.to(device or best_device()).eval()
