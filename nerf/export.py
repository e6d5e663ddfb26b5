"""The field's density as a plain dense grid, for code that marches it without torch.

    >>> sigma, lo, voxel = density_grid(field)

``sigma``: float32 C-contiguous (nx, ny, nz), density per world unit at the grid points
``lo + voxel * (i, j, k)`` (``lo`` float64 (3,), ``voxel`` float): the field's activation
exp(min(r + shift, MAX_LOG)) / voxel of the raw density r at each point. The renderer
interpolates r trilinearly and then activates it, so between points the field's density is
exp of trilinear log sigma; outside the box it is 0.
"""

from __future__ import annotations

import numpy as np
import torch

from nerf.field import RadianceField, activate


@torch.no_grad()
def density_grid(field: RadianceField) -> tuple[np.ndarray, np.ndarray, float]:
    """(sigma (nx, ny, nz) float32, lo (3,) float64, voxel float); see the module docstring."""
    raw = field.density.detach().to("cpu", torch.float64).reshape(tuple(field.shape))
    sigma = (activate(raw + field.shift) / field.voxel).numpy().astype(np.float32)
    return np.ascontiguousarray(sigma), np.asarray(field.box.lo, np.float64), float(field.voxel)
