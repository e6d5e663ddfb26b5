"""Fused CPU kernels of the training step (`nerf.render.render_rays_fused`): numba passes
wrapped in `torch.autograd.Function`s, and a row-sparse Adam for the grids.

    >>> opt = GridAdam(field.density, field.features, (0.3, 0.1))
    >>> raw, f, tvd, tvf = grid_gather(field.density, field.features, shape, u, opt.sink)
    >>> w, opacity, dsum, dist = composite(raw, shift, scale, t, delta, ray_idx, n)
    >>> rgb, probs, resid = shade(field, f, w, heavy, ray_idx, dirs, labels=True, view=True)
    >>> loss.backward(); opt.step()                    # only the rows the step sampled

- `grid_gather`: `nerf.grid.trilinear` of both grids plus `nerf.field.cell_tv`, one pass; its
  backward scatters into a `RowGrads` (dense scratch gradients and the rows touched), not into
  ``.grad``: a dense 96^3 x 5 gradient costs more to zero, fill and step than the samples.
  Without a sink it returns dense gradients (what the tests check against torch).
- `composite`: `nerf.volrend.render_weights`, the per-ray opacity and sum of w t, and
  `nerf.volrend.distortion`, from the raw density; backward by a reverse scan per ray.
- `shade`: the colour and label heads (`nerf.field.RadianceField.shade`) per heavy sample and
  their composite per ray, hidden layers kept in registers, never written out.
- `GridAdam`: `torch.optim.SparseAdam`'s semantics (DVGO's masked Adam): a step updates the
  moments and values of the rows with a gradient this step; rows it did not sample keep their
  values (dense Adam would move them on their momentum).

Samples are sorted by ray (as the marches give them). Kernels run on one thread.
Evidence: ``python -m benchmarks.nerf --compare-step BASE_TREE``.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numba import njit
from torch import Tensor

from nerf.grid import MAX_LOG

# The 12 cell edges as pairs of corner indices a*4 + b*2 + c (nerf.field._EDGES's order).
_EDGES = np.array([(i, i + 4) for i in range(4)] + [(i, i + 2) for i in (0, 1, 4, 5)]
                  + [(i, i + 1) for i in (0, 2, 4, 6)], dtype=np.int64)


@njit(cache=True)
def _gather_fwd(dens, feat, u, edges, tv_d, tv_f, idx, w, raw, f, tvd,
                tvf):  # pragma: no cover - compiled
    """At u (S, 3): the corners (`nerf.grid.corners`: flat idx (S, 8), weights w (S, 8)),
    raw (S,) and f (S, C) trilinear from dens (nx, ny, nz) and feat (nx, ny, nz, C), and
    the cell TVs tvd, tvf (S,) (`nerf.field.cell_tv`) when asked."""
    nx, ny, nz, n_c = feat.shape
    d1 = dens.reshape(-1)
    f1 = feat.reshape(-1, n_c)
    cd = np.empty(8, dens.dtype)
    for s in range(u.shape[0]):
        vx = min(max(u[s, 0], 0.0), nx - 1.0)
        vy = min(max(u[s, 1], 0.0), ny - 1.0)
        vz = min(max(u[s, 2], 0.0), nz - 1.0)
        i0 = min(int(math.floor(vx)), nx - 2)
        j0 = min(int(math.floor(vy)), ny - 2)
        k0 = min(int(math.floor(vz)), nz - 2)
        fx, fy, fz = vx - i0, vy - j0, vz - k0
        wx = (1.0 - fx, fx)
        wy = (1.0 - fy, fy)
        wz = (1.0 - fz, fz)
        base = (i0 * ny + j0) * nz + k0
        acc = 0.0
        for a in range(2):
            for b in range(2):
                for c in range(2):
                    q = a * 4 + b * 2 + c
                    r = base + (a * ny + b) * nz + c
                    wq = wx[a] * wy[b] * wz[c]
                    idx[s, q] = r
                    w[s, q] = wq
                    cd[q] = d1[r]
                    acc += wq * cd[q]
        raw[s] = acc
        for ch in range(n_c):
            acc = 0.0
            for q in range(8):
                acc += w[s, q] * f1[idx[s, q], ch]
            f[s, ch] = acc
        if tv_d:
            acc = 0.0
            for e in range(12):
                d = cd[edges[e, 0]] - cd[edges[e, 1]]
                acc += d * d
            tvd[s] = acc / 12.0
        if tv_f:
            acc = 0.0
            for e in range(12):
                ia, ib = idx[s, edges[e, 0]], idx[s, edges[e, 1]]
                for ch in range(n_c):
                    d = f1[ia, ch] - f1[ib, ch]
                    acc += d * d
            tvf[s] = acc / (12.0 * n_c)


@njit(cache=True)
def _gather_bwd(dens, feat, idx, w, edges, g_raw, g_f, g_tvd, g_tvf, tv_d, tv_f, grad_d,
                grad_f, mark, rows, n_rows):  # pragma: no cover - compiled
    """Add d loss / d dens and d feat into grad_d (V,), grad_f (V, C); rows not yet
    marked are marked and appended to rows[n_rows:]. Returns the new row count. The TV
    terms are summed per corner first (each corner is on 3 of the 12 edges)."""
    n_c = grad_f.shape[1]
    d1 = dens.reshape(-1)
    f1 = feat.reshape(-1, n_c)
    gd = np.empty(8)
    gfe = np.empty((8, n_c))
    for s in range(idx.shape[0]):
        for q in range(8):
            gd[q] = g_raw[s] * w[s, q]
            for ch in range(n_c):
                gfe[q, ch] = g_f[s, ch] * w[s, q]
        if tv_d:
            k = 2.0 * g_tvd[s] / 12.0
            for e in range(12):
                qa, qb = edges[e, 0], edges[e, 1]
                d = k * (d1[idx[s, qa]] - d1[idx[s, qb]])
                gd[qa] += d
                gd[qb] -= d
        if tv_f:
            k = 2.0 * g_tvf[s] / (12.0 * n_c)
            for e in range(12):
                qa, qb = edges[e, 0], edges[e, 1]
                ia, ib = idx[s, qa], idx[s, qb]
                for ch in range(n_c):
                    d = k * (f1[ia, ch] - f1[ib, ch])
                    gfe[qa, ch] += d
                    gfe[qb, ch] -= d
        for q in range(8):
            r = idx[s, q]
            if not mark[r]:
                mark[r] = True
                rows[n_rows] = r
                n_rows += 1
            grad_d[r] += gd[q]
            for ch in range(n_c):
                grad_f[r, ch] += gfe[q, ch]
    return n_rows


class RowGrads:
    """The gradients of the density [V, 1] and feature [V, C] grids as `grid_gather`'s
    backward leaves them: ``grads`` ([V, 1], [V, C] numpy, zero outside the touched rows)
    and ``rows`` (the touched row ids, first ``n`` entries, unique). `GridAdam.step`
    consumes them and `clear` zeroes them."""

    def __init__(self, density: Tensor, features: Tensor) -> None:
        self.params = (density, features)
        n_v = density.shape[0]
        if features.shape[0] != n_v:
            raise ValueError(f"grids: expected the same rows, got {n_v} and {features.shape[0]}")
        self.grads = tuple(np.zeros(tuple(p.shape), p.detach().numpy().dtype)
                           for p in self.params)
        self.mark = np.zeros(n_v, np.bool_)
        self.rows = np.zeros(n_v, np.int64)
        self.n = 0

    def touched(self) -> np.ndarray:
        """[n] int64 ids of the rows with a gradient since the last `clear`."""
        return self.rows[:self.n]

    def clear(self) -> None:
        rows = self.rows[:self.n]
        for g in self.grads:
            g[rows] = 0.0
        self.mark[rows] = False
        self.n = 0


class _GridGather(torch.autograd.Function):
    @staticmethod
    def forward(ctx, density, features, u, shape, sink, tv_d, tv_f):
        dens = density.detach().numpy().reshape(shape)
        feat = features.detach().numpy().reshape(*shape, -1)
        n_s = u.shape[0]
        dt = dens.dtype
        idx = np.empty((n_s, 8), np.int64)
        w = np.empty((n_s, 8), dt)
        raw = np.empty(n_s, dt)
        f = np.empty((n_s, feat.shape[-1]), dt)
        tvd = np.empty(n_s if tv_d else 0, dt)
        tvf = np.empty(n_s if tv_f else 0, dt)
        _gather_fwd(dens, feat, u.detach().numpy(), _EDGES, tv_d, tv_f, idx, w, raw, f, tvd,
                    tvf)
        ctx.saved = (dens, feat, idx, w, sink, tv_d, tv_f)
        return (torch.from_numpy(raw), torch.from_numpy(f), torch.from_numpy(tvd),
                torch.from_numpy(tvf))

    @staticmethod
    def backward(ctx, g_raw, g_f, g_tvd, g_tvf):
        dens, feat, idx, w, sink, tv_d, tv_f = ctx.saved
        n_s, dt = idx.shape[0], dens.dtype

        def arr(g, shape):
            return np.zeros(shape, dt) if g is None else g.contiguous().numpy()

        g_raw, g_f = arr(g_raw, n_s), arr(g_f, (n_s, feat.shape[-1]))
        g_tvd, g_tvf = arr(g_tvd, n_s if tv_d else 0), arr(g_tvf, n_s if tv_f else 0)
        n_v = dens.size
        if sink is None:
            grad_d, grad_f = np.zeros(n_v, dt), np.zeros((n_v, feat.shape[-1]), dt)
            _gather_bwd(dens, feat, idx, w, _EDGES, g_raw, g_f, g_tvd, g_tvf, tv_d, tv_f,
                        grad_d, grad_f, np.zeros(n_v, np.bool_), np.zeros(n_v, np.int64), 0)
            return (torch.from_numpy(grad_d)[:, None], torch.from_numpy(grad_f), None, None,
                    None, None, None)
        sink.n = _gather_bwd(dens, feat, idx, w, _EDGES, g_raw, g_f, g_tvd, g_tvf, tv_d, tv_f,
                             sink.grads[0].reshape(-1), sink.grads[1], sink.mark, sink.rows,
                             sink.n)
        return None, None, None, None, None, None, None


def grid_gather(density: Tensor, features: Tensor, shape: tuple[int, int, int], u: Tensor,
                sink: RowGrads | None = None,
                tv: tuple[bool, bool] = (False, False)) -> tuple[Tensor, ...]:
    """Trilinear raw density [S] and features [S, C] of the flat grids ``density`` [V, 1]
    and ``features`` [V, C] of ``shape`` at voxel coordinates ``u`` [S, 3] (clamped as
    `nerf.grid.corners`), and the `nerf.field.cell_tv` of each over the sampled cells [S]
    (empty where ``tv`` is False). Differentiable in both grids: into ``sink`` when given
    (their ``.grad`` then stays None), else as dense gradients. CPU tensors of one dtype."""
    return _GridGather.apply(density, features, u.contiguous(), tuple(int(x) for x in shape),
                             sink, bool(tv[0]), bool(tv[1]))


@njit(cache=True)
def _composite_fwd(raw, shift, scale, t, delta, ray_idx, n_rays, want_dist, tau, trans, w,
                   opacity, dsum, dist):  # pragma: no cover - compiled
    """Per sample tau, trans (before it), w; per ray opacity, dsum (sum w t), dist."""
    acc = 0.0
    wsum = 0.0
    wtsum = 0.0
    for s in range(raw.shape[0]):
        r = ray_idx[s]
        if s == 0 or r != ray_idx[s - 1]:
            acc = 0.0
            wsum = 0.0
            wtsum = 0.0
        x = min(raw[s] + shift, MAX_LOG)
        ts = math.exp(x) * scale
        tr = math.exp(-acc)
        ws = tr * -math.expm1(-ts)
        tau[s], trans[s], w[s] = ts, tr, ws
        acc += ts
        ws32 = w[s]  # the float32 weight, as torch accumulates it
        opacity[r] += ws32
        dsum[r] += ws32 * t[s]
        if want_dist:
            dist[r] += 2.0 * ws * (t[s] * wsum - wtsum) + ws * ws * (delta / 3.0)
            wsum += ws
            wtsum += ws * t[s]


@njit(cache=True)
def _composite_bwd(raw, shift, t, delta, ray_idx, tau, trans, w, g_w, g_op, g_dsum, g_dist,
                   want_dist, g_raw):  # pragma: no cover - compiled
    """d loss / d raw from the gradients of w, opacity, dsum and dist (reverse scan)."""
    n_s = raw.shape[0]
    e = n_s
    while e > 0:
        r = ray_idx[e - 1]
        a = e - 1
        while a > 0 and ray_idx[a - 1] == r:
            a -= 1
        # prefix sums of w and w t over the ray, for d dist / d w
        wtot = 0.0
        wttot = 0.0
        for s in range(a, e):
            wtot += w[s]
            wttot += w[s] * t[s]
        wb = 0.0
        wtb = 0.0
        for s in range(a, e):
            gw = g_w[s] + g_op[r] + g_dsum[r] * t[s]
            if want_dist:
                wa = wtot - wb - w[s]
                wta = wttot - wtb - w[s] * t[s]
                gw += g_dist[r] * (2.0 * (t[s] * wb - wtb + wta - t[s] * wa)
                                   + 2.0 * w[s] * delta / 3.0)
                wb += w[s]
                wtb += w[s] * t[s]
            g_raw[s] = gw  # G_s, turned into d loss / d raw below
        after = 0.0
        for s in range(e - 1, a - 1, -1):
            gs = g_raw[s]
            gt = gs * trans[s] * math.exp(-tau[s]) - after
            after += gs * w[s]
            g_raw[s] = gt * tau[s] if raw[s] + shift <= MAX_LOG else 0.0
        e = a


class _Composite(torch.autograd.Function):
    @staticmethod
    def forward(ctx, raw, shift, scale, t, delta, ray_idx, n_rays, want_dist):
        r = raw.detach().numpy()
        n_s = r.shape[0]
        tau, trans, w64 = np.empty(n_s), np.empty(n_s), np.empty(n_s)
        w = np.empty(n_s, r.dtype)
        opacity = np.zeros(n_rays, r.dtype)
        dsum = np.zeros(n_rays, r.dtype)
        dist = np.zeros(n_rays if want_dist else 0)
        tt = t.detach().numpy()
        ri = ray_idx.numpy()
        _composite_fwd(r, shift, scale, tt, delta, ri, n_rays, want_dist, tau, trans, w64,
                       opacity, dsum, dist)
        w[:] = w64
        ctx.saved = (r, shift, tt, delta, ri, tau, trans, w64, want_dist, n_rays)
        return (torch.from_numpy(w), torch.from_numpy(opacity), torch.from_numpy(dsum),
                torch.from_numpy(dist.astype(r.dtype)))

    @staticmethod
    def backward(ctx, g_w, g_op, g_dsum, g_dist):
        r, shift, tt, delta, ri, tau, trans, w64, want_dist, n_rays = ctx.saved
        n_s = r.shape[0]

        def arr(g, n):
            return np.zeros(n) if g is None else g.detach().numpy().astype(np.float64)

        g_raw = np.empty(n_s)
        _composite_bwd(r, shift, tt, delta, ri, tau, trans, w64, arr(g_w, n_s),
                       arr(g_op, n_rays), arr(g_dsum, n_rays),
                       arr(g_dist, n_rays if want_dist else 0), want_dist, g_raw)
        return torch.from_numpy(g_raw.astype(r.dtype)), None, None, None, None, None, None, None


def composite(raw: Tensor, shift: float, scale: float, t: Tensor, delta: float,
              ray_idx: Tensor, n_rays: int,
              distortion: bool = False) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Compositing of packed samples from their raw density ``raw`` [S] (sorted by ray,
    ``ray_idx`` [S] long, distances ``t`` [S], interval ``delta``): tau = exp(min(raw +
    shift, MAX_LOG)) * scale. Returns the weights [S] (`nerf.volrend.render_weights`),
    the per-ray opacity [N] and sum of w t [N], and the `nerf.volrend.distortion` [N] (empty
    when not ``distortion``); differentiable in ``raw``. CPU tensors."""
    return _Composite.apply(raw.contiguous(), float(shift), float(scale), t.contiguous(),
                            float(delta), ray_idx.contiguous(), int(n_rays), bool(distortion))


