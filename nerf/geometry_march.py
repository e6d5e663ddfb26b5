"""Geometry of a `RadianceField`, and on request its colour: depth, opacity, normal, labels,
rgb per ray.

    >>> out = march_geometry(field, rays_o, rays_d)   # (..., 3) world rays, unit directions
    >>> out["depth"], out["opacity"], out["normal"], out["point"], out.get("labels")
    >>> march_geometry(field, rays_o, rays_d, rgb=True)["rgb"]   # + the colour head

One fused numba kernel marches every ray the way `nerf.render.render_flat` does at inference
(the same box, ``RENDER_NEAR``, step, occupancy skipping, thresholds, windows and early
termination) and composites the same quantities:

- ``opacity`` (...): sum_i w_i; ``depth`` (...): where the ray's opacity reaches
  ``SURFACE_OPACITY`` (exact within a sample), sum_i w_i t_i / opacity where it never does,
  0 where the opacity is at most ``DEPTH_MIN_OPACITY``; ``median_depth`` (...): the same at
  ``MEDIAN_OPACITY``; ``point`` (..., 3): ``o + depth * d`` (``o`` where no hit);
- ``normal`` (..., 3): `nerf.normals`' ``labelled`` normal (``smoothed`` for a ray with no
  label, a field without a label head, or on request) at the density's onset near the depth
  (`nerf.normals.onset_distance`), unit, 0 where the opacity is at most ``DEPTH_MIN_OPACITY``;
- ``labels`` (...) uint8 (a label head): the argmax over ids 1.. of the label head's softmax
  composited over the heavy samples, 0 below ``LABEL_MIN_OPACITY``;
- ``rgb`` (..., 3) (``rgb=True``): sum_i w_i c_i over the same samples, c_i as
  `nerf.field.RadianceField.colour`; the view direction's part of the first layer is
  computed once per ray. The heads run in the kernel, in float64 from the float32 rays and
  grids (torch: float32, so a sample on an occupancy cell boundary can fall on the other side).
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numba import njit

from core.threads import over_rows
from nerf.field import RadianceField
from nerf.grid import MAX_LOG
from nerf.inference import (
    DEPTH_MIN_OPACITY,
    LABEL_MIN_OPACITY,
    MEDIAN_OPACITY,
    RENDER_NEAR,
    RENDER_OCC_BLOCK,
    RENDER_OCC_THRESHOLD,
    RENDER_WEIGHT_THRESHOLD,
    SURFACE_OPACITY,
    TERMINATE_T,
    WINDOW_SEGMENTS,
    surface_tau,
)
from nerf.normals import (
    DEFAULT_METHOD,
    ONSET_FROM,
    ONSET_STEP,
    ONSET_TO,
    gradient_grids,
    onset_log_sigma,
)
from nerf.sh import C0, C1, C2, C3

_BLOCK = 256  # rays per work item of the kernel


@njit(inline="always", cache=True)
def _corner(u, n):  # pragma: no cover - compiled
    """Lower corner index and fraction of voxel coordinate ``u`` on an axis of ``n`` points
    (clamped to the boundary cells, as `nerf.grid.corners`)."""
    u = min(max(u, 0.0), n - 1.0)
    i = min(int(math.floor(u)), n - 2)
    return i, u - i


@njit(inline="always", cache=True)
def _cell(u, n):  # pragma: no cover - compiled
    """floor(u) clamped to [0, n - 1] (`nerf.sampler._cells`)."""
    return min(max(int(math.floor(u)), 0), n - 1)


@njit(inline="always", cache=True)
def _raw_at(raw, ux, uy, uz):  # pragma: no cover - compiled
    """Trilinear raw density at voxel coordinates (ux, uy, uz) (`nerf.grid.trilinear`)."""
    nx, ny, nz = raw.shape
    i0, fx = _corner(ux, nx)
    j0, fy = _corner(uy, ny)
    k0, fz = _corner(uz, nz)
    gx, gy, gz = 1.0 - fx, 1.0 - fy, 1.0 - fz
    return (gx * (gy * (gz * raw[i0, j0, k0] + fz * raw[i0, j0, k0 + 1])
                  + fy * (gz * raw[i0, j0 + 1, k0] + fz * raw[i0, j0 + 1, k0 + 1]))
            + fx * (gy * (gz * raw[i0 + 1, j0, k0] + fz * raw[i0 + 1, j0, k0 + 1])
                    + fy * (gz * raw[i0 + 1, j0 + 1, k0] + fz * raw[i0 + 1, j0 + 1, k0 + 1])))


@njit(inline="always", cache=True)
def _onset(raw, level, o, d, dep, t_from, n_steps, h):  # pragma: no cover - compiled
    """`nerf.normals.onset_distance` of one ray: ``o``, ``d`` in voxel units (d carries
    1 / voxel, t in world units), ``level`` = `onset_log_sigma` - shift, the window from
    ``dep + t_from`` in ``n_steps`` steps of ``h`` (world)."""
    x0 = 0.0
    for k in range(n_steps):
        t = dep + t_from + k * h
        x = _raw_at(raw, o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]) - level
        if x >= 0.0:
            if k == 0:
                return dep
            return t - h + min(max(-x0 / (x - x0), 0.0), 1.0) * h
        x0 = x
    return dep


@njit(inline="always", cache=True)
def _relu_layer(bias, w, f, nc, out):  # pragma: no cover - compiled
    """out[h] = max(0, bias[h] + sum_c w[h, c] f[c]) for every row h of ``w`` (the first
    ``nc`` columns): the hidden layer of the label head and of the colour head."""
    for hh in range(out.shape[0]):
        acc = bias[hh]
        for c in range(nc):
            acc += w[hh, c] * f[c]
        out[hh] = acc if acc > 0.0 else 0.0


@njit(inline="always", cache=True)
def _sh_encode(x, y, z, degree, out):  # pragma: no cover - compiled
    """Fill out[:(degree + 1)**2] with `nerf.sh.sh_encode` of the unit direction (x, y, z)."""
    out[0] = C0
    if degree >= 1:
        out[1], out[2], out[3] = -C1 * y, C1 * z, -C1 * x
    if degree >= 2:
        xx, yy, zz, xy, yz, xz = x * x, y * y, z * z, x * y, y * z, x * z
        out[4], out[5], out[6] = C2[0] * xy, C2[1] * yz, C2[2] * (2 * zz - xx - yy)
        out[7], out[8] = C2[3] * xz, C2[4] * (xx - yy)
    if degree >= 3:
        out[9] = C3[0] * y * (3 * xx - yy)
        out[10] = C3[1] * xy * z
        out[11] = C3[2] * y * (4 * zz - xx - yy)
        out[12] = C3[3] * z * (2 * zz - 3 * xx - 3 * yy)
        out[13] = C3[4] * x * (4 * zz - xx - yy)
        out[14] = C3[5] * z * (xx - yy)
        out[15] = C3[6] * x * (xx - 3 * yy)


@njit(nogil=True, cache=True)
def _march(raw, shift, voxel, lo, near, step, m, block, window, t_stop, occ, occ_c,
           feats, w1, b1, w2, b2, has_labels, cw1, cb1, cw2, cb2, sh_degree, has_rgb,
           heavy, ggrid, per_label, has_normals, label_min, depth_min, tau_q, tau_m,
           onset_level, onset_from, onset_steps, onset_h, rays_o, rays_d, depth, median,
           opacity, point, normal, labels, rgb):  # pragma: no cover - compiled
    """Fill depth, opacity (N,), point, normal, rgb (N, 3), labels (N,) uint8 for rays
    (N, 3); the label head is w1, b1, w2, b2, the colour head cw1, cb1, cw2, cb2. ``ggrid``
    (G, nx, ny, nz, 3): the gradient grids; a ray's normal is from grid 0, or with
    ``per_label`` from the grid of its label (0: none, the plain grid). ``tau_q`` > 0: the
    depth is where the optical depth reaches it (0: the expected distance); ``median`` (N,)
    the same at ``tau_m``. The normal is read at the density's onset (`_onset`: from
    ``onset_from`` in ``onset_steps`` steps of ``onset_h``, world units around the depth)."""
    nx, ny, nz = raw.shape
    ox_n, oy_n, oz_n = occ.shape
    cx_n, cy_n, cz_n = occ_c.shape
    ex, ey, ez = nx - 1.0, ny - 1.0, nz - 1.0
    inv_v = 1.0 / voxel
    seg = m * step
    n = rays_o.shape[0]
    nl = b2.shape[0]
    nh = b1.shape[0]
    nc = feats.shape[3]
    nhc = cb1.shape[0]
    n_dir = (sh_degree + 1) ** 2
    n_blocks = (n + _BLOCK - 1) // _BLOCK
    for blk in range(n_blocks):
        lsum = np.zeros(max(nl, 1))
        f = np.zeros(max(nc, 1))
        hid = np.zeros(max(nh, 1))
        logit = np.zeros(max(nl, 1))
        sh = np.zeros(16)
        base = np.zeros(max(nhc, 1))  # colour head layer 1 on the direction, + bias
        hidc = np.zeros(max(nhc, 1))
        csum = np.zeros(3)
        o = np.empty(3)
        d = np.empty(3)
        ext = np.empty(3)
        ext[0], ext[1], ext[2] = ex, ey, ez
        for r in range(blk * _BLOCK, min((blk + 1) * _BLOCK, n)):
            for a in range(3):
                o[a] = (rays_o[r, a] - lo[a]) * inv_v
                d[a] = rays_d[r, a] * inv_v
            # box [0, n - 1] in voxel units, t in world units (d carries 1 / voxel)
            t0, t1 = -1e30, 1e30
            for a in range(3):
                da = d[a] if abs(d[a]) >= 1e-12 else 1e-12
                ta = -o[a] / da
                tb = (ext[a] - o[a]) / da
                t0 = max(t0, min(ta, tb))
                t1 = min(t1, max(ta, tb))
            t0 = max(max(t0, 0.0), near)
            n_seg = max(int(math.ceil((t1 - t0) / seg)), 0)
            tau = 0.0
            op = 0.0
            dsum = 0.0
            t_surf = -1.0
            t_med = -1.0
            for q in range(nl):
                lsum[q] = 0.0
            for a in range(3):
                csum[a] = 0.0
            if has_rgb:  # the direction part of the colour head, once per ray
                _sh_encode(rays_d[r, 0], rays_d[r, 1], rays_d[r, 2], sh_degree, sh)
                for hh in range(nhc):
                    acc = cb1[hh]
                    for k in range(n_dir):
                        acc += cw1[hh, nc + k] * sh[k]
                    base[hh] = acc
            for j in range(n_seg):
                tm = t0 + (j + 0.5) * seg
                ci = min(_cell(o[0] + tm * d[0], ox_n) // block, cx_n - 1)
                cj = min(_cell(o[1] + tm * d[1], oy_n) // block, cy_n - 1)
                ck = min(_cell(o[2] + tm * d[2], oz_n) // block, cz_n - 1)
                if occ_c[ci, cj, ck]:
                    for kk in range(m):
                        t = t0 + (j * m + kk + 0.5) * step
                        if not t < t1:
                            break
                        ux, uy, uz = o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]
                        if not occ[_cell(ux, ox_n), _cell(uy, oy_n), _cell(uz, oz_n)]:
                            continue
                        i0, fx = _corner(ux, nx)
                        j0, fy = _corner(uy, ny)
                        k0, fz = _corner(uz, nz)
                        gx, gy, gz = 1.0 - fx, 1.0 - fy, 1.0 - fz
                        v = (gx * (gy * (gz * raw[i0, j0, k0] + fz * raw[i0, j0, k0 + 1])
                                   + fy * (gz * raw[i0, j0 + 1, k0]
                                           + fz * raw[i0, j0 + 1, k0 + 1]))
                             + fx * (gy * (gz * raw[i0 + 1, j0, k0]
                                           + fz * raw[i0 + 1, j0, k0 + 1])
                                     + fy * (gz * raw[i0 + 1, j0 + 1, k0]
                                             + fz * raw[i0 + 1, j0 + 1, k0 + 1])))
                        ti = math.exp(min(v + shift, MAX_LOG)) * inv_v * step
                        w = math.exp(-tau) * -math.expm1(-ti)
                        if tau < tau_q <= tau + ti:  # the surface is in this sample
                            t_surf = t + ((tau_q - tau) / ti - 0.5) * step
                        if tau < tau_m <= tau + ti:
                            t_med = t + ((tau_m - tau) / ti - 0.5) * step
                        op += w
                        dsum += w * t
                        tau += ti
                        if (has_labels or has_rgb) and w > heavy:
                            for c in range(nc):
                                f[c] = (gx * (gy * (gz * feats[i0, j0, k0, c]
                                                    + fz * feats[i0, j0, k0 + 1, c])
                                              + fy * (gz * feats[i0, j0 + 1, k0, c]
                                                      + fz * feats[i0, j0 + 1, k0 + 1, c]))
                                        + fx * (gy * (gz * feats[i0 + 1, j0, k0, c]
                                                      + fz * feats[i0 + 1, j0, k0 + 1, c])
                                                + fy * (gz * feats[i0 + 1, j0 + 1, k0, c]
                                                        + fz * feats[i0 + 1, j0 + 1, k0 + 1,
                                                                     c])))
                        if has_labels and w > heavy:
                            _relu_layer(b1, w1, f, nc, hid[:nh])
                            top = -1e300
                            for q in range(nl):
                                acc = b2[q]
                                for hh in range(nh):
                                    acc += w2[q, hh] * hid[hh]
                                logit[q] = acc
                                top = max(top, acc)
                            norm = 0.0
                            for q in range(nl):
                                logit[q] = math.exp(logit[q] - top)
                                norm += logit[q]
                            for q in range(nl):
                                lsum[q] += w * logit[q] / norm
                        if has_rgb and w > heavy:
                            _relu_layer(base, cw1, f, nc, hidc[:nhc])
                            for a in range(3):
                                acc = cb2[a]
                                for hh in range(nhc):
                                    acc += cw2[a, hh] * hidc[hh]
                                # torch's softplus (beta 1, threshold 20)
                                csum[a] += w * (acc if acc > 20.0 else math.log1p(math.exp(acc)))
                if (j + 1) % window == 0 and math.exp(-tau) < t_stop:
                    break
            fg = op > depth_min
            dep = dsum / max(op, depth_min) if fg else 0.0
            median[r] = t_med if fg and t_med >= 0.0 else dep
            if fg and t_surf >= 0.0:
                dep = t_surf
            opacity[r] = op
            depth[r] = dep
            for a in range(3):
                rgb[r, a] = csum[a]
            for a in range(3):
                point[r, a] = rays_o[r, a] + dep * rays_d[r, a]
                normal[r, a] = 0.0
            lab = 0
            if has_labels and op >= label_min:
                best = -1.0
                for q in range(nl):
                    if lsum[q] > best:
                        best, lab = lsum[q], q + 1
            if fg and has_normals:
                gi = lab if per_label else 0
                tn = _onset(raw, onset_level, o, d, dep, onset_from, onset_steps, onset_h)
                i0, fx = _corner(o[0] + tn * d[0], nx)
                j0, fy = _corner(o[1] + tn * d[1], ny)
                k0, fz = _corner(o[2] + tn * d[2], nz)
                gx, gy, gz = 1.0 - fx, 1.0 - fy, 1.0 - fz
                s = 0.0
                for a in range(3):
                    g = (gx * (gy * (gz * ggrid[gi, i0, j0, k0, a]
                                     + fz * ggrid[gi, i0, j0, k0 + 1, a])
                               + fy * (gz * ggrid[gi, i0, j0 + 1, k0, a]
                                       + fz * ggrid[gi, i0, j0 + 1, k0 + 1, a]))
                         + fx * (gy * (gz * ggrid[gi, i0 + 1, j0, k0, a]
                                       + fz * ggrid[gi, i0 + 1, j0, k0 + 1, a])
                                 + fy * (gz * ggrid[gi, i0 + 1, j0 + 1, k0, a]
                                         + fz * ggrid[gi, i0 + 1, j0 + 1, k0 + 1, a])))
                    normal[r, a] = -g
                    s += g * g
                s = max(math.sqrt(s), 1e-12)
                for a in range(3):
                    normal[r, a] /= s
            labels[r] = lab


def _f32(x) -> np.ndarray:
    return np.ascontiguousarray(np.asarray(x, dtype=np.float32))


def _head(head) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Weights (H, I), bias (H,), weights (O, H), bias (O,) of a Linear -> ReLU -> Linear
    head, or empty stand-ins (no head: the kernel's loops over it run zero times)."""
    if head is None:
        return (np.zeros((1, 1), np.float32), np.zeros(0, np.float32),
                np.zeros((1, 1), np.float32), np.zeros(0, np.float32))
    lin1, lin2 = head[0], head[2]
    return (_f32(lin1.weight.detach().cpu()), _f32(lin1.bias.detach().cpu()),
            _f32(lin2.weight.detach().cpu()), _f32(lin2.bias.detach().cpu()))


