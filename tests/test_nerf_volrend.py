"""Closed-form checks of the NeRF's building blocks: compositing, distortion, SH, grids,
ray-box intervals and occupancy-skipping sampling."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from nerf.bounds import Box
from nerf.config import ConfigError, NerfConfig
from nerf.field import RadianceField, cell_tv
from nerf.grid import corners, trilinear
from nerf.sampler import box_interval, march
from nerf.sh import sh_encode
from nerf.volrend import accumulate, distortion, render_weights


def test_render_weights_hand_worked():
    # Ray 0: tau = [ln 2, ln 2, ln 4] -> alpha = 1 - exp(-tau) = [1/2, 1/2, 3/4];
    #   T = exp(-sum of earlier tau) = [1, 1/2, 1/4]; w = T * alpha = [1/2, 1/4, 3/16];
    #   opacity = sum w = 15/16 = 1 - exp(-(ln 2 + ln 2 + ln 4)) = 1 - 1/16.
    # Ray 1: no samples (opacity 0). Ray 2: tau = [ln 10] -> alpha = w = 9/10, T = [1].
    tau = torch.tensor([math.log(2), math.log(2), math.log(4), math.log(10)])
    ray = torch.tensor([0, 0, 0, 2])
    w, trans = render_weights(tau, ray, 3)
    assert torch.allclose(w, torch.tensor([0.5, 0.25, 0.1875, 0.9]))
    assert torch.allclose(trans, torch.tensor([1.0, 0.5, 0.25, 1.0]))
    opacity = accumulate(None, w, ray, 3)
    assert torch.allclose(opacity, torch.tensor([15 / 16, 0.0, 0.9]))
    # Expected depth of ray 0 with samples at t = [1, 2, 3]: (1/2 + 2/4 + 3 * 3/16) / (15/16)
    depth = accumulate(torch.tensor([1.0, 2.0, 3.0, 5.0]), w, ray, 3)
    assert torch.allclose(depth[0] / opacity[0], torch.tensor((0.5 + 0.5 + 9 / 16) * 16 / 15))


def test_render_weights_rejects_mismatched_shapes():
    with pytest.raises(ValueError, match="tau and ray_idx: expected equal 1-d shapes"):
        render_weights(torch.zeros(3), torch.zeros(2, dtype=torch.long), 1)


def test_distortion_hand_worked():
    # Two samples of weight 1/2 at t = 1 and t = 2, interval 0.1:
    #   sum_ij w_i w_j |t_i - t_j| = 2 * 1/4 * 1 = 1/2;  1/3 sum w_i^2 delta = 1/3 * 1/2 * 0.1
    w = torch.tensor([0.5, 0.5, 1.0])
    t = torch.tensor([1.0, 2.0, 7.0])
    ray = torch.tensor([0, 0, 1])
    got = distortion(w, t, 0.1, ray, 2)
    # ray 1: one sample, only the 1/3 w^2 delta term
    assert torch.allclose(got, torch.tensor([0.5 + 0.1 / 6, 0.1 / 3]))


def test_sh_basis_is_orthonormal():
    # Real SH are orthonormal on the sphere: integral Y_i Y_j = delta_ij. A Fibonacci
    # lattice of 20000 points integrates these degree <= 6 products to ~1e-4.
    n = 20000
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = math.pi * (1 + 5 ** 0.5) * k
    d = np.stack([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z], -1)
    y = sh_encode(torch.tensor(d, dtype=torch.float64), 3)
    gram = (y.T @ y) * (4 * math.pi / n)
    assert torch.allclose(gram, torch.eye(16, dtype=torch.float64), atol=2e-3)
    assert math.isclose(float(y[0, 0]), 0.5 / math.sqrt(math.pi))


def test_trilinear_is_exact_for_affine_functions():
    shape = (4, 5, 3)
    g = torch.stack(torch.meshgrid(*[torch.arange(s, dtype=torch.float64) for s in shape],
                                   indexing="ij"), -1).reshape(-1, 3)
    values = (g @ torch.tensor([1.5, -2.0, 0.25], dtype=torch.float64) + 3.0)[:, None]
    u = torch.tensor([[0.3, 1.7, 0.2], [2.99, 4.0, 2.0], [0.0, 0.0, 0.0]], dtype=torch.float64)
    expect = u @ torch.tensor([1.5, -2.0, 0.25], dtype=torch.float64) + 3.0
    assert torch.allclose(trilinear(values, shape, u)[:, 0], expect)


def test_corners_are_each_corners_product_of_axis_weights_bit_for_bit():
    """The outer-product weights equal the per-corner product over x, y, z, and the flat
    indices the per-corner C-order index, to the bit (a training run's weights depend on
    both), clamped at the grid's boundary cells."""
    shape = (7, 6, 5)
    u = torch.rand(500, 3, generator=torch.Generator().manual_seed(0)) * 8 - 1
    idx, w = corners(u, shape)
    hi = torch.tensor([n - 2 for n in shape])
    uc = torch.minimum(u.clamp(min=0.0), (hi + 1).float())
    i0 = torch.minimum(uc.floor().long(), hi)
    f = uc - i0.float()
    for c, (a, b, e) in enumerate((a, b, e) for a in (0, 1) for b in (0, 1) for e in (0, 1)):
        axes = [f[:, i] if o else 1.0 - f[:, i] for i, o in enumerate((a, b, e))]
        assert torch.equal(w[:, c], axes[0] * axes[1] * axes[2])
        ii = i0 + torch.tensor([a, b, e])
        assert torch.equal(idx[:, c], (ii[:, 0] * shape[1] + ii[:, 1]) * shape[2] + ii[:, 2])
    assert int(idx.max()) < shape[0] * shape[1] * shape[2] and int(idx.min()) >= 0


