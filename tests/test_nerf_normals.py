"""`nerf.normals`: the thickness (volume over area) that sets each object's ``labelled`` blur,
and the solid opacity the normals blur."""

from __future__ import annotations

import math

import torch

from nerf.normals import thickness


def _grid(n: int = 64) -> torch.Tensor:
    ax = torch.arange(n, dtype=torch.float32) - (n - 1) / 2
    return torch.stack(torch.meshgrid(ax, ax, ax, indexing="ij"), -1)


def _soft(sdf: torch.Tensor) -> torch.Tensor:
    """Occupancy with a one-voxel ramp across the surface ``sdf`` = 0 (voxels)."""
    return torch.clamp(0.5 - sdf, 0.0, 1.0)


def test_thickness_of_a_ball_and_a_tube():
    p = _grid()
    ball = _soft(p.norm(dim=-1) - 12.0)
    tube = _soft(torch.hypot(p[..., 0], p[..., 1]) - 8.0)  # along z, through the box
    assert math.isclose(thickness(ball), 12.0 / 3, rel_tol=0.1)
    # the tube runs out of the grid at both ends, so it has no end caps: r / 2
    assert math.isclose(thickness(tube), 8.0 / 2, rel_tol=0.1)
    # twin: a ball of half the radius reads half as thick
    small = _soft(p.norm(dim=-1) - 6.0)
    assert math.isclose(thickness(small) / thickness(ball), 0.5, rel_tol=0.12)


def _ball_with_a_soft_side(res: int = 49):
    """A ball of radius 0.5 in a 2-wide box whose density, behind a skin that stops rays
    alike all round, grows at once on its x < 0 side (a step's opacity 1 half a voxel in) but
    slowly on its x > 0 side (a step's opacity 0.55 for the first 3 voxels), as the NeRFs grow
    it on a sphere's lit side (`nerf.normals`' module docstring)."""
    from nerf.bounds import Box
    from nerf.config import NerfConfig
    from nerf.field import RadianceField

    field = RadianceField(Box((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)),
                          NerfConfig(res=res, coarse_levels=0, upsample_at=()))
    ax = [torch.arange(n, dtype=torch.float32) * field.voxel - 1.0 for n in field.shape]
    p = torch.stack(torch.meshgrid(*ax, indexing="ij"), -1).reshape(-1, 3)
    inside = (0.5 - p.norm(dim=-1)) / field.voxel  # voxels under the surface
    soft = torch.sigmoid(p[:, 0] / 0.1)  # 0 on the x < 0 side, 1 on the x > 0 side
    step_sigma = -math.log(1 - 0.55) / field.config.step_ratio  # a step's opacity 0.55
    sigma = torch.where(inside < 0, 1e-9, torch.where(
        inside < 3, (1 - soft) * 40.0 + soft * step_sigma, 40.0))
    with torch.no_grad():
        field.density.copy_((torch.log(sigma) - field.shift)[:, None])
    return field