@torch.no_grad()
def march_geometry(field: RadianceField, rays_o, rays_d, *, normals: bool = True,
                   labels: bool = True, rgb: bool = False,
                   normal_method: str = DEFAULT_METHOD,
                   normal_blur: float | None = None,
                   surface_opacity: float = SURFACE_OPACITY) -> dict:
    """Depth, opacity, point, normal, labels (and colour) of rays ``rays_o``, ``rays_d``
    (..., 3) (world, unit directions; numpy or torch) through ``field``, as
    `nerf.render.render_flat` composites them (see the module docstring).

    Returns numpy arrays: ``depth``, ``median_depth``, ``opacity`` (...) float32; ``point``
    (..., 3) float32; ``normal`` (..., 3) float32 when ``normals``; ``labels`` (...) uint8
    when ``labels`` and the field has a label head; ``rgb`` (..., 3) float32 when ``rgb``.

    ``normal_method``: `nerf.normals`' ``labelled`` (each ray's object's own grid; a field
    without a label head falls back to ``smoothed``) or ``smoothed``;
    ``normal_blur`` (voxels): None is the method's default;
    ``surface_opacity`` in [0, 1): the depth is where the opacity reaches it (0: the expected
    distance on every ray).
    """
    if not isinstance(field, RadianceField):
        raise ValueError(f"field: expected a RadianceField, got {type(field).__name__}")
    o = np.asarray(rays_o.detach().cpu() if isinstance(rays_o, torch.Tensor) else rays_o)
    d = np.asarray(rays_d.detach().cpu() if isinstance(rays_d, torch.Tensor) else rays_d)
    for name, a in (("rays_o", o), ("rays_d", d)):
        if a.ndim < 1 or a.shape[-1] != 3 or not np.issubdtype(a.dtype, np.number):
            raise ValueError(f"{name}: expected a (..., 3) numeric array, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name}: expected finite values")
    if o.shape != d.shape:
        raise ValueError(f"rays_d: expected the shape of rays_o {o.shape}, got {d.shape}")
    if normal_method not in ("smoothed", "labelled"):
        raise ValueError(f"normal_method: expected 'smoothed' or 'labelled' (the others are on "
                         f"the torch path), got {normal_method!r}")
    if normal_blur is not None and (isinstance(normal_blur, bool) or not (
            isinstance(normal_blur, (int, float)) and math.isfinite(normal_blur)
            and normal_blur >= 0)):
        raise ValueError(f"normal_blur: expected a finite number >= 0, got {normal_blur!r}")
    tau_q = surface_tau(surface_opacity)
    lead = o.shape[:-1]
    o, d = _f32(o.reshape(-1, 3)), _f32(d.reshape(-1, 3))
    shape = tuple(int(s) for s in field.shape)
    raw = _f32(field.density.detach().cpu().reshape(shape))
    occ, occ_c = field.occupancy(max(RENDER_OCC_THRESHOLD, field.config.occ_threshold),
                                 RENDER_OCC_BLOCK)
    occ = np.ascontiguousarray(occ.cpu().numpy().astype(np.uint8))
    occ_c = np.ascontiguousarray(occ_c.cpu().numpy().astype(np.uint8))
    step_ratio = field.config.step_ratio
    m = max(1, round(RENDER_OCC_BLOCK / step_ratio))
    per_label = bool(normals and field.has_labels and normal_method == "labelled")
    has_labels = bool(labels and field.has_labels) or per_label  # the kernel runs the head
    rgb = bool(rgb)
    feats = (_f32(field.features.detach().cpu().reshape(*shape, -1)) if has_labels or rgb
             else np.zeros((1, 1, 1, 1), np.float32))
    w1, b1, w2, b2 = _head(field.label_head if has_labels else None)
    cw1, cb1, cw2, cb2 = _head(field.head if rgb else None)
    ggrid = (_f32(gradient_grids(field, normal_method, normal_blur).cpu().reshape(
        -1, *shape, 3)) if normals else np.zeros((1, 1, 1, 1, 3), np.float32))
    heavy = max(field.config.weight_threshold, RENDER_WEIGHT_THRESHOLD)
    n = o.shape[0]
    depth = np.empty(n, np.float32)
    median = np.empty(n, np.float32)
    opacity = np.empty(n, np.float32)
    point = np.empty((n, 3), np.float32)
    normal = np.empty((n, 3), np.float32)
    lab = np.empty(n, np.uint8)
    colour = np.empty((n, 3), np.float32)
    if n:
        args = (raw, float(field.shift), float(field.voxel),
                np.asarray(field.lo.detach().cpu(), np.float64), float(RENDER_NEAR),
                float(field.step), int(m), int(RENDER_OCC_BLOCK), int(WINDOW_SEGMENTS),
                float(TERMINATE_T), occ, occ_c, feats, w1, b1, w2, b2, has_labels,
                cw1, cb1, cw2, cb2, int(field.config.sh_degree), rgb, float(heavy), ggrid,
                per_label, bool(normals), float(LABEL_MIN_OPACITY), float(DEPTH_MIN_OPACITY),
                tau_q, surface_tau(MEDIAN_OPACITY),
                float(onset_log_sigma() - field.shift), float(ONSET_FROM * field.voxel),
                int(round((ONSET_TO - ONSET_FROM) / ONSET_STEP)) + 1,
                float(ONSET_STEP * field.voxel))
        rays = (o, d, depth, median, opacity, point, normal, lab, colour)
        # bands of whole blocks of rays, in threads (`core.threads`)
        over_rows(_march, (n + _BLOCK - 1) // _BLOCK, (*args, *rays),
                  (*(0,) * len(args), *(_BLOCK,) * len(rays)))
    out = {"depth": depth.reshape(lead), "median_depth": median.reshape(lead),
           "opacity": opacity.reshape(lead), "point": point.reshape(lead + (3,))}
    if normals:
        out["normal"] = normal.reshape(lead + (3,))
    if labels and field.has_labels:
        out["labels"] = lab.reshape(lead)
    if rgb:
        out["rgb"] = colour.reshape(lead + (3,))
    return out
