"""Rendering rays and cameras from a `RadianceField`.

Outputs per ray:
- ``rgb`` [N, 3]: linear radiance sum_i w_i c_i over a black background (comparable with the
  reference composite);
- ``opacity`` [N]: accumulated alpha sum_i w_i;
- ``depth`` [N]: expected termination distance along the unit ray normalised by opacity,
  sum_i w_i t_i / opacity, and 0 where opacity < ``DEPTH_MIN_OPACITY`` (background);
- ``normal`` [N, 3] (on request): the weight-averaged unit normals -grad(sigma)/|grad(sigma)|
  of the density field, renormalised; 0 where opacity < ``DEPTH_MIN_OPACITY``.
Samples lighter than ``weight_threshold`` get no colour (nor normal) evaluation: their
contribution is below the threshold, and skipping them is most of the speed.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from core.cameras import Camera
from nerf.field import RadianceField
from nerf.sampler import march
from nerf.volrend import accumulate, distortion, render_weights

DEPTH_MIN_OPACITY = 0.01
CHUNK = 1 << 16


def render_rays(field: RadianceField, rays_o: Tensor, rays_d: Tensor,  # [N, 3], unit dirs
                *, offset: Tensor | None = None, normals: bool = False,
                distortion_loss: bool = False) -> dict[str, Tensor]:
    """Render one batch (differentiable when grad is enabled). See the module docstring.

    With ``distortion_loss``, also ``distortion`` [N]: see `nerf.volrend.distortion`.
    """
    n = rays_o.shape[0]
    s = march(field, rays_o, rays_d, offset=offset)
    cidx, cw = field.corners(s.u)
    sigma, tv_density = field.sigma(cidx, cw)
    tau = sigma * s.delta
    w, _ = render_weights(tau, s.ray_idx, n)
    heavy = w.detach() > field.config.weight_threshold
    ri, wh, uh = s.ray_idx[heavy], w[heavy], s.u[heavy]
    colour, tv_features = field.colour(cidx[heavy], cw[heavy], rays_d[ri])
    rgb = accumulate(colour, wh, ri, n)
    opacity = accumulate(None, w, s.ray_idx, n)
    dsum = accumulate(s.t, w, s.ray_idx, n)
    fg = opacity > DEPTH_MIN_OPACITY
    depth = torch.where(fg, dsum / opacity.clamp(min=DEPTH_MIN_OPACITY), torch.zeros_like(dsum))
    out = {"rgb": rgb, "opacity": opacity, "depth": depth, "n_samples": s.t.numel(),
           "alpha_sum": -torch.expm1(-tau).sum(),
           "tv_density": tv_density.mean() if tv_density.numel() else tau.new_zeros(()),
           "tv_features": tv_features.mean() if tv_features.numel() else tau.new_zeros(())}
    if distortion_loss:
        out["distortion"] = distortion(w, s.t, s.delta, s.ray_idx, n)
    if normals:
        out["normal"] = _normals(field, uh.detach(), wh.detach(), ri, n, fg)
    return out


def _normals(field: RadianceField, u: Tensor, w: Tensor, ri: Tensor, n: int,
             fg: Tensor) -> Tensor:
    """[n, 3] composited unit normals; the gradient is taken in voxel units (isotropic)."""
    with torch.enable_grad():
        u = u.clone().requires_grad_(True)
        (g,) = torch.autograd.grad(field.raw_density(u).sum(), u)
    nrm = -g / g.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    acc = accumulate(nrm, w, ri, n)
    acc = acc / acc.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    return torch.where(fg[:, None], acc, torch.zeros_like(acc))


@torch.no_grad()
def render_flat(field: RadianceField, rays_o: np.ndarray | Tensor,
                rays_d: np.ndarray | Tensor, *, normals: bool = True,
                chunk: int = CHUNK) -> dict[str, Tensor]:
    """Render [N, 3] rays in chunks (no gradients); tensors on the field's device."""
    dev = field.lo.device
    o = torch.as_tensor(rays_o, dtype=torch.float32).to(dev).reshape(-1, 3)
    d = torch.as_tensor(rays_d, dtype=torch.float32).to(dev).reshape(-1, 3)
    parts: dict[str, list[Tensor]] = {}
    for i in range(0, o.shape[0], chunk):
        r = render_rays(field, o[i:i + chunk], d[i:i + chunk], normals=normals)
        for k, v in r.items():
            if isinstance(v, Tensor) and v.ndim > 0:
                parts.setdefault(k, []).append(v)
    return {k: torch.cat(v, 0) for k, v in parts.items()}


def render_camera(field: RadianceField, camera: Camera, k: int = 1) -> dict[str, np.ndarray]:
    """Render a camera at k x k sub-samples per pixel.

    Returns float32 numpy maps at sub-sample resolution, i.e. what
    ``render_camera(field, camera.scaled(k))`` gives: ``rgb`` (h*k, w*k, 3), ``depth``
    (h*k, w*k), ``opacity`` (h*k, w*k), ``normal`` (h*k, w*k, 3) world space.
    Box-average with `core.cameras.box_downsample` for pixel values.
    """
    rays_o, rays_d = camera.rays(k)
    hk, wk = rays_o.shape[:2]
    out = render_flat(field, rays_o, rays_d, normals=True)
    shapes = {"rgb": (hk, wk, 3), "depth": (hk, wk), "opacity": (hk, wk),
              "normal": (hk, wk, 3)}
    return {key: out[key].reshape(shp).cpu().numpy().astype(np.float32)
            for key, shp in shapes.items()}
