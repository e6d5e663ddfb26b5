"""Surface normals from the density field.

Three ways, compared by ``benchmarks/nerf.py --normals`` (mean angle to the reference's
normal EXR on held-out views, sphere and plane pixels apart):

- ``samples``: the weight-averaged unit -grad(raw density) of the samples along the ray
  (the trilinear grid's gradient is constant along one axis within a cell, so it is noisy);
- ``depth``: -grad(raw density) at the expected-depth point ``o + depth * d`` only;
- ``smoothed``: -grad of the one-step opacity grid blurred by a Gaussian of ``blur`` voxels,
  at the expected-depth point: central differences of the blurred grid at the grid points,
  interpolated trilinearly (a smooth gradient field; the blur averages out the voxel-scale
  wobble of a surface that is a density ramp about a voxel thick).

All gradients are taken in voxel units (the grid is isotropic). Points are world space.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor

from nerf.field import RadianceField, activate
from nerf.grid import trilinear

METHODS = ("samples", "depth", "smoothed")
DEFAULT_METHOD = "smoothed"
DEFAULT_BLUR = 1.5  # voxels (Gaussian sigma) for ``smoothed``: the best of 0.5-3 measured


def unit(v: Tensor) -> Tensor:
    """[..., 3] rows normalised (0 rows stay 0)."""
    return v / v.norm(dim=-1, keepdim=True).clamp(min=1e-12)


def raw_gradient_normals(field: RadianceField, u: Tensor) -> Tensor:
    """[S, 3] unit -grad(raw density) at voxel coords ``u`` [S, 3]."""
    with torch.enable_grad():
        u = u.detach().clone().requires_grad_(True)
        (g,) = torch.autograd.grad(field.raw_density(u).sum(), u)
    return unit(-g)


def _gaussian_blur(vol: Tensor, sigma: float) -> Tensor:
    """(nx, ny, nz) blurred by a separable Gaussian of ``sigma`` voxels (edges replicated)."""
    if sigma <= 0:
        return vol
    r = max(1, int(math.ceil(3 * sigma)))
    x = torch.arange(-r, r + 1, dtype=vol.dtype, device=vol.device)
    k = torch.exp(-0.5 * (x / sigma) ** 2)
    k = k / k.sum()
    v = vol[None, None]
    for axis in range(3):
        shape = [1, 1, 1, 1, 1]
        shape[2 + axis] = 2 * r + 1
        pad = [0, 0, 0, 0, 0, 0]
        pad[2 * (2 - axis)] = pad[2 * (2 - axis) + 1] = r
        v = F.conv3d(F.pad(v, pad, mode="replicate"), k.view(shape))
    return v[0, 0]


@torch.no_grad()
def smoothed_gradient_grid(field: RadianceField, blur: float = DEFAULT_BLUR) -> Tensor:
    """[V, 3] flat gradient of the blurred one-step opacity grid (voxel units), at the
    field's grid points; cached on the field until its density changes."""
    key = (field.density.data_ptr(), field.density._version, field.shape, float(blur))
    cache = getattr(field, "_normal_grid", None)
    if cache is not None and cache[0] == key:
        return cache[1]
    raw = field.density.detach().view(*field.shape)
    alpha = -torch.expm1(-activate(raw + field.shift) * field.config.step_ratio)
    a = F.pad(_gaussian_blur(alpha, blur)[None, None], (1, 1, 1, 1, 1, 1),
              mode="replicate")[0, 0]
    g = torch.stack([(a[2:, 1:-1, 1:-1] - a[:-2, 1:-1, 1:-1]),
                     (a[1:-1, 2:, 1:-1] - a[1:-1, :-2, 1:-1]),
                     (a[1:-1, 1:-1, 2:] - a[1:-1, 1:-1, :-2])], -1) * 0.5
    grid = g.reshape(-1, 3).contiguous()
    field._normal_grid = (key, grid)
    return grid


def normals_at(field: RadianceField, points: Tensor, method: str = DEFAULT_METHOD,
               blur: float = DEFAULT_BLUR) -> Tensor:
    """[N, 3] unit world normals at world ``points`` [N, 3] (``depth`` or ``smoothed``)."""
    u = field.to_voxel(points)
    if method == "depth":
        return raw_gradient_normals(field, u)
    if method == "smoothed":
        return unit(-trilinear(smoothed_gradient_grid(field, blur), field.shape, u))
    raise ValueError(f"normals: expected one of {', '.join(METHODS[1:])} at points, "
                     f"got {method!r}")