def test_box_interval_closed_form():
    o = torch.tensor([[-1.0, 0.5, 0.5], [0.5, 0.5, 0.5], [-1.0, 5.0, 0.5]])
    d = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    t0, t1 = box_interval(o, d, torch.tensor([2.0, 1.0, 1.0]))
    assert torch.allclose(t0[:2], torch.tensor([1.0, 0.0]))  # enters at x = 0; starts inside
    assert torch.allclose(t1[:2], torch.tensor([3.0, 0.5]))  # leaves at x = 2; at z = 1
    assert t1[2] < t0[2]  # misses the box


def test_march_samples_the_whole_occupied_box_at_the_step():
    box = Box((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))
    field = RadianceField(box, NerfConfig(res=33, coarse_levels=0, upsample_at=()))
    # voxel = 2 / 32, step = voxel / 2: a ray along z through the box has 2 / step samples
    o = torch.tensor([[0.01, 0.02, 3.0]])
    d = torch.tensor([[0.0, 0.0, -1.0]])
    s = march(field, o, d)
    assert s.t.numel() == round(2.0 / field.step) == 64
    assert torch.allclose(s.t[:2], torch.tensor([2.0 + 0.5 * field.step, 2.0 + 1.5 * field.step]))
    # empty space is skipped: only a dense blob in the corner x, y < -0.5 stays occupied
    # (occupancy is dilated by one 4-cell coarse block for the segment test, not further)
    with torch.no_grad():
        raw = field.density.view(*field.shape)
        raw.fill_(-30.0)
        raw[:4, :4, :] = 10.0
    field.update_occupancy()
    assert march(field, o, d).t.numel() == 0
    corner = march(field, torch.tensor([[-0.95, -0.95, 3.0]]), d)
    assert corner.t.numel() > 0


