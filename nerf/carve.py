"""Space fewer than two training views sample is empty: before a field is saved, the density
grid's points that fewer than ``MIN_VIEWS`` training views sample are set back to their
initial value.

A training ray samples from the field's ``near`` (`nerf.bounds`) to where it leaves the box,
inside its camera's frustum. Rendering starts where a ray enters the box
(`nerf.inference.RENDER_NEAR`), so a new camera meets whatever training left anywhere. A
point no view samples has no evidence, yet it can hold density: the coarse levels' large
voxels straddle a camera's near, and upsampling carries what grew there into points no ray
reaches. A point one view alone samples has no parallax: a floater at that view's near fits
it alone. On the test and benchmark captures every surface point an unseen view sees is
sampled by at least two training views. Carving resets the rest (raw 0: one step's opacity
``alpha_init``). Evidence: ``python -m benchmarks.nerf_seeds`` (docs/decisions.md,
"Rendering starts at the box").

    >>> n = carve_unseen(field, cameras)   # grid points reset (field.density changed in place)
"""

from __future__ import annotations

import numpy as np
import torch

from core.cameras import Camera
from nerf.field import RadianceField

MIN_VIEWS = 2  # a point fewer views sample is not supported (no parallax)
SLAB = 16      # z-planes of grid points per pass (bounded memory)


def sampling_views(field: RadianceField, cameras: list[Camera]) -> np.ndarray:
    """(nx, ny, nz) int32: how many of ``cameras`` sample each grid point (inside the
    frustum, at least ``field.near`` away)."""
    if not cameras:
        raise ValueError("cameras: expected at least one training camera")
    lo = field.lo.detach().cpu().numpy().astype(np.float64)
    vox = float(field.voxel)
    axes = [lo[a] + vox * np.arange(n) for a, n in enumerate(field.shape)]
    out = np.zeros(field.shape, np.int32)
    for iz in range(0, field.shape[2], SLAB):
        p = np.stack(np.meshgrid(axes[0], axes[1], axes[2][iz:iz + SLAB], indexing="ij"), -1)
        views = np.zeros(p.shape[:3], np.int32)
        for cam in cameras:
            rel = p - cam.c2w[:3, 3]
            q = rel @ cam.c2w[:3, :3]  # camera space: x right, y up, looking down -z
            z = -q[..., 2]
            zs = np.maximum(z, 1e-9)
            fx = cam.focal
            col = 0.5 * cam.w + fx * q[..., 0] / zs
            row = 0.5 * cam.h - fx * q[..., 1] / zs
            views += ((z > 0) & (col >= 0) & (col <= cam.w) & (row >= 0) & (row <= cam.h)
                      & (np.linalg.norm(rel, axis=-1) >= field.near))
        out[:, :, iz:iz + SLAB] = views
    return out


@torch.no_grad()
def carve_unseen(field: RadianceField, cameras: list[Camera], min_views: int = MIN_VIEWS) -> int:
    """Reset the raw density of every grid point fewer than ``min_views`` of ``cameras``
    sample (`sampling_views`) to 0, the value training starts from, and recompute the
    occupancy. Returns how many were reset."""
    reset = torch.from_numpy((sampling_views(field, cameras) < min_views).reshape(-1))
    reset = reset.to(field.density.device)
    n = int(reset.sum())
    if n:
        field.density.data[reset] = 0.0
    field.update_occupancy()
    return n
