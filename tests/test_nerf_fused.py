"""The fused training kernels (`nerf.fused`): each autograd Function's gradients against
torch's (gradcheck in float64, and a broken twin that gradcheck catches), the fused render
against `nerf.render.render_rays` (values and every gradient, float64, to 1e-10), the sparse
Adam against torch's Adam where every row has a gradient, the corner max against torch's."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from toy_field import wall_field as _field
from toy_field import wall_rays as _rays

from nerf.bounds import Box
from nerf.config import NerfConfig
from nerf.field import RadianceField
from nerf.fused import (
    GridAdam,
    RowGrads,
    _Composite,
    _GridGather,
    _Shade,
    composite,
    corner_max,
    grid_gather,
    shade,
)
from nerf.render import render_rays, render_rays_fused

F64 = torch.float64


def _tiny_grids(seed=0, shape=(4, 3, 5), c=3):
    g = torch.Generator().manual_seed(seed)
    n = int(np.prod(shape))
    d = torch.randn(n, 1, generator=g, dtype=F64, requires_grad=True)
    f = torch.randn(n, c, generator=g, dtype=F64, requires_grad=True)
    # points inside, on the boundary and outside (clamped)
    u = torch.rand(9, 3, generator=g, dtype=F64) * (torch.tensor(shape, dtype=F64) + 1) - 0.5
    return d, f, u, shape


def test_grid_gather_gradients_are_torchs_and_a_broken_twin_fails():
    d, f, u, shape = _tiny_grids()

    def fn(dd, ff):
        return grid_gather(dd, ff, shape, u, None, tv=(True, True))

    assert torch.autograd.gradcheck(fn, (d, f))

    class Broken(_GridGather):  # drops the TV terms' gradient
        @staticmethod
        def backward(ctx, g_raw, g_f, g_tvd, g_tvf):
            return _GridGather.backward(ctx, g_raw, g_f, None, None)

    def broken(dd, ff):
        return Broken.apply(dd, ff, u, shape, None, True, True)

    assert not torch.autograd.gradcheck(broken, (d, f), raise_exception=False)


def test_grid_gather_values_are_trilinear_and_cell_tv():
    from nerf.field import cell_tv
    from nerf.grid import corners, trilinear

    d, f, u, shape = _tiny_grids(1)
    raw, ff, tvd, tvf = grid_gather(d, f, shape, u, None, tv=(True, True))
    idx, _ = corners(u, shape)
    torch.testing.assert_close(raw, trilinear(d, shape, u)[:, 0], rtol=0, atol=1e-12)
    torch.testing.assert_close(ff, trilinear(f, shape, u), rtol=0, atol=1e-12)
    torch.testing.assert_close(tvd, cell_tv(d[idx][..., 0]), rtol=0, atol=1e-12)
    torch.testing.assert_close(tvf, cell_tv(f[idx]), rtol=0, atol=1e-12)


def test_the_sink_holds_the_dense_gradient_on_the_touched_rows():
    d, f, u, shape = _tiny_grids(2)
    g = torch.Generator().manual_seed(5)
    out = grid_gather(d, f, shape, u, None, tv=(True, False))
    coef = [torch.randn(o.shape, generator=g, dtype=F64) for o in out[:3]]
    dense = torch.autograd.grad(sum((o * c).sum() for o, c in zip(out[:3], coef, strict=True)),
                                (d, f))
    sink = RowGrads(d, f)
    out = grid_gather(d, f, shape, u, sink, tv=(True, False))
    sum((o * c).sum() for o, c in zip(out[:3], coef, strict=True)).backward()
    assert d.grad is None and f.grad is None
    for got, want in zip(sink.grads, dense, strict=True):
        np.testing.assert_allclose(got, want.numpy(), rtol=0, atol=1e-12)
    from nerf.grid import corners

    rows = sorted(sink.touched().tolist())
    assert rows == sorted(set(corners(u, shape)[0].reshape(-1).tolist()))
    sink.clear()
    assert sink.n == 0 and not any(np.any(x) for x in sink.grads) and not sink.mark.any()


def _packed(seed=0):
    g = torch.Generator().manual_seed(seed)
    counts = [3, 1, 5, 4]
    ray_idx = torch.repeat_interleave(torch.arange(4), torch.tensor(counts))
    t = torch.cat([torch.sort(torch.rand(c, generator=g, dtype=F64) * 3)[0] + 1 for c in counts])
    raw = (torch.randn(len(t), generator=g, dtype=F64) * 2 + 3).requires_grad_(True)
    return raw, t, ray_idx


def test_composite_gradients_are_torchs_and_a_broken_twin_fails():
    raw, t, ri = _packed()
    shift, scale, delta = -3.0, 0.4, 0.2

    def fn(r):
        return composite(r, shift, scale, t, delta, ri, 5, distortion=True)

    assert torch.autograd.gradcheck(fn, (raw,))

    class Broken(_Composite):  # forgets the distortion's gradient
        @staticmethod
        def backward(ctx, g_w, g_op, g_dsum, g_dist):
            return _Composite.backward(ctx, g_w, g_op, g_dsum, torch.zeros_like(g_dist))

    def broken(r):
        return Broken.apply(r, shift, scale, t, delta, ri, 5, True)

    assert not torch.autograd.gradcheck(broken, (raw,), raise_exception=False)


def test_composite_values_are_volrends():
    from nerf.field import activate
    from nerf.volrend import accumulate, distortion, render_weights

    raw, t, ri = _packed(1)
    shift, scale, delta = -3.0, 0.4, 0.2
    w, op, dsum, dist = composite(raw, shift, scale, t, delta, ri, 5, distortion=True)
    ww, _ = render_weights(activate(raw + shift) * scale, ri, 5)
    torch.testing.assert_close(w, ww, rtol=0, atol=1e-14)
    torch.testing.assert_close(op, accumulate(None, ww, ri, 5), rtol=0, atol=1e-14)
    torch.testing.assert_close(dsum, accumulate(t, ww, ri, 5), rtol=0, atol=1e-14)
    torch.testing.assert_close(dist, distortion(ww, t, delta, ri, 5), rtol=0, atol=1e-14)


def _small_field():
    box = Box((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0), near=0.5)
    cfg = NerfConfig(res=16, features=3, hidden=6, label_hidden=5, coarse_levels=0,
                     upsample_at=())
    field = RadianceField(box, cfg, n_labels=3).to(F64)
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for p in field.parameters():
            p.copy_(torch.randn(p.shape, generator=g, dtype=F64))
    return field


def test_shade_gradients_are_torchs_and_a_broken_twin_fails():
    field = _small_field()
    g = torch.Generator().manual_seed(1)
    ri = torch.tensor([0, 0, 1, 1, 1, 3])
    f = torch.randn(6, 3, generator=g, dtype=F64, requires_grad=True)
    w = torch.rand(6, generator=g, dtype=F64, requires_grad=True)
    dirs = torch.nn.functional.normalize(torch.randn(4, 3, generator=g, dtype=F64), dim=-1)
    heavy = torch.tensor([0, 2, 3, 4, 5])
    ps = [field.head[0].weight, field.head[0].bias, field.head[2].weight, field.head[2].bias,
          field.label_head[0].weight, field.label_head[0].bias, field.label_head[2].weight,
          field.label_head[2].bias]

    def fn(ff, ww, *_):
        return shade(field, ff, ww, heavy, ri, dirs, labels=True, view=True)

    assert torch.autograd.gradcheck(fn, (f, w, *ps))

    class Broken(_Shade):  # loses the view residual's gradient
        @staticmethod
        def backward(ctx, g_rgb, g_probs, g_resid):
            return _Shade.backward(ctx, g_rgb, g_probs, torch.zeros_like(g_resid))

    def broken(ff, ww):
        nf = 3
        lin1, lin2 = field.head[0], field.head[2]
        from nerf.sh import sh_encode

        sh = sh_encode(dirs, field.config.sh_degree)
        v = torch.nn.functional.linear(sh[:, 1:], lin1.weight[:, nf + 1:])
        b1 = lin1.bias + float(sh[0, 0]) * lin1.weight[:, nf]
        l1, l2 = field.label_head[0], field.label_head[2]
        return Broken.apply(ff, ww, v, b1, lin1.weight[:, :nf], lin2.weight, lin2.bias,
                            l1.weight, l1.bias, l2.weight, l2.bias, ri, heavy, 4, True)

    assert not torch.autograd.gradcheck(broken, (f, w), raise_exception=False)


def test_shade_values_are_the_fields_heads_composited():
    from nerf.volrend import accumulate

    field = _small_field()
    g = torch.Generator().manual_seed(2)
    ri = torch.tensor([0, 1, 1, 2])
    f = torch.randn(4, 3, generator=g, dtype=F64)
    w = torch.rand(4, generator=g, dtype=F64)
    dirs = torch.nn.functional.normalize(torch.randn(3, 3, generator=g, dtype=F64), dim=-1)
    heavy = torch.tensor([0, 1, 3])
    rgb, probs, resid = shade(field, f, w, heavy, ri, dirs, labels=True, view=True)
    c, p, r = field.shade(f[heavy], dirs[ri[heavy]], labels=True, view=True)
    for got, want in ((rgb, c), (probs, p), (resid, r)):
        torch.testing.assert_close(got, accumulate(want, w[heavy], ri[heavy], 3), rtol=0,
                                   atol=1e-12)


@pytest.mark.parametrize("t_stop", [1e-4, 0.0])
def test_the_fused_render_is_render_rays_values_and_gradients(t_stop):
    field = _field(0)
    with torch.no_grad():
        field.density.mul_(0.5)  # fog in front of the wall: heavy and light samples
    field = field.to(F64)
    o, d, off = (x.to(F64) for x in _rays(200, 0))
    kw = {"offset": off, "distortion_loss": True, "labels": True, "t_stop": t_stop,
          "view_residual": True, "tv": (True, True)}
    keys = ["rgb", "opacity", "depth", "label_probs", "view_residual", "distortion"]
    ref = render_rays(field, o, d, **kw)
    sink = RowGrads(field.density, field.features)
    got = render_rays_fused(field, o, d, sink=sink, **kw)
    assert got["n_samples"] == ref["n_samples"] > 0
    assert bool((ref["depth"] > 0).any())
    g = torch.Generator().manual_seed(3)
    coef = {k: torch.randn(ref[k].shape, generator=g, dtype=F64) for k in keys}

    def loss(out):
        return (sum((out[k] * coef[k]).sum() for k in keys) + out["tv_density"]
                + 0.5 * out["tv_features"] + 0.1 * out["alpha_sum"])

    for k in [*keys, "tv_density", "tv_features", "alpha_sum"]:
        torch.testing.assert_close(got[k], ref[k], rtol=0, atol=1e-10)
    heads = [*field.head.parameters(), *field.label_head.parameters()]
    want = torch.autograd.grad(loss(ref), [field.density, field.features, *heads])
    loss(got).backward()  # the grids' gradient goes to the sink, the heads' to .grad
    assert field.density.grad is None and field.features.grad is None
    have = [p.grad for p in heads]
    for a, b in zip([torch.from_numpy(x) for x in sink.grads] + have, want, strict=True):
        torch.testing.assert_close(a, b, rtol=0, atol=1e-10)


def test_grid_adam_is_torchs_adam_where_every_row_has_a_gradient():
    box = Box((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0), near=0.5)
    field = RadianceField(box, NerfConfig(res=16, coarse_levels=0, upsample_at=()))
    d_ref, f_ref = (torch.nn.Parameter(p.detach().clone()) for p in
                    (field.density, field.features))
    ref = torch.optim.Adam([{"params": [d_ref], "lr": 0.3}, {"params": [f_ref], "lr": 0.1}],
                           betas=(0.9, 0.99), eps=1e-15, fused=True)
    opt = GridAdam(field.density, field.features, (0.3, 0.1))
    g = torch.Generator().manual_seed(0)
    n_v = field.density.shape[0]
    for step in range(5):
        gd, gf = torch.randn(n_v, 1, generator=g), torch.randn(n_v, 4, generator=g)
        d_ref.grad, f_ref.grad = gd.clone(), gf.clone()
        ref.step()
        sink = opt.sink
        sink.grads[0][:] = gd.numpy()
        sink.grads[1][:] = gf.numpy()
        sink.rows[:] = np.random.default_rng(step).permutation(n_v)
        sink.n = n_v
        opt.step()
        assert sink.n == 0 and not np.any(sink.grads[1])
    torch.testing.assert_close(field.density.detach(), d_ref.detach(), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(field.features.detach(), f_ref.detach(), rtol=1e-5, atol=1e-5)


def test_grid_adam_leaves_the_rows_without_a_gradient_alone():
    box = Box((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0), near=0.5)
    field = RadianceField(box, NerfConfig(res=16, coarse_levels=0, upsample_at=()))
    before = field.features.detach().clone()
    opt = GridAdam(field.density, field.features, (0.3, 0.1))
    s = opt.sink
    s.grads[1][[3, 7]] = 1.0
    s.rows[:2] = [3, 7]
    s.n = 2
    opt.step()
    moved = (field.features.detach() != before).any(-1)
    assert moved.nonzero()[:, 0].tolist() == [3, 7]


def test_corner_max_is_max_pool_bit_for_bit():
    raw = torch.randn(7, 5, 6, generator=torch.Generator().manual_seed(0))
    want = torch.nn.functional.max_pool3d(raw[None, None], 2, stride=1)[0, 0]
    assert torch.equal(corner_max(raw), want)
