"""Volume rendering of packed samples (nerfacc style, pure torch).

Samples of many rays are packed in one flat array, sorted by ray and, within a ray, by
distance. With tau_i = sigma_i * delta_i (optical thickness of sample i):

    alpha_i = 1 - exp(-tau_i),   T_i = exp(-sum_{j<i} tau_j),   w_i = T_i * alpha_i

summed over the samples of the same ray only. The exclusive per-ray cumulative sum is done
in float64: a packed cumsum runs over every sample of the batch, and float32 would lose the
small per-ray differences once the running total is large.
"""

from __future__ import annotations

import torch
from torch import Tensor


def render_weights(tau: Tensor,  # [S] optical thickness sigma * delta >= 0
                   ray_idx: Tensor,  # [S] long, sorted, in [0, n_rays)
                   n_rays: int) -> tuple[Tensor, Tensor]:
    """Compositing weights and transmittance of packed samples.

    Returns ``weights`` [S] and ``transmittance`` [S] (T_i, before sample i), in tau's dtype.
    """
    if tau.shape != ray_idx.shape or tau.ndim != 1:
        raise ValueError(f"tau and ray_idx: expected equal 1-d shapes, got {tuple(tau.shape)} "
                         f"and {tuple(ray_idx.shape)}")
    if tau.numel() == 0:
        return tau.clone(), tau.clone()
    t64 = tau.to(torch.float64)
    incl = torch.cumsum(t64, 0)
    excl = incl - t64
    counts = torch.bincount(ray_idx, minlength=n_rays)
    starts = torch.cumsum(counts, 0) - counts  # first sample of each ray
    present = counts > 0
    offset = torch.zeros(n_rays, dtype=torch.float64, device=tau.device)
    offset[present] = excl[starts[present]]
    excl = excl - offset[ray_idx]
    trans = torch.exp(-excl)
    weights = trans * -torch.expm1(-t64)
    return weights.to(tau.dtype), trans.to(tau.dtype)


def accumulate(values: Tensor | None,  # [S, C] or [S] or None (sum the weights)
               weights: Tensor,  # [S]
               ray_idx: Tensor,  # [S]
               n_rays: int) -> Tensor:
    """Per-ray weighted sums: [n_rays, C] (or [n_rays] for 1-d ``values`` or None)."""
    if values is None:
        src = weights
    elif values.ndim == 1:
        src = weights * values
    else:
        src = weights[:, None] * values
    out = torch.zeros((n_rays, *src.shape[1:]), dtype=src.dtype, device=src.device)
    return out.index_add(0, ray_idx, src)


def _exclusive_segment_cumsum(x: Tensor, ray_idx: Tensor, n_rays: int) -> Tensor:
    """[S] sum over the earlier samples of the same ray (float64 for the packed cumsum)."""
    x64 = x.to(torch.float64)
    excl = torch.cumsum(x64, 0) - x64
    counts = torch.bincount(ray_idx, minlength=n_rays)
    starts = torch.cumsum(counts, 0) - counts
    present = counts > 0
    offset = torch.zeros(n_rays, dtype=torch.float64, device=x.device)
    offset[present] = excl[starts[present]]
    return excl - offset[ray_idx]


def surface_distance(tau: Tensor,  # [S] optical thickness sigma * delta >= 0
                     t: Tensor,  # [S] sample distances (interval midpoints), sorted per ray
                     delta: Tensor | float,  # [S] or one interval length
                     ray_idx: Tensor,  # [S] long, sorted, in [0, n_rays)
                     n_rays: int,
                     tau_before: Tensor,  # [n_rays] float64 optical depth before these samples
                     tau_levels: tuple[float, ...]) -> Tensor:
    """[len(tau_levels), n_rays] float64: the distance at which each ray's optical depth
    reaches each level (its opacity 1 - exp(-level)), -1 where it does not within these
    samples (always for a level 0).

    A sample's density is constant over its interval [t - delta / 2, t + delta / 2], so the
    optical depth grows linearly across it and the crossing is exact: t + ((level - before)
    / tau - 1/2) delta in the one sample with before < level <= before + tau. The per-ray
    running optical depth is summed once for every level."""
    t64 = tau.to(torch.float64)
    before = tau_before.to(torch.float64)[ray_idx] + _exclusive_segment_cumsum(tau, ray_idx,
                                                                              n_rays)
    out = torch.full((len(tau_levels), n_rays), -1.0, dtype=torch.float64, device=tau.device)
    for i, level in enumerate(tau_levels):
        hit = (before < level) & (before + t64 >= level)
        if bool(hit.any()):
            dl = delta[hit] if isinstance(delta, Tensor) else delta
            frac = (level - before[hit]) / t64[hit]
            out[i, ray_idx[hit]] = t[hit].to(torch.float64) + (frac - 0.5) * dl
    return out


def distortion(weights: Tensor,  # [S]
               t: Tensor,  # [S] sample distances (interval midpoints), sorted per ray
               delta: float,  # interval length
               ray_idx: Tensor,  # [S]
               n_rays: int) -> Tensor:
    """Per-ray distortion loss of mip-NeRF 360 (Barron et al. 2022, eq. 15): [n_rays].

    sum_ij w_i w_j |t_i - t_j| + 1/3 sum_i w_i^2 delta. With samples sorted by t, the double
    sum is 2 sum_i w_i (t_i W_i - U_i), W_i = sum_{j<i} w_j and U_i = sum_{j<i} w_j t_j
    (the O(n) form of DVGO v2). Small when each ray's weight sits in one short interval.
    """
    w_before = _exclusive_segment_cumsum(weights, ray_idx, n_rays)
    wt_before = _exclusive_segment_cumsum(weights * t, ray_idx, n_rays)
    w64, t64 = weights.to(torch.float64), t.to(torch.float64)
    per_sample = 2.0 * w64 * (t64 * w_before - wt_before) + w64 * w64 * (delta / 3.0)
    out = torch.zeros(n_rays, dtype=torch.float64, device=weights.device)
    return out.index_add(0, ray_idx, per_sample).to(weights.dtype)