@njit(cache=True)
def _corner_max(raw, out):  # pragma: no cover - compiled
    """out (nx-1, ny-1, nz-1): the largest of each cell's 8 corners of raw (nx, ny, nz)."""
    nx, ny, nz = raw.shape
    for i in range(nx - 1):
        for j in range(ny - 1):
            for k in range(nz - 1):
                m = raw[i, j, k]
                for a in range(2):
                    for b in range(2):
                        for c in range(2):
                            x = raw[i + a, j + b, k + c]
                            if x > m or x != x:
                                m = x
                out[i, j, k] = m


def corner_max(raw: Tensor) -> Tensor:
    """`torch.nn.functional.max_pool3d(raw, 2, stride=1)` of a CPU grid ``raw`` [nx, ny,
    nz] (the same values, NaN propagated): [nx - 1, ny - 1, nz - 1], each cell's largest
    corner, in one pass (torch's pooling takes about 10x as long)."""
    r = raw.detach().contiguous().numpy()
    out = np.empty(tuple(n - 1 for n in r.shape), r.dtype)
    _corner_max(r, out)
    return torch.from_numpy(out)


@njit(cache=True)
def _adam_rows(p, m, v, grad, rows, n, step_size, b1, b2, bc2_sqrt, eps):  # pragma: no cover
    """Adam on rows[:n] of p, m, v (V, C) from grad (zeroed after use)."""
    for i in range(n):
        r = rows[i]
        for c in range(p.shape[1]):
            g = grad[r, c]
            mm = b1 * m[r, c] + (1.0 - b1) * g
            vv = b2 * v[r, c] + (1.0 - b2) * g * g
            m[r, c] = mm
            v[r, c] = vv
            p[r, c] -= step_size * mm / (math.sqrt(vv) / bc2_sqrt + eps)
            grad[r, c] = 0.0


