"""Writing rendered components to disk (float32 linear EXR, sRGB PNG previews)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from core.imageio import write_exr, write_png


def write_components(folder: str | Path, images: dict[str, np.ndarray]) -> list[Path]:
    """``folder/<name>.exr`` for every image, plus ``folder/composite.png`` (sRGB preview).

    ``images``: name -> (h, w) or (h, w, 3) float32, as `ReferenceRenderer.render` returns.
    Returns the paths written.
    """
    folder = Path(folder)
    written = []
    for name, img in images.items():
        path = folder / f"{name}.exr"
        write_exr(path, img)
        written.append(path)
    if "composite" in images:
        path = folder / "composite.png"
        write_png(path, images["composite"])
        written.append(path)
    return written
