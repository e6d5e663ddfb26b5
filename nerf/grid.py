"""Dense grids on a box: trilinear interpolation in voxel units, resampling.

A grid of shape (nx, ny, nz) has its points at ``lo + voxel * (i, j, k)``; a point's voxel
coordinates are ``u = (p - lo) / voxel``, in [0, n - 1] per axis inside the grid. Values are
stored channels-last, flattened to (nx * ny * nz, C), so one gather fetches all channels of
a corner.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

MAX_LOG = 15.0  # cap of a grid's raw density + shift: exp(15) per voxel is opaque in any step

# The 8 corners of a cell, (8, 3) offsets in {0, 1}.
_OFFSETS = torch.tensor([[a, b, c] for a in (0, 1) for b in (0, 1) for c in (0, 1)])


def grid_shape(size: tuple[float, float, float], res: int) -> tuple[tuple[int, int, int], float]:
    """Points per axis and voxel size for ``res`` points along the longest side of ``size``."""
    voxel = float(max(size)) / (res - 1)
    shape = tuple(int(math.ceil(float(s) / voxel - 1e-6)) + 1 for s in size)
    return shape, voxel  # type: ignore[return-value]


def flat_index(i: Tensor, shape: tuple[int, int, int]) -> Tensor:
    """Flat indices [...] of integer grid coordinates ``i`` [..., 3] (C order)."""
    return (i[..., 0] * shape[1] + i[..., 1]) * shape[2] + i[..., 2]


def corners(u: Tensor,  # [S, 3] voxel coordinates
            shape: tuple[int, int, int]) -> tuple[Tensor, Tensor]:
    """Flat indices [S, 8] and trilinear weights [S, 8] of the cell corners around ``u``.

    Points outside the grid are clamped to its boundary cells (weights still sum to 1).
    """
    hi = torch.tensor([n - 2 for n in shape], device=u.device)
    u = torch.minimum(torch.clamp(u, min=0.0), (hi + 1).to(u.dtype))
    i0 = torch.minimum(u.floor().long(), hi)
    f = u - i0.to(u.dtype)  # [S, 3] in [0, 1]
    g = 1.0 - f
    # weights as an outer product over the axes, in `_OFFSETS` order: the same products in
    # the same order as a per-corner product over x, y, z (bit for bit), in half the time
    wx, wy, wz = (torch.stack([g[:, i], f[:, i]], -1) for i in range(3))
    w = (wx[:, :, None, None] * wy[:, None, :, None] * wz[:, None, None, :]).reshape(-1, 8)
    idx = flat_index(i0, shape)[:, None] + flat_index(_OFFSETS.to(u.device), shape)[None, :]
    return idx, w


def trilinear(values: Tensor,  # [V, C] flat channels-last grid
              shape: tuple[int, int, int],
              u: Tensor) -> Tensor:  # [S, 3] voxel coordinates
    """[S, C] trilinearly interpolated values (differentiable in values and u)."""
    idx, w = corners(u, shape)
    return (values[idx] * w[..., None]).sum(1)


def resample(values: Tensor,  # [V, C] old grid
             old_shape: tuple[int, int, int], old_voxel: float,
             new_shape: tuple[int, int, int], new_voxel: float,
             chunk: int = 1 << 20) -> Tensor:
    """The old grid interpolated at the new grid's points (same ``lo``): [V', C]."""
    axes = [torch.arange(n, dtype=torch.float32) * (new_voxel / old_voxel) for n in new_shape]
    pts = torch.stack(torch.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    pts = pts.to(values.device)
    out = [trilinear(values, old_shape, pts[i:i + chunk]) for i in range(0, len(pts), chunk)]
    return torch.cat(out, 0)