class GridAdam:
    """Adam over the density and feature grids, whose gradients `grid_gather` leaves in
    ``sink`` (a `RowGrads`): ``param_groups`` [{"params": [p], "lr", "base"}] as torch's
    (the training loop sets ``lr``); `step` updates the touched rows only (module
    docstring), then clears the sink."""

    def __init__(self, density: Tensor, features: Tensor, lrs: tuple[float, float],
                 betas=(0.9, 0.99), eps: float = 1e-15) -> None:
        self.betas, self.eps, self.t = betas, eps, 0
        self.sink = RowGrads(density, features)
        self.param_groups = [{"params": [p], "lr": lr, "base": lr,
                              "m": np.zeros_like(p.detach().numpy()),
                              "v": np.zeros_like(p.detach().numpy())}
                             for p, lr in zip((density, features), lrs, strict=True)]

    def zero_grad(self, set_to_none: bool = True) -> None:
        self.sink.clear()

    def step(self) -> None:
        self.t += 1
        b1, b2 = self.betas
        bc1, bc2 = 1.0 - b1 ** self.t, 1.0 - b2 ** self.t
        s = self.sink
        for g, grad in zip(self.param_groups, s.grads, strict=True):
            p = g["params"][0].detach().numpy()
            _adam_rows(p, g["m"], g["v"], grad, s.rows, s.n, g["lr"] / bc1, b1, b2,
                       math.sqrt(bc2), self.eps)
        s.mark[s.rows[:s.n]] = False
        s.n = 0


