"""The reference-accuracy tests' views and PSNR (tests/test_reference_accuracy.py), shared
with the tests that compare other renderers to Mitsuba on the same views."""

from __future__ import annotations

import numpy as np
from skimage.metrics import peak_signal_noise_ratio

from core.cameras import Camera, hemisphere_views, look_at
from core.imageio import srgb_encode

RES = 128  # the reference-accuracy tests' resolution


def cameras(res: int = RES) -> list[Camera]:
    """Two views of the hemisphere (seeded) and one from nearly straight above, wider than
    high (``fov_axis = 'x'``)."""
    views = [Camera(m, res, res, name=f"h{i}") for i, m in enumerate(hemisphere_views(2,
                                                                                       seed=7))]
    top = Camera(look_at((0.3, -0.2, 4.03), (0.0, 0.0, 0.3), up=(0.0, 1.0, 0.0)), res,
                 res * 3 // 4, name="top")
    return views + [top]


def display(img: np.ndarray, component: str) -> np.ndarray:
    return img.astype(np.float64) if component == "shadow" else srgb_encode(img)


def psnr(ref: np.ndarray, test: np.ndarray, component: str) -> float:
    a, b = display(ref, component), display(test, component)
    if np.array_equal(a, b):
        return float("inf")
    return float(peak_signal_noise_ratio(a, b, data_range=1.0))