def test_config_errors_name_the_field():
    with pytest.raises(ConfigError, match=r"config\.colour: unknown key"):
        NerfConfig.from_dict({"colour": 1})
    with pytest.raises(ConfigError, match=r"config\.res: expected an integer >= 16"):
        NerfConfig(res=4)
    with pytest.raises(ConfigError, match=r"config\.upsample_at: expected 2 increasing"):
        NerfConfig(upsample_at=(0.5, 0.2))


def test_cell_tv_hand_worked():
    # Corner values 0..7 (index a*4 + b*2 + c): the 4 x-edges differ by 4, the 4 y-edges by
    # 2, the 4 z-edges by 1, so the mean squared edge difference is (4*16 + 4*4 + 4*1) / 12.
    assert torch.allclose(cell_tv(torch.arange(8.0)[None]), torch.tensor([7.0]))
    assert cell_tv(torch.zeros(0, 8, 3)).shape == (0,)


def test_depth_loss_is_zero_for_a_perfect_depth_and_positive_otherwise():
    from nerf.train import depth_loss

    target = torch.tensor([2.0, 0.0, 3.5, 4.0])  # ray 1 is background: not supervised
    assert float(depth_loss(target.clone(), target, 0.02)) == 0.0
    assert float(depth_loss(torch.tensor([2.0, 9.0, 3.5, 4.0]), target, 0.02)) == 0.0
    off = torch.tensor([2.5, 0.0, 3.5, 4.0], requires_grad=True)
    loss = depth_loss(off, target, 0.02)
    # smooth L1: |0.5| > beta, so 0.5 - beta / 2, averaged over the 3 foreground rays
    assert math.isclose(float(loss.detach()), (0.5 - 0.01) / 3, rel_tol=1e-6)
    loss.backward()
    assert off.grad[0] > 0 and off.grad[1] == 0
    assert float(depth_loss(torch.ones(3), torch.zeros(3), 0.02)) == 0.0  # no foreground


def _blob_field():
    box = Box((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))
    field = RadianceField(box, NerfConfig(res=33, coarse_levels=0, upsample_at=()))
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        raw = field.density.view(*field.shape)
        raw.copy_(torch.randn(raw.shape, generator=g) * 2.0 + 6.0)  # fog: alpha ~ 4e-4
        raw[8:24, 8:24, 8:20] += 12.0  # an opaque block in the fog
        field.features.copy_(torch.randn(field.features.shape, generator=g))
    field.update_occupancy()
    o = torch.randn(64, 3, generator=g) * 0.3 + torch.tensor([0.0, 0.0, 3.0])
    d = torch.tensor([0.0, 0.0, -3.0]) + torch.randn(64, 3, generator=g) * 0.3 - o * 0.3
    return field, o, d / d.norm(dim=-1, keepdim=True)


def test_march_windows_together_give_the_full_march():
    field, o, d = _blob_field()
    full = march(field, o, d)
    parts = [march(field, o, d, segments=(a, a + 3)) for a in range(0, full.n_seg_max, 3)]
    assert all(p.n_seg_max == full.n_seg_max for p in parts)
    key = torch.cat([p.ray_idx.double() * 1e3 + p.t.double() for p in parts]).sort().values
    want = (full.ray_idx.double() * 1e3 + full.t.double()).sort().values
    assert torch.equal(key, want)


def test_terminating_render_matches_the_full_render(monkeypatch):
    import nerf.render
    from nerf.render import render_rays, render_rays_terminating

    field, o, d = _blob_field()
    monkeypatch.setattr(nerf.render, "NORMAL_WEIGHT_THRESHOLD", 0.0)
    with torch.no_grad():
        full = render_rays(field, o, d, normals=True)
    exact = render_rays_terminating(field, o, d, normals=True, t_stop=0.0,
                                    weight_threshold=field.config.weight_threshold,
                                    surface_opacity=0.0)  # render_rays' expected distance
    for k in ("rgb", "opacity", "depth", "normal"):
        assert torch.allclose(exact[k], full[k], atol=1e-4), k
    # twin: inference's default depth, the surface, is not the expected distance
    surf = render_rays_terminating(field, o, d, normals=True, t_stop=0.0,
                                   weight_threshold=field.config.weight_threshold)
    assert not torch.allclose(surf["depth"], full["depth"], atol=1e-4)
    assert float(full["opacity"].max()) > 0.99  # some rays do terminate early
    early = render_rays_terminating(field, o, d, normals=True)
    assert torch.allclose(early["opacity"], full["opacity"], atol=2e-3)
    assert torch.allclose(early["rgb"], full["rgb"], atol=2e-2)