class ChainedOptimizer:
    """Several optimizers stepped as one: ``param_groups`` is theirs in order."""

    def __init__(self, *optimizers) -> None:
        self.optimizers = optimizers
        self.param_groups = [g for o in optimizers for g in o.param_groups]

    def zero_grad(self, set_to_none: bool = True) -> None:
        for o in self.optimizers:
            o.zero_grad(set_to_none=set_to_none)

    def step(self) -> None:
        for o in self.optimizers:
            o.step()


SOFTPLUS_THRESHOLD = 20.0  # torch.nn.functional.softplus's: linear above it


@njit(cache=True, fastmath=True)
def _hidden(f, s, w1t, b1, h0):  # pragma: no cover - compiled
    """h0 = w1t.T f[s] + b1: one row's dense layer before its activation (the colour head's
    view-independent part, the label head's first layer)."""
    for j in range(b1.shape[0]):
        h0[j] = b1[j]
    for k in range(f.shape[1]):
        fk = f[s, k]
        for j in range(b1.shape[0]):
            h0[j] += w1t[k, j] * fk


@njit(cache=True, fastmath=True)
def _softplus(x):  # pragma: no cover - compiled
    return x if x > SOFTPLUS_THRESHOLD else math.log1p(math.exp(x))


@njit(cache=True, fastmath=True)
def _shade_fwd(f, v, ri, hidx, w, w1t, b1, w2, b2, l1t, lb1, l2, lb2, view, rgb_s, rgb0_s,
               p_s, rgb, probs, resid):  # pragma: no cover - compiled
    """The heads at the heavy samples s = hidx[i] (ray ri[s]) and their composite: per
    sample rgb_s = softplus(w2 relu(h0 + v[ri]) + b2), rgb0_s (``view``: h0 alone),
    p_s = softmax(l2 relu(l1t.T f + lb1) + lb2); per ray rgb, probs, resid (sums of w
    times rgb_s, p_s, |rgb_s - rgb0_s| summed over channels)."""
    n_h, n_lh, n_k = b1.shape[0], lb1.shape[0], l2.shape[0]
    zero = np.zeros(1, f.dtype)[0]
    h0 = np.empty(n_h, f.dtype)
    a = np.empty(n_lh, f.dtype)
    zl = np.empty(n_k)
    for i in range(hidx.shape[0]):
        s = hidx[i]
        r = ri[s]
        ws = w[s]
        _hidden(f, s, w1t, b1, h0)
        res = 0.0
        for c in range(3):
            acc = b2[c]
            acc0 = b2[c]
            for j in range(n_h):
                acc += w2[c, j] * max(h0[j] + v[r, j], zero)
                acc0 += w2[c, j] * max(h0[j], zero)
            rgb_s[i, c] = _softplus(acc)
            rgb[r, c] += ws * rgb_s[i, c]
            if view:
                rgb0_s[i, c] = _softplus(acc0)
                res += abs(rgb_s[i, c] - rgb0_s[i, c])
        if view:
            resid[r] += ws * res
        if n_k == 0:
            continue
        _hidden(f, s, l1t, lb1, a)
        top = -np.inf
        for c in range(n_k):
            acc = lb2[c]
            for m in range(n_lh):
                acc += l2[c, m] * max(a[m], zero)
            zl[c] = acc
            top = max(top, acc)
        tot = 0.0
        for c in range(n_k):
            zl[c] = math.exp(zl[c] - top)
            tot += zl[c]
        for c in range(n_k):
            p_s[i, c] = zl[c] / tot
            probs[r, c] += ws * p_s[i, c]


