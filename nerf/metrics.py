"""PSNR on display values, as the project measures it (``docs/DESIGN.md``, Metrics): the
held-out score of training. The PSNR itself is `core.metrics.psnr` (scikit-image's)."""

from __future__ import annotations

import numpy as np

from core.imageio import srgb_encode
from core.metrics import psnr


def psnr_display(pred: np.ndarray, target: np.ndarray) -> float:
    """PSNR of sRGB-encoded, [0, 1]-clipped linear images (data_range 1)."""
    if pred.shape != target.shape:
        raise ValueError(f"psnr: shapes differ, {pred.shape} vs {target.shape}")
    return psnr(srgb_encode(target), srgb_encode(pred), data_range=1.0)


def depth_error(pred: np.ndarray, target: np.ndarray) -> float:
    """Median |pred - target| over the foreground (target > 0), in scene units."""
    fg = target > 0
    if not np.any(fg):
        raise ValueError("depth error: the target has no foreground pixel")
    return float(np.median(np.abs(pred[fg] - target[fg])))