def _sphere_points(n: int = 400, r: float = 0.5, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    v = torch.randn(n, 3, generator=g)
    v = v / v.norm(dim=-1, keepdim=True)
    return v[v[:, 2].abs() < 0.7] * r  # away from the poles


def test_solid_opacity_normals_ignore_how_the_density_grows_behind_the_surface():
    """The blurred solid opacity's normal is radial on a ball whose skin is softer on one
    side; the twin, a step's opacity blurred alike, leans toward that side."""
    from nerf.grid import trilinear
    from nerf.normals import _gradient, solid_opacity, unit

    field = _ball_with_a_soft_side()
    pts = _sphere_points()
    radial = pts / pts.norm(dim=-1, keepdim=True)
    tangent_x = torch.tensor([1.0, 0.0, 0.0]) - radial[:, :1] * radial
    tangent_x = tangent_x / tangent_x.norm(dim=-1, keepdim=True)

    def errors(length: float) -> tuple[float, float]:
        g = _gradient(solid_opacity(field, length), 3.0)
        n = unit(-trilinear(g, field.shape, field.to_voxel(pts)))
        ang = torch.rad2deg(torch.arccos((n * radial).sum(-1).clamp(-1, 1)))
        lean = torch.rad2deg(((n - radial) * tangent_x).sum(-1))  # toward +x, degrees
        return float(ang.mean()), float(lean.mean())

    solid, solid_lean = errors(8.0)
    step, step_lean = errors(field.config.step_ratio)
    print(f"solid {solid:.2f} deg (lean {solid_lean:.2f}), step {step:.2f} ({step_lean:.2f})")
    # measured: solid 0.43 deg (lean 0.02), step 1.70 deg (lean 1.46; the x < 0 half leans
    # little, so the mean over the ball is about half the soft side's)
    assert solid < 0.7 and abs(solid_lean) < 0.3
    assert step > 1.2 and step_lean > 1.0


def test_onset_distance_finds_where_the_density_reaches_the_half_level():
    """On a field whose log density grows linearly downward (exact under trilinear
    interpolation), rays straight down find the level's height (the kernel's own search is
    held to this one by the geometry march's torch-agreement tests). Twin: a window that
    starts where the density is already above the level keeps the depth."""
    from nerf.bounds import Box
    from nerf.config import NerfConfig
    from nerf.field import RadianceField
    from nerf.normals import ONSET_FROM, onset_distance, onset_log_sigma

    field = RadianceField(Box((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)),
                          NerfConfig(res=33, coarse_levels=0, upsample_at=()))
    z = torch.arange(field.shape[2], dtype=torch.float32) * field.voxel - 1.0
    level = onset_log_sigma() - field.shift
    z_star = 0.1  # the level's height
    with torch.no_grad():  # raw = level + 8 per world unit below z_star
        field.density.view(*field.shape)[:] = (level + 8.0 * (z_star - z)).view(1, 1, -1)
    n = 16
    g = torch.Generator().manual_seed(0)
    o = torch.cat([torch.rand(n, 2, generator=g) - 0.5, torch.full((n, 1), 0.9)], 1)
    d = torch.tensor([[0.0, 0.0, -1.0]]).expand(n, 3)
    want = 0.9 - z_star
    depth = torch.full((n,), want + 1.5 * field.voxel)  # the depth a skin behind
    got = onset_distance(field, o, d, depth)
    assert torch.allclose(got, torch.full((n,), want), atol=1e-4), got
    # twin: the window starts (ONSET_FROM voxels before the depth) past the level's height
    deep = torch.full((n,), want + (1.0 - ONSET_FROM) * field.voxel)
    assert torch.equal(onset_distance(field, o, d, deep), deep)


def test_normal_grids_do_not_depend_on_torch_threads():
    """The ``labelled`` gradient grids are the same bits on 1 and 2 torch threads (a serial
    run uses 2, a Dask worker 1, and their metrics must be equal). Twin: torch's own float32
    sum of a thickness area grid of this size differs between the two, so a thickness from
    it would move each object's blur, and the grids, by a last bit (with torch's sums in
    `nerf.normals.thickness` the first assertion fails)."""
    from nerf.bounds import Box
    from nerf.config import NerfConfig
    from nerf.field import RadianceField
    from nerf.normals import gradient_grids

    field = RadianceField(Box((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)),
                          NerfConfig(res=33, coarse_levels=0, upsample_at=()), n_labels=3)
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        field.density.copy_(torch.randn(field.density.shape, generator=g) * 4.0 + 12.0)
        field.features.copy_(torch.randn(field.features.shape, generator=g))
    before = torch.get_num_threads()
    grids, sums = [], []
    try:
        for n in (1, 2):
            torch.set_num_threads(n)
            for cached in ("_label_normal_grids", "_normal_grid"):
                if hasattr(field, cached):
                    delattr(field, cached)
            grids.append(gradient_grids(field).clone())
            vol = torch.rand(33, 33, 33, generator=torch.Generator().manual_seed(1))
            d = torch.gradient(vol)
            sums.append(torch.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2).sum().item())
    finally:
        torch.set_num_threads(before)
    assert torch.equal(grids[0], grids[1])
    assert sums[0] != sums[1]  # measured: 12646.29296875 against 12646.2939453125
