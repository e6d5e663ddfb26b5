"""Where the fit's surface points come from: a "geometry provider".

A provider's ``maps(view)`` returns, for the view's pixel-centre rays (h, w):
``depth`` (h, w) float32 Euclidean distance along the unit ray (0 where nothing is hit),
``normal`` (h, w, 3) float32 unit world normals, ``labels`` (h, w) uint8 object ids
(0 nothing, 1 sphere, 2 plane) or None when the source has none.

- `NerfMaps` (``nerf:CKPT``, the real path): ``nerf.render_camera(field, camera, 1)``; labels
  when the checkpoint has a label head.
- `DatasetExtras` (``extras``, a control): the dataset's own depth EXR, normal EXR and label
  map beside each PNG (``<stem>_depth.exr``, ``<stem>_normal.exr``, ``<stem>_label.png`` or
  ``<stem>_mask.exr``): ground-truth geometry, to tell the fit's own error from the NeRF's.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from relight.fit.errors import FitError
from relight.fit.views import View

LABEL_FILES = ("_label.png", "_labels.png", "_mask.exr")


@dataclass(frozen=True)
class DatasetExtras:
    """Ground-truth geometry from the dataset's extras (a control, not a capture's input)."""

    name: str = "extras"

    def maps(self, view: View) -> dict[str, Any]:
        from core.imageio import read_exr

        out: dict[str, Any] = {}
        for key in ("depth", "normal"):
            p = view.stem.with_name(f"{view.stem.name}_{key}.exr")
            if not p.is_file():
                raise FitError(f"geometry: {p} not found; the extras control needs the "
                               "dataset's depth and normal EXRs")
            out[key] = read_exr(p)
        out["labels"] = None
        for suffix in LABEL_FILES:
            p = view.stem.with_name(view.stem.name + suffix)
            if p.is_file():
                if p.suffix == ".png":
                    import imageio.v3 as iio

                    out["labels"] = np.asarray(iio.imread(p)).astype(np.uint8)
                else:
                    out["labels"] = np.rint(read_exr(p)).astype(np.uint8)
                break
        return out


@dataclass
class NerfMaps:
    """Depth, normals (and labels when learnt) rendered from a trained NeRF checkpoint."""

    ckpt: Path
    name: str = "nerf"
    _field: Any = field(default=None, repr=False)

    def maps(self, view: View) -> dict[str, Any]:
        import nerf

        if self._field is None:
            try:
                self._field = nerf.load_checkpoint(self.ckpt)
            except (ValueError, FileNotFoundError) as e:
                raise FitError(f"ckpt: {e}") from None
        m = nerf.render_camera(self._field, view.camera, 1)
        labels = m.get("labels")
        return {"depth": m["depth"], "normal": m["normal"],
                "labels": None if labels is None else np.asarray(labels, np.uint8)}


def provider(spec: str) -> DatasetExtras | NerfMaps:
    """``extras`` or ``nerf:CKPT`` (a path to a checkpoint)."""
    if spec == "extras":
        return DatasetExtras()
    kind, sep, arg = spec.partition(":")
    if kind == "nerf" and sep and arg:
        if not Path(arg).is_file():
            raise FitError(f"ckpt: checkpoint not found: {arg}")
        return NerfMaps(Path(arg))
    raise FitError(f"geometry: bad spec {spec!r}; expected extras or nerf:CKPT")
