"""Training samples up to where each ray has stopped: `nerf.sampler.march` with the
transmittance cut done in the same pass.

    >>> s = march_visible(field, rays_o, rays_d, offset=offset, t_stop=1e-4)   # a Samples

`nerf.sampler.march` returns every sample in occupied cells along the whole ray; on an opaque
scene most of them lie behind the first surface, where their weights are below ``t_stop`` but
`nerf.render.render_rays` would still evaluate and differentiate them, and the step's sample
budget (``config.batch_samples``) would buy few rays (figures: docs/decisions.md, "nerf").

Here one compiled pass walks each ray exactly as ``march`` does (entry at the box or
``near``, segments of ``block / step_ratio`` steps kept by the dilated coarse occupancy at
their midpoint, samples at ``t0 + (i + offset) * step`` kept by the fine occupancy), reads
the raw density as the field does (trilinear, then ``exp(min(r + shift, MAX_LOG)) / voxel``),
and stops a ray at its first sample whose transmittance before it is at most ``t_stop``.
What a dropped sample could add to any output (colour, opacity, depth, labels, the
distortion loss) is below ``t_stop`` (nerfacc's ``early_stop_eps``). The density is read
without gradient, from the field as it is at this step; the differentiable pass runs on the
kept samples only.

The kernel runs in float64 from the float32 rays and grids (torch's ``march``: float32, so a
sample on an occupancy cell boundary can fall on the other side), on one thread: training
runs beside other work. The clamped floors and corners are written out here, not inlined from
`nerf.geometry_march`: numba's disk cache keys a kernel on its own file only.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numba import njit
from torch import Tensor

from nerf.field import COARSE, MAX_LOG, RadianceField
from nerf.sampler import Samples


@njit(cache=True)
def _count_cap(o, d, near, ext, seg):  # pragma: no cover - compiled
    """Each ray's box interval and segment count: (N,) int64 segments (at most ``m``
    samples each), (N,) entry t0 (clamped to ``near``) and exit t1, world units."""
    n = o.shape[0]
    out = np.zeros(n, np.int64)
    t0s = np.zeros(n)
    t1s = np.zeros(n)
    for r in range(n):
        t0, t1 = -1e30, 1e30
        for a in range(3):
            da = d[r, a] if abs(d[r, a]) >= 1e-12 else 1e-12
            ta = -o[r, a] / da
            tb = (ext[a] - o[r, a]) / da
            t0 = max(t0, min(ta, tb))
            t1 = min(t1, max(ta, tb))
        t0 = max(max(t0, 0.0), near)
        t0s[r], t1s[r] = t0, t1
        out[r] = max(int(math.ceil((t1 - t0) / seg)), 0)
    return out, t0s, t1s


@njit(cache=True)
def _march_visible(raw, shift, inv_v, step, m, block, t_stop, occ, occ_c, o, d, t0s, t1s,
                   n_seg, offset, out_ray, out_t):  # pragma: no cover - compiled
    """Fill out_ray, out_t with the kept samples, in ray order; returns how many."""
    nx, ny, nz = raw.shape
    ox_n, oy_n, oz_n = occ.shape
    cx_n, cy_n, cz_n = occ_c.shape
    seg = m * step
    k_out = 0
    for r in range(o.shape[0]):
        t0, t1 = t0s[r], t1s[r]
        off = offset[r]
        tau = 0.0
        stop = False
        for j in range(n_seg[r]):
            tm = t0 + (j + 0.5) * seg
            ci = min(min(max(int(math.floor(o[r, 0] + tm * d[r, 0])), 0), ox_n - 1) // block,
                     cx_n - 1)
            cj = min(min(max(int(math.floor(o[r, 1] + tm * d[r, 1])), 0), oy_n - 1) // block,
                     cy_n - 1)
            ck = min(min(max(int(math.floor(o[r, 2] + tm * d[r, 2])), 0), oz_n - 1) // block,
                     cz_n - 1)
            if not occ_c[ci, cj, ck]:
                continue
            for kk in range(m):
                t = t0 + (j * m + kk + off) * step
                if not t < t1:
                    break
                ux, uy, uz = o[r, 0] + t * d[r, 0], o[r, 1] + t * d[r, 1], o[r, 2] + t * d[r, 2]
                if not occ[min(max(int(math.floor(ux)), 0), ox_n - 1),
                           min(max(int(math.floor(uy)), 0), oy_n - 1),
                           min(max(int(math.floor(uz)), 0), oz_n - 1)]:
                    continue
                if math.exp(-tau) <= t_stop:
                    stop = True
                    break
                out_ray[k_out] = r
                out_t[k_out] = t
                k_out += 1
                # raw density, trilinear, clamped to the boundary cells (nerf.grid.corners)
                vx = min(max(ux, 0.0), nx - 1.0)
                vy = min(max(uy, 0.0), ny - 1.0)
                vz = min(max(uz, 0.0), nz - 1.0)
                i0 = min(int(math.floor(vx)), nx - 2)
                j0 = min(int(math.floor(vy)), ny - 2)
                k0 = min(int(math.floor(vz)), nz - 2)
                fx, fy, fz = vx - i0, vy - j0, vz - k0
                gx, gy, gz = 1.0 - fx, 1.0 - fy, 1.0 - fz
                v = (gx * (gy * (gz * raw[i0, j0, k0] + fz * raw[i0, j0, k0 + 1])
                           + fy * (gz * raw[i0, j0 + 1, k0] + fz * raw[i0, j0 + 1, k0 + 1]))
                     + fx * (gy * (gz * raw[i0 + 1, j0, k0] + fz * raw[i0 + 1, j0, k0 + 1])
                             + fy * (gz * raw[i0 + 1, j0 + 1, k0]
                                     + fz * raw[i0 + 1, j0 + 1, k0 + 1])))
                tau += math.exp(min(v + shift, MAX_LOG)) * inv_v * step
            if stop:
                break
    return k_out


def march_visible(field: RadianceField, rays_o: Tensor, rays_d: Tensor,  # [N, 3], unit dirs
                  *, offset: Tensor | None = None, t_stop: float = 1e-4) -> Samples:
    """`nerf.sampler.march`'s samples of ``field`` (training occupancy, ``offset`` [N] in
    [0, 1) or None for midpoints) up to each ray's first sample with transmittance before it
    at most ``t_stop`` (module docstring). CPU tensors."""
    if not (isinstance(t_stop, (int, float)) and 0 < t_stop < 1):
        raise ValueError(f"t_stop: expected a number in (0, 1), got {t_stop!r}")
    n = rays_o.shape[0]
    dev = rays_o.device
    vox = float(field.voxel)
    shape = tuple(int(s) for s in field.shape)
    with torch.no_grad():
        o = ((rays_o.detach() - field.lo) / vox).cpu().numpy().astype(np.float64)
        d = (rays_d.detach() / vox).cpu().numpy().astype(np.float64)
        raw = field.density.detach().cpu().reshape(shape).numpy()
    occ = field.occ.cpu().numpy()
    occ_c = field.occ_coarse.cpu().numpy()
    block = int(getattr(field, "occ_block", COARSE))
    m = max(1, round(block / field.config.step_ratio))
    step = float(field.step)
    ext = np.array([s - 1.0 for s in shape])
    n_seg, t0s, t1s = _count_cap(o, d, float(field.near), ext, m * step)
    off = (offset.detach().cpu().numpy().astype(np.float64) if offset is not None
           else np.full(n, 0.5))
    cap = int(n_seg.sum()) * m
    out_ray = np.empty(cap, np.int64)
    out_t = np.empty(cap, np.float64)
    k = _march_visible(raw, float(field.shift), 1.0 / vox, step, m, block, float(t_stop),
                       occ, occ_c, o, d, t0s, t1s, n_seg, off, out_ray, out_t)
    ray_idx = torch.from_numpy(out_ray[:k]).to(dev)
    t = torch.from_numpy(out_t[:k].astype(np.float32)).to(dev)
    u = field.to_voxel(rays_o[ray_idx]) + t[:, None] * (rays_d[ray_idx] / vox)
    return Samples(ray_idx, t, u, step, int(n_seg.max()) if n else 0)
