"""A small random radiance field with an opaque wall, and rays towards it: the inputs of the
training sampler's and the fused kernels' tests (tests/test_nerf_train_march.py,
tests/test_nerf_fused.py)."""

from __future__ import annotations

import torch

from nerf.bounds import Box
from nerf.config import NerfConfig
from nerf.field import RadianceField


def wall_field(seed: int = 0) -> RadianceField:
    """A random field with an opaque wall at x in [0.2, 0.3] and fog elsewhere."""
    box = Box((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0), near=0.5)
    field = RadianceField(box, NerfConfig(res=33, coarse_levels=0, upsample_at=()),
                          n_labels=3)
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        raw = field.density.view(*field.shape)
        raw.copy_(torch.randn(raw.shape, generator=g) * 3.0 + 8.0)
        x = torch.linspace(-1.0, 1.0, field.shape[0])
        raw[(x > 0.2) & (x < 0.3)] = 30.0
        field.features.normal_(generator=g)
    field.update_occupancy()
    return field


def wall_rays(n: int, seed: int = 1):
    g = torch.Generator().manual_seed(seed)
    o = torch.tensor([-2.5, 0.0, 0.0]) + torch.randn(n, 3, generator=g) * 0.3
    d = torch.tensor([1.0, 0.0, 0.0]) + torch.randn(n, 3, generator=g) * 0.2
    return o, d / d.norm(dim=-1, keepdim=True), torch.rand(n, generator=g)
