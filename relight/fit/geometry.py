"""Where the fit's surface points come from: a "geometry provider".

A provider's ``maps(view)`` returns, for the view's pixel-centre rays (h, w):
``depth`` (h, w) float32 Euclidean distance along the unit ray (0 where nothing is hit),
``normal`` (h, w, 3) float32 unit world normals, ``labels`` (h, w) uint8 object ids
(0 nothing, 1 sphere, 2 plane) or None when the source has none; optionally ``stride``
(int): only every stride-th row and column was rendered (default 1).

- `NerfMaps` (``nerf:CKPT``, the real path): the NeRF's depth (its expected termination
  distance) and its label head's ids at the fully covered pixels (`nerf.render.render_flat`);
  a checkpoint without a label head gives normals and no labels instead (the fit then labels
  points from geometry, and says so).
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
    """Depth and labels (normals only without a label head) rendered from a trained NeRF
    checkpoint, at the view's fully covered pixels of every ``stride``-th row and column
    only (the fit uses no other pixel: depth is 0 elsewhere; the maps say ``stride``). With
    a label head the NeRF's own ``labels`` name each point's object and no normal is
    rendered (the fit shades the fitted shapes' normals); without one the labels are None
    and the fit labels points from their height and normals (a fallback it notes)."""

    ckpt: Path
    name: str = "nerf"
    stride: int = 2  # render every stride-th row and column (the fit needs few points)
    _field: Any = field(default=None, repr=False)

    def load(self):
        import nerf

        if self._field is None:
            try:
                self._field = nerf.load_checkpoint(self.ckpt)
            except (ValueError, FileNotFoundError) as e:
                raise FitError(f"ckpt: {e}") from None
        return self._field

    @property
    def has_labels(self) -> bool:
        return bool(getattr(self.load(), "has_labels", False))

    def maps(self, view: View) -> dict[str, Any]:
        import torch

        from nerf.render import DEPTH_MIN_OPACITY, LABEL_MIN_OPACITY, RENDER_THREADS, render_flat

        fld = self.load()
        labelled = self.has_labels
        h, w = view.full.shape
        grid = np.zeros((h, w), bool)
        grid[::self.stride, ::self.stride] = True
        sel = view.full & grid
        o, d = view.camera.rays(1)
        threads = torch.get_num_threads()
        torch.set_num_threads(RENDER_THREADS)
        try:
            # the expected distance, not nerf.render's surface: the fit was built on it, and
            # its relit composite is the best of the three depths (docs/decisions.md;
            # evidence: python -m benchmarks.fit --scenes --data D --ckpt M); from the
            # training near: a training view as the field was fitted to it
            out = render_flat(fld, o[sel], d[sel], normals=not labelled, labels=labelled,
                              surface_opacity=0.0, near=fld.near)
        finally:
            torch.set_num_threads(threads)
        opacity = out["opacity"].cpu().numpy()
        depth = np.zeros((h, w), np.float32)
        depth[sel] = np.where(opacity >= DEPTH_MIN_OPACITY, out["depth"].cpu().numpy(), 0.0)
        normal = np.zeros((h, w, 3), np.float32)
        if not labelled:
            normal[sel] = out["normal"].cpu().numpy()
            return {"depth": depth, "normal": normal, "labels": None, "stride": self.stride}
        ids = out["label_probs"][:, 1:].argmax(-1).cpu().numpy() + 1
        labels = np.zeros((h, w), np.uint8)
        labels[sel] = np.where(opacity >= LABEL_MIN_OPACITY, ids, 0)
        return {"depth": depth, "normal": normal, "labels": labels, "stride": self.stride}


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