@njit(cache=True, fastmath=True)
def _shade_bwd(f, v, ri, hidx, w, w1t, b1, w2, l1t, lb1, l2, view, rgb_s, rgb0_s, p_s, g_rgb,
               g_probs, g_resid, gf, gw, gv, gw1t, gb1, gw2, gb2, gl1t, glb1, gl2,
               glb2):  # pragma: no cover - compiled
    """The gradients of `_shade_fwd`'s inputs (f, w at the heavy samples; v, the weights)
    from those of rgb, probs, resid, adding into them (zeroed by the caller). Hidden-unit
    loops innermost (vectorised), constants in the arrays' dtype."""
    n_h, n_f, n_lh, n_k = b1.shape[0], f.shape[1], lb1.shape[0], l2.shape[0]
    zero = np.zeros(1, f.dtype)[0]
    h0 = np.empty(n_h, f.dtype)
    gh0 = np.empty(n_h, f.dtype)
    a = np.empty(n_lh, f.dtype)
    ga = np.empty(n_lh, f.dtype)
    gz = np.zeros(3, f.dtype)
    gq = np.zeros(3, f.dtype)
    gzl = np.zeros(max(n_k, 1), f.dtype)
    for i in range(hidx.shape[0]):
        s = hidx[i]
        r = ri[s]
        ws = w[s]
        gws = 0.0
        gres = g_resid[r] * ws if view else 0.0
        for c in range(3):
            y = rgb_s[i, c]
            gws += g_rgb[r, c] * y
            gy = g_rgb[r, c] * ws
            if view:
                y0 = rgb0_s[i, c]
                sg = 1.0 if y > y0 else (-1.0 if y < y0 else 0.0)
                gy += gres * sg
                gq[c] = -gres * sg * -math.expm1(-y0)  # softplus' = 1 - exp(-softplus)
                gws += g_resid[r] * abs(y - y0)
            gz[c] = gy * -math.expm1(-y)
        _hidden(f, s, w1t, b1, h0)
        g0, g1, g2 = gz[0], gz[1], gz[2]
        q0, q1, q2 = (gq[0], gq[1], gq[2]) if view else (zero, zero, zero)
        for j in range(n_h):
            hj = h0[j] + v[r, j]
            ah = max(hj, zero)
            a0 = max(h0[j], zero)
            gw2[0, j] += g0 * ah + q0 * a0
            gw2[1, j] += g1 * ah + q1 * a0
            gw2[2, j] += g2 * ah + q2 * a0
            gh = (g0 * w2[0, j] + g1 * w2[1, j] + g2 * w2[2, j]) if hj > zero else zero
            gv[r, j] += gh
            g_0 = (q0 * w2[0, j] + q1 * w2[1, j] + q2 * w2[2, j]) if h0[j] > zero else zero
            gh0[j] = gh + g_0
            gb1[j] += gh0[j]
        gb2[0] += g0 + q0
        gb2[1] += g1 + q1
        gb2[2] += g2 + q2
        for k in range(n_f):
            fk = f[s, k]
            acc = zero
            for j in range(n_h):
                gw1t[k, j] += gh0[j] * fk
                acc += gh0[j] * w1t[k, j]
            gf[s, k] += acc
        if n_k > 0:
            dot = 0.0
            for c in range(n_k):
                gws += g_probs[r, c] * p_s[i, c]
                dot += g_probs[r, c] * ws * p_s[i, c]
            for c in range(n_k):  # softmax backward
                gzl[c] = p_s[i, c] * (g_probs[r, c] * ws - dot)
            _hidden(f, s, l1t, lb1, a)
            for m in range(n_lh):
                ga[m] = zero
            for c in range(n_k):
                gc = gzl[c]
                glb2[c] += gc
                for m in range(n_lh):
                    gl2[c, m] += gc * max(a[m], zero)
                    ga[m] += gc * l2[c, m]
            for m in range(n_lh):
                ga[m] = ga[m] if a[m] > zero else zero
                glb1[m] += ga[m]
            for k in range(n_f):
                fk = f[s, k]
                acc = zero
                for m in range(n_lh):
                    gl1t[k, m] += ga[m] * fk
                    acc += ga[m] * l1t[k, m]
                gf[s, k] += acc
        gw[s] += gws


