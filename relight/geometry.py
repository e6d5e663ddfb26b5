"""Where the geometry comes from: ``analytic``, ``oracle:DIR`` or ``nerf:CKPT``.

``parse_geometry(spec)`` returns a source whose ``maps(camera, k)`` gives the keyword
arguments for `relight.relight` at the camera's (h*k, w*k) sub-samples:
- ``analytic``: ``{}``: the methods intersect the known shapes exactly.
- ``oracle:DIR``: ``{"depth": ...}`` read from a reference render, ``DIR/<frame>/depth.exr``
  (Euclidean distance along the unit ray, 0 where nothing is hit). At supersample k the depth
  must be at sub-sample resolution, (h*k, w*k): render ``DIR`` with the k-times camera
  (``camera.scaled(k)``, i.e. ``w``, ``h`` times k in the cameras file, at supersample 1),
  whose pixel centres are exactly the sub-samples (DESIGN.md).
- ``nerf:CKPT``: ``{"depth": ..., "opacity": ...}`` from ``nerf.render_camera(model, camera,
  k)``; the checkpoint is loaded once, on first use (``nerf`` is imported lazily).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from core.cameras import Camera

KINDS = ("analytic", "oracle:DIR", "nerf:CKPT")


@dataclass(frozen=True)
class Analytic:
    spec: str = "analytic"

    def maps(self, camera: Camera, k: int) -> dict[str, np.ndarray]:
        return {}


@dataclass(frozen=True)
class Oracle:
    root: Path
    spec: str = ""

    def maps(self, camera: Camera, k: int) -> dict[str, np.ndarray]:
        from core.imageio import read_exr

        path = self.root / camera.name / "depth.exr"
        if not path.is_file():
            raise FileNotFoundError(f"geometry: oracle depth not found: {path}")
        depth = read_exr(path)
        want = (camera.h * k, camera.w * k)
        if depth.shape != want:
            hint = (f"; at supersample {k} render {self.root} with the {k}x camera "
                    f"(w, h times {k}) so its pixels are the sub-samples") if k > 1 else ""
            raise ValueError(f"geometry: {path} is {depth.shape[1]}x{depth.shape[0]}, "
                             f"expected {want[1]}x{want[0]}{hint}")
        return {"depth": depth}


@dataclass
class Nerf:
    ckpt: Path
    spec: str = ""
    _model: Any = field(default=None, repr=False)

    def maps(self, camera: Camera, k: int) -> dict[str, np.ndarray]:
        import nerf

        if self._model is None:
            self._model = nerf.load_checkpoint(self.ckpt)
        out = nerf.render_camera(self._model, camera, k=k)
        return {"depth": _numpy(out["depth"]), "opacity": _numpy(out["opacity"])}


def _numpy(v) -> np.ndarray:
    if hasattr(v, "detach"):
        v = v.detach().cpu().numpy()
    return np.asarray(v, dtype=np.float32)


def parse_geometry(spec: str) -> Analytic | Oracle | Nerf:
    """A geometry source from its spec. Raises ValueError/FileNotFoundError naming it."""
    if not isinstance(spec, str):
        raise ValueError(f"geometry: expected one of {', '.join(KINDS)}, got {spec!r}")
    if spec == "analytic":
        return Analytic()
    kind, sep, arg = spec.partition(":")
    if sep and kind == "oracle" and arg:
        root = Path(arg)
        if not root.is_dir():
            raise FileNotFoundError(f"geometry: oracle folder not found: {root}")
        return Oracle(root, spec)
    if sep and kind == "nerf" and arg:
        ckpt = Path(arg)
        if not ckpt.exists():
            raise FileNotFoundError(f"geometry: NeRF checkpoint not found: {ckpt}")
        return Nerf(ckpt, spec)
    raise ValueError(f"geometry: bad spec {spec!r}; expected one of {', '.join(KINDS)}")