def _sdf_field(sdf, res: int = 41):
    """A field whose raw density is a steep ramp across the zero set of ``sdf`` (world
    points [P, 3] -> [P]): opaque inside, empty outside."""
    box = Box((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))
    field = RadianceField(box, NerfConfig(res=res, coarse_levels=0, upsample_at=()))
    ax = [torch.arange(n, dtype=torch.float32) * field.voxel - 1.0 for n in field.shape]
    pts = torch.stack(torch.meshgrid(*ax, indexing="ij"), -1).reshape(-1, 3)
    with torch.no_grad():
        field.density.copy_((-sdf(pts) / field.voxel * 4.0).clamp(-20, 20)[:, None] + 10.0)
    field.update_occupancy()
    return field


@pytest.mark.parametrize("method", ["depth", "smoothed"])
def test_normals_of_a_plane_and_a_sphere(method):
    from nerf.normals import normals_at

    g = torch.Generator().manual_seed(1)
    tilt = torch.tensor([0.0, 0.0, 1.0])
    plane = _sdf_field(lambda p: p @ tilt - 0.1)
    pts = torch.rand(200, 3, generator=g) * 1.2 - 0.6
    pts[:, 2] = 0.1
    n = normals_at(plane, pts, method)
    err = torch.rad2deg(torch.arccos((n @ tilt).clamp(-1, 1)))
    assert float(err.max()) < 0.5, float(err.max())
    sphere = _sdf_field(lambda p: p.norm(dim=-1) - 0.6)
    dirs = torch.randn(200, 3, generator=g)
    dirs = dirs / dirs.norm(dim=-1, keepdim=True)
    n = normals_at(sphere, 0.6 * dirs, method)
    err = torch.rad2deg(torch.arccos((n * dirs).sum(-1).clamp(-1, 1)))
    assert float(err.mean()) < 2.0, float(err.mean())
    # twin: a plane tilted by 10 degrees is measured as tilted, far above the floor
    t = torch.tensor([0.0, math.sin(math.radians(10)), math.cos(math.radians(10))])
    tilted = _sdf_field(lambda p: p @ t - 0.1)
    pts[:, 2] = (0.1 - pts[:, 1] * t[1]) / t[2]
    n = normals_at(tilted, pts, method)
    err = torch.rad2deg(torch.arccos((n @ tilt).clamp(-1, 1)))
    assert float(err.mean()) > 9.0


def test_density_grid_is_the_fields_density_at_the_grid_points():
    import nerf
    from nerf.visibility import DensityGrid

    field, _, _ = _blob_field()
    grid = nerf.density_grid(field)
    assert isinstance(grid, DensityGrid) and grid.sigma.shape == tuple(field.shape)
    assert grid.sigma.dtype == np.float32 and grid.sigma.flags["C_CONTIGUOUS"]
    assert grid.lo.dtype == np.float64 and grid.voxel == field.voxel
    ijk = torch.tensor([[12, 12, 12], [16, 10, 15], [20, 20, 18]])  # inside the opaque block
    idx, w = field.corners(ijk.float())
    want, _ = field.sigma(idx, w, tv=False)
    got = grid.sigma[ijk[:, 0], ijk[:, 1], ijk[:, 2]]
    assert np.allclose(got, want.detach().numpy(), rtol=1e-5)