class _Shade(torch.autograd.Function):
    @staticmethod
    def forward(ctx, f, w, v, b1, w1, w2, b2, l1, lb1, l2, lb2, ri, hidx, n_rays, view):
        def np_(x):
            return x.detach().contiguous().numpy()

        fn, wn, vn, b1n, w2n, b2n, lb1n, l2n, lb2n = map(np_, (f, w, v, b1, w2, b2, lb1, l2,
                                                                 lb2))
        w1t = np.ascontiguousarray(w1.detach().numpy().T)
        l1t = np.ascontiguousarray(l1.detach().numpy().T)
        rin, hn = ri.numpy(), hidx.numpy()
        dt, n_hv, n_k = fn.dtype, hn.shape[0], l2n.shape[0]
        rgb_s, rgb0_s = np.empty((n_hv, 3), dt), np.empty((n_hv if view else 0, 3), dt)
        p_s = np.empty((n_hv, n_k), dt)
        rgb, probs = np.zeros((n_rays, 3), dt), np.zeros((n_rays, n_k), dt)
        resid = np.zeros(n_rays, dt)
        _shade_fwd(fn, vn, rin, hn, wn, w1t, b1n, w2n, b2n, l1t, lb1n, l2n, lb2n, view, rgb_s,
                   rgb0_s, p_s, rgb, probs, resid)
        ctx.saved = (fn, wn, vn, rin, hn, w1t, b1n, w2n, l1t, lb1n, l2n, view, rgb_s, rgb0_s,
                     p_s)
        return torch.from_numpy(rgb), torch.from_numpy(probs), torch.from_numpy(resid)

    @staticmethod
    def backward(ctx, g_rgb, g_probs, g_resid):
        fn, wn, vn, rin, hn, w1t, b1n, w2n, l1t, lb1n, l2n, view, rgb_s, rgb0_s, p_s = ctx.saved
        dt, n_k = fn.dtype, l2n.shape[0]
        n_rays = g_rgb.shape[0] if g_rgb is not None else vn.shape[0]

        def arr(g, shape):
            return np.zeros(shape, dt) if g is None else g.contiguous().numpy()

        g_rgb, g_probs = arr(g_rgb, (n_rays, 3)), arr(g_probs, (n_rays, n_k))
        g_resid = arr(g_resid, n_rays)
        z = np.zeros_like
        gf, gw, gv, gw1t, gb1, gw2 = z(fn), z(wn), z(vn), z(w1t), z(b1n), z(w2n)
        gb2, gl1t, glb1, gl2, glb2 = np.zeros(3, dt), z(l1t), z(lb1n), z(l2n), np.zeros(n_k, dt)
        _shade_bwd(fn, vn, rin, hn, wn, w1t, b1n, w2n, l1t, lb1n, l2n, view, rgb_s, rgb0_s, p_s,
                   g_rgb, g_probs, g_resid, gf, gw, gv, gw1t, gb1, gw2, gb2, gl1t, glb1, gl2,
                   glb2)
        t = torch.from_numpy
        return (t(gf), t(gw), t(gv), t(gb1), t(np.ascontiguousarray(gw1t.T)), t(gw2), t(gb2),
                t(np.ascontiguousarray(gl1t.T)), t(glb1), t(gl2), t(glb2), None, None, None,
                None)


