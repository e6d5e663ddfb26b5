"""`nerf.normals.thickness` (volume over area), which sets each object's ``labelled`` blur."""

from __future__ import annotations

import math

import torch

from nerf.normals import thickness


def _grid(n: int = 64) -> torch.Tensor:
    ax = torch.arange(n, dtype=torch.float32) - (n - 1) / 2
    return torch.stack(torch.meshgrid(ax, ax, ax, indexing="ij"), -1)


def _soft(sdf: torch.Tensor) -> torch.Tensor:
    """Occupancy with a one-voxel ramp across the surface ``sdf`` = 0 (voxels)."""
    return torch.clamp(0.5 - sdf, 0.0, 1.0)


def test_thickness_of_a_ball_and_a_tube():
    p = _grid()
    ball = _soft(p.norm(dim=-1) - 12.0)
    tube = _soft(torch.hypot(p[..., 0], p[..., 1]) - 8.0)  # along z, through the box
    assert math.isclose(thickness(ball), 12.0 / 3, rel_tol=0.1)
    # the tube runs out of the grid at both ends, so it has no end caps: r / 2
    assert math.isclose(thickness(tube), 8.0 / 2, rel_tol=0.1)
    # twin: a ball of half the radius reads half as thick
    small = _soft(p.norm(dim=-1) - 6.0)
    assert math.isclose(thickness(small) / thickness(ball), 0.5, rel_tol=0.12)
