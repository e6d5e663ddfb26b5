"""Ray marching with occupancy-based empty-space skipping (two levels, pure torch).

Samples sit at a fixed step (``field.step``, half a voxel by default) from where a ray
enters the box (or from ``near``, if later: ``field.near`` in training, the training near of
`nerf.bounds`; inference passes `nerf.inference.RENDER_NEAR`). First the ray is cut into segments of
``M`` steps (``M * step_ratio`` = 4 voxels = one coarse occupancy cell); segments whose
midpoint is in no (dilated) occupied coarse cell are dropped. The kept segments are split
into their ``M`` samples, and a sample is kept if its fine cell is occupied. In training
every ray gets one uniform offset in [0, 1) step (stratified sampling); otherwise samples
are at step midpoints.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from nerf.field import COARSE, RadianceField
from nerf.grid import flat_index


@dataclass
class Samples:
    """Packed samples, sorted by ray then distance: ``ray_idx`` [S] long, ``t`` [S] distance
    along the unit ray, ``u`` [S, 3] voxel coordinates, ``delta`` (float, the step)."""

    ray_idx: Tensor
    t: Tensor
    u: Tensor
    delta: float
    n_seg_max: int = 0  # most segments of any ray (all of them, not only the marched range)


def box_interval(o: Tensor, d: Tensor,  # [N, 3] voxel-space origins and directions
                 hi: Tensor) -> tuple[Tensor, Tensor]:  # [3] box is [0, hi]
    """Entry and exit distances [N] of rays through the box [0, hi] (t_near >= 0)."""
    safe = torch.where(d.abs() < 1e-12, torch.full_like(d, 1e-12), d)
    inv = 1.0 / safe
    ta, tb = -o * inv, (hi - o) * inv
    t0 = torch.minimum(ta, tb).amax(-1).clamp(min=0.0)
    t1 = torch.maximum(ta, tb).amin(-1)
    return t0, t1


def _cells(u: Tensor, shape) -> Tensor:  # [..., 3] voxel coords -> [..., 3] clamped long
    hi = torch.tensor([s - 1 for s in shape], device=u.device)
    return torch.minimum(u.floor().long().clamp(min=0), hi)


def march(field: RadianceField, rays_o: Tensor, rays_d: Tensor,  # [N, 3] world, unit dirs
          *, offset: Tensor | None = None,  # [N] in [0, 1), or None (midpoints)
          segments: tuple[int, int] | None = None, near: float | None = None) -> Samples:
    """Samples of ``field``'s occupied cells along the rays.

    ``segments`` = (a, b): only the coarse segments a <= j < b of each ray (the samples are
    where the full march puts them), for front-to-back rendering with early termination.
    ``near``: where samples start at the earliest (None: ``field.near``, training's).
    """
    n = rays_o.shape[0]
    dev = rays_o.device
    vox = field.voxel
    o = field.to_voxel(rays_o)
    d = rays_d / vox  # voxel units per world unit of t
    hi = torch.tensor([s - 1 for s in field.shape], dtype=o.dtype, device=dev)
    t0, t1 = box_interval(o, d, hi)  # world distances (d carries the scale)
    t0 = t0.clamp(min=field.near if near is None else near)
    step = field.step
    block = getattr(field, "occ_block", COARSE)
    m = max(1, round(block / field.config.step_ratio))  # steps per coarse segment
    seg = m * step
    n_seg = torch.clamp(torch.ceil((t1 - t0) / seg), min=0).long()
    n_max = int(n_seg.max()) if n > 0 else 0
    empty = Samples(torch.zeros(0, dtype=torch.long, device=dev),
                    torch.zeros(0, device=dev), torch.zeros(0, 3, device=dev), step)
    empty.n_seg_max = n_max
    a, b = (0, n_max) if segments is None else (max(0, segments[0]), min(n_max, segments[1]))
    if a >= b:
        return empty
    j = torch.arange(a, b, device=dev)
    valid = j[None, :] < n_seg[:, None]  # [N, b - a]
    rr, jj = valid.nonzero(as_tuple=True)
    jj = jj + a
    tm = t0[rr] + (jj.to(o.dtype) + 0.5) * seg
    uc = o[rr] + tm[:, None] * d[rr]
    cc = _cells(uc, field.occ.shape) // block
    occ_c = field.occ_coarse
    cc = torch.minimum(cc, torch.tensor(occ_c.shape, device=dev) - 1)
    keep = occ_c.reshape(-1)[flat_index(cc, occ_c.shape)]
    rr, jj = rr[keep], jj[keep]
    if rr.numel() == 0:
        return empty
    # split kept segments into their m samples
    k = torch.arange(m, device=dev)
    rr = rr[:, None].expand(-1, m).reshape(-1)
    idx = (jj[:, None] * m + k[None, :]).reshape(-1).to(o.dtype)
    off = offset[rr] if offset is not None else 0.5
    t = t0[rr] + (idx + off) * step
    inside = t < t1[rr]
    rr, t = rr[inside], t[inside]
    u = o[rr] + t[:, None] * d[rr]
    c = _cells(u, field.occ.shape)
    keep = field.occ.reshape(-1)[flat_index(c, field.occ.shape)]
    return Samples(rr[keep], t[keep], u[keep], step, n_max)