def shade(field, f: Tensor, w: Tensor, heavy: Tensor, ray_idx: Tensor, dirs: Tensor,
          labels: bool = False, view: bool = False) -> tuple[Tensor, Tensor, Tensor]:
    """`nerf.field.RadianceField.shade` at the samples ``heavy`` [H] (long indices into the
    S samples) and its composite, in one numba pass: features ``f`` [S, F], weights ``w``
    [S], rays ``ray_idx`` [S] with unit directions ``dirs`` [N, 3]. The first layer's view
    part (SH degrees >= 1) is computed once per ray, in torch. Returns per ray rgb [N, 3]
    (sum of w times the linear radiance), the object probabilities [N, n_labels - 1]
    (``labels`` and a label head; else [N, 0]) and the view residual [N] (``view``; else
    0). Differentiable in ``f``, ``w`` and every head parameter. CPU, one dtype."""
    from nerf.sh import sh_encode

    lin1, lin2 = field.head[0], field.head[2]
    nf = f.shape[1]
    sh = sh_encode(dirs, field.config.sh_degree)
    v = torch.nn.functional.linear(sh[:, 1:], lin1.weight[:, nf + 1:])  # [N, H]
    b1 = lin1.bias + float(sh[0, 0]) * lin1.weight[:, nf] if len(sh) else lin1.bias
    if labels and field.label_head is not None:
        l1, l2 = field.label_head[0], field.label_head[2]
        lab = (l1.weight, l1.bias, l2.weight, l2.bias)
    else:
        e = f.new_zeros((0,))
        lab = (f.new_zeros((0, nf)), e, f.new_zeros((0, 0)), e)
    return _Shade.apply(f, w, v, b1, lin1.weight[:, :nf], lin2.weight, lin2.bias, *lab,
                        ray_idx.contiguous(), heavy.contiguous(), int(dirs.shape[0]), bool(view))
