"""Rendering rays and cameras from a `RadianceField`.

Outputs per ray:
- ``rgb`` [N, 3]: linear radiance sum_i w_i c_i over black; ``opacity`` [N]: sum_i w_i;
- ``depth`` [N]: 0 where opacity < ``DEPTH_MIN_OPACITY``; otherwise, in `render_rays`
  (training: the depth loss needs a gradient) the expected termination distance
  sum_i w_i t_i / opacity, and at inference the surface: where the ray's opacity reaches
  ``SURFACE_OPACITY`` (`nerf.volrend.surface_distance`, exact within a sample), the expected
  distance where it never does (the expected distance of a grazing ray lies in the air);
- ``median_depth`` [N] (inference): the same at ``MEDIAN_OPACITY``, 1/2 (nerfstudio's): the
  unbiased edge between what a ray mostly hits and what lies behind it (prior ``shapes``);
- ``normal`` [N, 3] (on request): unit world normals, 0 where opacity < ``DEPTH_MIN_OPACITY``;
  `render_rays` and ``normal_method="samples"`` average -grad(sigma) over the samples,
  `render_flat` / `render_camera` take `nerf.normals`' ``labelled`` normal by default;
- ``label_probs`` [N, n_labels] (a label head, on request): id 0 = 1 - opacity, ids 1.. the
  composited softmax; `render_camera` gives ``labels``, the argmax as uint8, 0 below
  ``LABEL_MIN_OPACITY``.

Training rays start at the field's ``near`` (`nerf.bounds`), inference rays where they enter the
box (``RENDER_NEAR``). Samples lighter than ``weight_threshold`` get no colour (most of the
speed); inference is stricter (``RENDER_*``, ``NORMAL_WEIGHT_THRESHOLD``, ``TERMINATE_T``,
``WINDOW_SEGMENTS``), and `render_camera` serves every map from `nerf.geometry_march`'s numba
kernel. These settings, the opacities above and `surface_tau` live in `nerf.inference`, which
the kernel shares; they are importable from here too. Training renders each ray up to where its
transmittance falls below ``config.train_t_stop``.
Evidence: ``python -m benchmarks.nerf_relight``; the figures: docs/decisions.md.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from core.cameras import Camera
from nerf.field import RadianceField, activate
from nerf.inference import (
    DEPTH_MIN_OPACITY,
    LABEL_MIN_OPACITY,
    MEDIAN_OPACITY,
    NORMAL_WEIGHT_THRESHOLD,
    RENDER_NEAR,
    RENDER_OCC_BLOCK,
    RENDER_OCC_THRESHOLD,
    RENDER_WEIGHT_THRESHOLD,
    SURFACE_OPACITY,
    TERMINATE_T,
    WINDOW_SEGMENTS,
    surface_tau,
)
from nerf.normals import DEFAULT_METHOD, normals_at, onset_distance, raw_gradient_normals
from nerf.sampler import Samples, march
from nerf.volrend import accumulate, distortion, render_weights, surface_distance

CHUNK = 1 << 16
RENDER_THREADS = 2    # torch CPU threads for render_camera (the project machine has 2 cores)


def render_rays(field: RadianceField, rays_o: Tensor, rays_d: Tensor,  # [N, 3], unit dirs
                *, offset: Tensor | None = None, normals: bool = False,
                distortion_loss: bool = False, labels: bool = False,
                t_stop: float = 0.0, view_residual: bool = False,
                tv: tuple[bool, bool] = (True, True)) -> dict[str, Tensor]:
    """Render one batch (differentiable when grad is enabled). See the module docstring.

    ``tv``: whether to compute ``tv_density`` and ``tv_features`` (0 when not); training
    asks only for a loss it weighs (the two cost 9% of a step's time when unused).
    With ``distortion_loss``, also ``distortion`` [N]: see `nerf.volrend.distortion`.
    ``t_stop`` > 0: samples whose transmittance (before them, from the field as it is, no
    gradient) is at most ``t_stop`` are dropped before the differentiable pass, as nerfacc's
    ``early_stop_eps`` does: what they add to any output is below ``t_stop``.
    """
    n = rays_o.shape[0]
    if t_stop > 0 and rays_o.device.type == "cpu":  # one compiled pass (nerf.train_march)
        from nerf.train_march import march_visible  # numba, only when asked (as nerf.visibility)

        s = march_visible(field, rays_o, rays_d, offset=offset, t_stop=t_stop)
        cidx, cw = field.corners(s.u)
    else:
        s = march(field, rays_o, rays_d, offset=offset)
        cidx, cw = field.corners(s.u)
        if t_stop > 0 and s.t.numel():  # the same cut in torch (other devices)
            with torch.no_grad():
                sig, _ = field.sigma(cidx, cw, tv=False)
                _, trans = render_weights(sig * s.delta, s.ray_idx, n)
                keep = trans > t_stop
            s = Samples(s.ray_idx[keep], s.t[keep], s.u[keep], s.delta, s.n_seg_max)
            cidx, cw = cidx[keep], cw[keep]
    sigma, tv_density = field.sigma(cidx, cw, tv=tv[0])
    tau = sigma * s.delta
    w, _ = render_weights(tau, s.ray_idx, n)
    heavy = w.detach() > field.config.weight_threshold
    ri, wh, uh = s.ray_idx[heavy], w[heavy], s.u[heavy]
    labels = labels and field.has_labels
    colour, tv_features, *rest = field.colour(cidx[heavy], cw[heavy], rays_d[ri], tv=tv[1],
                                              labels=labels, view=view_residual)
    probs = rest[:1] if labels else []
    rgb = accumulate(colour, wh, ri, n)
    if view_residual:
        out_view = accumulate(rest[-1], wh, ri, n)
    opacity = accumulate(None, w, s.ray_idx, n)
    dsum = accumulate(s.t, w, s.ray_idx, n)
    fg = opacity > DEPTH_MIN_OPACITY
    depth = torch.where(fg, dsum / opacity.clamp(min=DEPTH_MIN_OPACITY), torch.zeros_like(dsum))
    out = {"rgb": rgb, "opacity": opacity, "depth": depth, "n_samples": s.t.numel(),
           "alpha_sum": -torch.expm1(-tau).sum(),
           "tv_density": tv_density.mean() if tv_density.numel() else tau.new_zeros(()),
           "tv_features": tv_features.mean() if tv_features.numel() else tau.new_zeros(())}
    if labels:
        objects = accumulate(probs[0], wh, ri, n)
        out["label_probs"] = torch.cat([(1.0 - opacity).clamp(min=0.0)[:, None], objects], -1)
    if view_residual:
        out["view_residual"] = out_view
    if distortion_loss:
        out["distortion"] = distortion(w, s.t, s.delta, s.ray_idx, n)
    if normals:
        out["normal"] = _normals(field, uh.detach(), wh.detach(), ri, n, fg)
    return out


def render_rays_fused(field: RadianceField, rays_o: Tensor, rays_d: Tensor,  # [N, 3] CPU
                      *, sink, offset: Tensor | None = None, distortion_loss: bool = False,
                      labels: bool = False, t_stop: float = 0.0, view_residual: bool = False,
                      tv: tuple[bool, bool] = (True, True)) -> dict[str, Tensor]:
    """`render_rays`' training outputs through the fused kernels of `nerf.fused` (CPU): the
    same samples, values to float rounding (`nerf.fused.composite` sums each ray's optical
    depth in float64 directly, not a packed cumsum). The grids' gradients go to ``sink``
    (`nerf.fused.RowGrads` of ``field.density`` and ``field.features``), not to ``.grad``;
    the heads' go to their ``.grad`` as usual. Outputs of `render_rays` (no normals)."""
    from nerf.fused import composite, grid_gather, shade

    n = rays_o.shape[0]
    if t_stop > 0:
        from nerf.train_march import march_visible

        s = march_visible(field, rays_o, rays_d, offset=offset, t_stop=t_stop)
    else:
        s = march(field, rays_o, rays_d, offset=offset)
    raw, f, tv_density, tv_features = grid_gather(field.density, field.features, field.shape,
                                                  s.u, sink, tv=tv)
    w, opacity, dsum, dist = composite(raw, field.shift, s.delta / field.voxel, s.t, s.delta,
                                       s.ray_idx, n, distortion=distortion_loss)
    heavy = torch.nonzero(w.detach() > field.config.weight_threshold)[:, 0]
    labels = labels and field.has_labels
    rgb, objects, resid = shade(field, f, w, heavy, s.ray_idx, rays_d, labels=labels,
                                view=view_residual)
    if tv[1]:  # over the colour's samples
        tv_features = tv_features[heavy]
    fg = opacity > DEPTH_MIN_OPACITY
    depth = torch.where(fg, dsum / opacity.clamp(min=DEPTH_MIN_OPACITY), torch.zeros_like(dsum))
    tau = activate(raw + field.shift) * (s.delta / field.voxel)
    out = {"rgb": rgb, "opacity": opacity, "depth": depth, "n_samples": s.t.numel(),
           "alpha_sum": -torch.expm1(-tau).sum(),
           "tv_density": tv_density.mean() if tv_density.numel() else raw.new_zeros(()),
           "tv_features": tv_features.mean() if tv_features.numel() else raw.new_zeros(())}
    if labels:
        out["label_probs"] = torch.cat([(1.0 - opacity).clamp(min=0.0)[:, None], objects], -1)
    if view_residual:
        out["view_residual"] = resid
    if distortion_loss:
        out["distortion"] = dist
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
def render_rays_terminating(field: RadianceField, rays_o: Tensor, rays_d: Tensor, *,
                            normals: bool = True, t_stop: float = TERMINATE_T,
                            window: int = WINDOW_SEGMENTS,
                            weight_threshold: float | None = None,
                            labels: bool = True,
                            surface_opacity: float = SURFACE_OPACITY,
                            near: float = RENDER_NEAR) -> dict[str, Tensor]:
    """`render_rays` without gradients, front to back with early ray termination.

    Same samples and weights as `render_rays` (midpoints), from ``near`` (default
    ``RENDER_NEAR``; ``field.near``: a training camera's rays as trained); a ray stops after the
    window in which its transmittance fell below ``t_stop``; samples lighter than
    ``weight_threshold`` (default: the larger of the config's and ``RENDER_WEIGHT_THRESHOLD``)
    get no colour nor normal. ``depth`` is where the opacity reaches ``surface_opacity`` (0: the
    expected distance on every ray; see the module docstring), ``median_depth`` where it reaches
    ``MEDIAN_OPACITY``. Returns rgb, opacity, depth, median_depth (and normal; and
    ``label_probs`` for a field with a label head when ``labels``).
    """
    tau_q = surface_tau(surface_opacity)
    tau_m = surface_tau(MEDIAN_OPACITY)
    labels = labels and field.has_labels
    n, dev = rays_o.shape[0], rays_o.device
    rgb = torch.zeros(n, 3, device=dev)
    opacity = torch.zeros(n, device=dev)
    dsum = torch.zeros(n, device=dev)
    nsum = torch.zeros(n, 3, device=dev)
    lsum = torch.zeros(n, max(field.n_labels - 1, 0), device=dev)
    tau_sum = torch.zeros(n, dtype=torch.float64, device=dev)
    t_surf = torch.full((n,), -1.0, dtype=torch.float64, device=dev)
    t_med = torch.full((n,), -1.0, dtype=torch.float64, device=dev)
    alive = torch.arange(n, device=dev)
    lo, n_seg = 0, None
    thr = (max(field.config.weight_threshold, RENDER_WEIGHT_THRESHOLD)
           if weight_threshold is None else weight_threshold)
    while alive.numel() and (n_seg is None or lo < n_seg):
        m = alive.numel()
        s = march(field, rays_o[alive], rays_d[alive], segments=(lo, lo + window),
                  near=near)
        n_seg = s.n_seg_max
        lo += window
        if s.t.numel():
            cidx, cw = field.corners(s.u)
            sigma, _ = field.sigma(cidx, cw, tv=False)
            tau = sigma * s.delta
            w_local, _ = render_weights(tau, s.ray_idx, m)
            w = w_local * torch.exp(-tau_sum[alive][s.ray_idx]).to(w_local.dtype)
            gi = alive[s.ray_idx]  # global ray index of each sample
            tq, tm = surface_distance(tau, s.t, s.delta, s.ray_idx, m, tau_sum[alive],
                                      (tau_q, tau_m))
            got = tq >= 0.0
            t_surf[alive[got]] = tq[got]
            got = tm >= 0.0
            t_med[alive[got]] = tm[got]
            heavy = w > thr
            if bool(heavy.any()):
                colour, _, *probs = field.colour(cidx[heavy], cw[heavy], rays_d[gi[heavy]],
                                                 tv=False, labels=labels)
                rgb.index_add_(0, gi[heavy], w[heavy, None] * colour)
                if labels:
                    lsum.index_add_(0, gi[heavy], w[heavy, None] * probs[0])
                if normals:
                    nh = heavy & (w > NORMAL_WEIGHT_THRESHOLD)
                    nsum.index_add_(0, gi[nh], w[nh, None] * raw_gradient_normals(field, s.u[nh]))
            opacity.index_add_(0, gi, w)
            dsum.index_add_(0, gi, w * s.t)
            tau_sum.index_add_(0, gi, tau.to(torch.float64))
        alive = alive[torch.exp(-tau_sum[alive]) >= t_stop]
    fg = opacity > DEPTH_MIN_OPACITY
    depth = torch.where(fg, dsum / opacity.clamp(min=DEPTH_MIN_OPACITY), torch.zeros_like(dsum))
    median = torch.where(fg & (t_med >= 0.0), t_med.to(depth.dtype), depth)
    depth = torch.where(fg & (t_surf >= 0.0), t_surf.to(depth.dtype), depth)
    out = {"rgb": rgb, "opacity": opacity, "depth": depth, "median_depth": median}
    if labels:
        out["label_probs"] = torch.cat([(1.0 - opacity).clamp(min=0.0)[:, None], lsum], -1)
    if normals:
        nrm = nsum / nsum.norm(dim=-1, keepdim=True).clamp(min=1e-12)
        out["normal"] = torch.where(fg[:, None], nrm, torch.zeros_like(nrm))
    return out


def label_ids(label_probs: Tensor, opacity: Tensor) -> Tensor:
    """[N] object ids of rays from their composited ``label_probs`` [N, n_labels] (column 0
    the background): the argmax over ids 1 .., 0 where ``opacity`` [N] is below
    ``LABEL_MIN_OPACITY``."""
    ids = label_probs[:, 1:].argmax(-1) + 1
    return torch.where(opacity >= LABEL_MIN_OPACITY, ids, torch.zeros_like(ids))


@torch.no_grad()
def render_flat(field: RadianceField, rays_o: np.ndarray | Tensor,
                rays_d: np.ndarray | Tensor, *, normals: bool = True, labels: bool = True,
                normal_method: str = DEFAULT_METHOD, normal_blur: float | None = None,
                chunk: int = CHUNK, surface_opacity: float = SURFACE_OPACITY,
                near: float = RENDER_NEAR) -> dict[str, Tensor]:
    """Render [N, 3] rays in chunks (no gradients); tensors on the field's device.

    ``normal_method``: see `nerf.normals` (``samples``: averaged over the samples as the
    march goes; ``depth``, ``smoothed``, ``labelled``: at the depth point; ``labelled``
    takes each ray's label as `render_camera` gives it); ``normal_blur`` None is the
    method's default; ``surface_opacity``, ``near``: see `render_rays_terminating`."""
    dev = field.lo.device
    o = torch.as_tensor(rays_o, dtype=torch.float32).to(dev).reshape(-1, 3)
    d = torch.as_tensor(rays_d, dtype=torch.float32).to(dev).reshape(-1, 3)
    parts: dict[str, list[Tensor]] = {}
    saved = field.occ, field.occ_coarse, field.occ_block
    field.occ, field.occ_coarse = field.occupancy(
        max(RENDER_OCC_THRESHOLD, field.config.occ_threshold), RENDER_OCC_BLOCK)
    field.occ_block = RENDER_OCC_BLOCK
    try:
        for i in range(0, o.shape[0], chunk):
            r = render_rays_terminating(field, o[i:i + chunk], d[i:i + chunk],
                                        normals=normals and normal_method == "samples",
                                        labels=labels or (normals
                                                          and normal_method == "labelled"),
                                        surface_opacity=surface_opacity, near=near)
            if normals and normal_method != "samples":
                fg = r["opacity"] > DEPTH_MIN_OPACITY
                nrm = torch.zeros_like(o[i:i + chunk])
                oc, dc, dep = o[i:i + chunk][fg], d[i:i + chunk][fg], r["depth"][fg]
                if normal_method in ("smoothed", "labelled"):  # read at the density's onset
                    dep = onset_distance(field, oc, dc, dep)
                pts = oc + dep[:, None] * dc
                ids = None
                if normal_method == "labelled" and "label_probs" in r:
                    ids = label_ids(r["label_probs"], r["opacity"])[fg]
                nrm[fg] = normals_at(field, pts, normal_method, normal_blur, labels=ids)
                r["normal"] = nrm
            if not labels:
                r.pop("label_probs", None)
            for k, v in r.items():
                if isinstance(v, Tensor) and v.ndim > 0:
                    parts.setdefault(k, []).append(v)
    finally:
        field.occ, field.occ_coarse, field.occ_block = saved
    return {k: torch.cat(v, 0) for k, v in parts.items()}


OUTPUTS = ("rgb", "depth", "median_depth", "opacity", "normal", "labels")


def render_camera(field: RadianceField, camera: Camera, k: int = 1, *,
                  normal_method: str = DEFAULT_METHOD,
                  normal_blur: float | None = None,
                  outputs=None,
                  surface_opacity: float = SURFACE_OPACITY) -> dict[str, np.ndarray]:
    """Render a camera at k x k sub-samples per pixel.

    ``outputs``: None (every map) or some of `OUTPUTS`. With the ``labelled`` (default) or
    ``smoothed`` normals every requested map comes from one march of `nerf.geometry_march`
    (one numba kernel that also runs the colour and label heads; `render_camera_torch`'s
    maps to float rounding); any other ``normal_method`` goes through `render_camera_torch`.

    Returns float32 numpy maps at sub-sample resolution, i.e. what
    ``render_camera(field, camera.scaled(k))`` gives: ``rgb`` (h*k, w*k, 3), ``depth``
    (h*k, w*k), ``opacity`` (h*k, w*k), ``normal`` (h*k, w*k, 3) unit, world space (0 where
    the opacity is below ``DEPTH_MIN_OPACITY``), and for a field with a label head
    ``labels`` (h*k, w*k) uint8 object ids (0 where the opacity is below
    ``LABEL_MIN_OPACITY``). ``depth`` is where the opacity reaches ``surface_opacity`` (0:
    the expected distance; see the module docstring), ``median_depth`` (h*k, w*k) where it
    reaches ``MEDIAN_OPACITY``.
    Box-average with `core.cameras.box_downsample` for pixel values.
    """
    wanted = OUTPUTS
    if outputs is not None:
        wanted = (outputs,) if isinstance(outputs, str) else tuple(outputs)
        bad = [x for x in wanted if x not in OUTPUTS]
        if bad or not wanted:
            raise ValueError(f"outputs: expected some of {', '.join(OUTPUTS)}, got "
                             f"{outputs!r}")
    if normal_method in ("smoothed", "labelled"):
        from nerf.geometry_march import march_geometry

        rays_o, rays_d = camera.rays(k)
        maps = march_geometry(field, rays_o, rays_d, normals="normal" in wanted,
                              labels="labels" in wanted, rgb="rgb" in wanted,
                              normal_method=normal_method, normal_blur=normal_blur,
                              surface_opacity=surface_opacity)
    else:
        maps = render_camera_torch(field, camera, k, normal_method=normal_method,
                                   normal_blur=normal_blur, surface_opacity=surface_opacity)
    return {key: maps[key] for key in wanted if key in maps}


def render_camera_torch(field: RadianceField, camera: Camera, k: int = 1, *,
                        normal_method: str = DEFAULT_METHOD,
                        normal_blur: float | None = None,
                        surface_opacity: float = SURFACE_OPACITY) -> dict[str, np.ndarray]:
    """Every map of `render_camera` through the torch path (`render_flat`, with
    ``RENDER_THREADS`` torch threads): the reference the numba kernel is tested against,
    and the path of the normal methods other than ``smoothed`` and ``labelled``."""
    rays_o, rays_d = camera.rays(k)
    hk, wk = rays_o.shape[:2]
    threads = torch.get_num_threads()
    torch.set_num_threads(RENDER_THREADS)
    try:
        out = render_flat(field, rays_o, rays_d, normals=True, normal_method=normal_method,
                          normal_blur=normal_blur, surface_opacity=surface_opacity)
    finally:
        torch.set_num_threads(threads)
    shapes = {"rgb": (hk, wk, 3), "depth": (hk, wk), "median_depth": (hk, wk),
              "opacity": (hk, wk), "normal": (hk, wk, 3)}
    maps = {key: out[key].reshape(shp).cpu().numpy().astype(np.float32)
            for key, shp in shapes.items()}
    if "label_probs" in out:
        ids = label_ids(out["label_probs"], out["opacity"])
        maps["labels"] = ids.reshape(hk, wk).cpu().numpy().astype(np.uint8)
    return maps
