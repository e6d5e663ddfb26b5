"""The inference march's settings, shared by the torch renderer (`nerf.render`) and the
fused numba kernel (`nerf.geometry_march`), which must march and composite alike.

Both import them from here: the kernel is the fast path `nerf.render.render_camera` serves
its maps from, so the kernel cannot import the renderer back (`nerf.render` re-exports
every name). What each setting means is in `nerf.render`'s docstring; evidence for the
values: ``python -m benchmarks.nerf_relight``, figures in docs/decisions.md.
"""

from __future__ import annotations

import math

RENDER_NEAR = 0.0  # inference rays start here (or where they enter the box): not at the
                   # training near (`nerf.bounds`), which a new camera's content can be
                   # closer than (benchmarks.nerf_seeds; docs/decisions.md)
DEPTH_MIN_OPACITY = 0.01  # depth and normal 0 at or below this opacity
SURFACE_OPACITY = 0.3  # depth is where a ray's opacity reaches this
MEDIAN_OPACITY = 0.5   # median_depth is where it reaches this
RENDER_WEIGHT_THRESHOLD = 1e-3  # lighter samples get no colour
RENDER_OCC_THRESHOLD = 3e-2     # occupied above this one-step opacity
RENDER_OCC_BLOCK = 2            # fine cells per coarse skipping cell, per axis
NORMAL_WEIGHT_THRESHOLD = 1e-2  # lighter samples get no normal
TERMINATE_T = 1e-3    # early ray termination: stop where transmittance falls below this
WINDOW_SEGMENTS = 4   # coarse segments marched per front-to-back window
LABEL_MIN_OPACITY = 0.5  # label 0 (nothing) below this opacity


def surface_tau(surface_opacity) -> float:
    """The optical depth -ln(1 - q) at which a ray's opacity reaches ``surface_opacity`` q
    in [0, 1) (0: none, the expected distance). Raises ValueError naming it."""
    q = surface_opacity
    if isinstance(q, bool) or not isinstance(q, (int, float)) or not 0.0 <= q < 1.0:
        raise ValueError(f"surface_opacity: expected a number in [0, 1), got {q!r}")
    return -math.log1p(-float(q))
