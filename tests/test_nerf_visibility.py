"""Shadow-ray transmittance through a density grid (nerf/visibility.py).

Hand-worked grids (uniform density, a slab, thin sheets, an opaque ball) with answers worked
out on paper, and a tiny `RadianceField` with a hand-set raw density against a fine-step
torch integration of the density its own renderer samples. Each threshold has a twin that
shows it bites.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from nerf.bounds import Box
from nerf.config import NerfConfig
from nerf.field import MAX_LOG, RadianceField
from nerf.render import RENDER_OCC_BLOCK, RENDER_OCC_THRESHOLD
from nerf.visibility import (
    FRONT_BACK_VOXELS,
    FRONT_LOG_TAU,
    DensityGrid,
    density_grid,
    front_offsets,
    surface_front,
    transmittance,
)


def box_length(o, d, lo, hi) -> float:
    """Length of the segment o -> o + d (d not unit) inside the box [lo, hi]."""
    o, d = np.asarray(o, float), np.asarray(d, float)
    t0, t1 = 0.0, 1.0
    for a in range(3):
        if d[a] == 0:
            assert lo[a] <= o[a] <= hi[a]
            continue
        ta, tb = (lo[a] - o[a]) / d[a], (hi[a] - o[a]) / d[a]
        t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
    return max(t1 - t0, 0.0) * float(np.linalg.norm(d))


# -- hand-worked grids --------------------------------------------------------------------

def test_uniform_density_is_exp_minus_sigma_times_length():
    s, voxel = 0.7, 0.25
    lo = np.array([-1.0, -2.0, 0.5])
    grid = DensityGrid(np.full((9, 17, 13), s, np.float32), lo, voxel)
    hi = grid.hi
    rng = np.random.default_rng(0)
    pts = rng.uniform(lo + 0.1, hi - 0.1, (200, 3)).astype(np.float32)
    for light in ([0.3, 0.1, 9.0], [-7.0, 3.0, 1.0], [0.0, 0.0, 2.0]):  # the last is inside
        got = transmittance(grid, pts, light, offset=0.0)
        want = np.array([math.exp(-s * box_length(p, np.subtract(light, p), lo, hi))
                         for p in pts.astype(float)])
        assert np.max(np.abs(got - want)) < 2e-5
        # twin: one voxel more or less of path is far outside that tolerance
        assert np.min(np.abs(want * math.exp(-s * voxel) - want)) > 1e-3


def test_slab_integral_includes_its_linear_ramps():
    # density s on points k = 4..9 along z, 0 elsewhere: along z the integral is s * 6 voxels
    # (5 full cells plus two half-voxel ramp triangles)
    s, voxel = 3.0, 0.1
    sig = np.zeros((6, 6, 16), np.float32)
    sig[:, :, 4:10] = s
    grid = DensityGrid(sig, np.zeros(3), voxel)
    p = np.array([[0.25, 0.25, 0.05]], np.float32)
    want = math.exp(-s * 6 * voxel)
    for step in (None, voxel / 7):
        got = float(transmittance(grid, p, [0.25, 0.25, 5.0], offset=0.0, step=step)[0])
        assert abs(got - want) < 1e-4 * want
    assert abs(math.exp(-s * 5 * voxel) - want) > 1e-2 * want  # twin: without the ramps


def test_thin_sheets_are_not_skipped():
    # one-point-thick sheets at z index 5 and 12 (12 is where two skipping blocks meet, and
    # the block below holds nothing else): each is
    # a tent 2 voxels wide, area s * voxel along z, so a ray with unit direction d crosses
    # s * voxel / |d_z| of optical depth per sheet
    s, voxel = 2.0, 0.05
    sig = np.zeros((40, 40, 24), np.float32)
    sig[:, :, 5] = s
    sig[:, :, 12] = s
    grid = DensityGrid(sig, np.zeros(3), voxel)
    rng = np.random.default_rng(1)
    pts = np.column_stack([rng.uniform(0.8, 1.1, 300), rng.uniform(0.8, 1.1, 300),
                           np.full(300, 0.1)]).astype(np.float32)
    light = np.array([1.4, 0.7, 3.0])
    d = light - pts.astype(float)
    dz = d[:, 2] / np.linalg.norm(d, axis=1)
    want = np.exp(-2 * s * voxel / dz)
    got = transmittance(grid, pts, light, offset=0.0, step=voxel / 40)
    assert np.max(np.abs(got - want)) < 2e-4
    assert np.min(np.abs(np.exp(-s * voxel / dz) - want)) > 2e-2  # twin: a sheet missed


def ball_grid(centre) -> DensityGrid:
    """An opaque ball (radius 0.5, 50 optical depths per voxel, a one-voxel ramp) on a grid."""
    voxel = 0.05
    lo = np.array([-1.0, -1.0, -1.0])
    ax = lo[0] + voxel * np.arange(41)
    x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
    sd = np.sqrt((x - centre[0]) ** 2 + (y - centre[1]) ** 2 + (z - centre[2]) ** 2) - 0.5
    sig = 50.0 / voxel * np.clip(0.5 - sd / voxel, 0.0, 1.0)
    return DensityGrid(sig.astype(np.float32), lo, voxel)


BALL_LIGHT = np.array([0.0, 0.0, 3.0])
BEHIND = np.array([[x, y, -0.9] for x in (-0.3, 0.0, 0.3) for y in (-0.3, 0.0, 0.25)],
                  np.float32)
BESIDE = np.array([[x, y, -0.9] for x, y in ((0.85, 0.0), (-0.85, 0.1), (0.1, 0.9),
                                             (0.7, 0.7))], np.float32)


def shadow_ok(grid: DensityGrid) -> bool:
    """Points behind the centred ball are shadowed and points beside it lit."""
    up = np.broadcast_to([0.0, 0.0, 1.0], BEHIND.shape)
    behind = transmittance(grid, BEHIND, BALL_LIGHT, normals=up)
    beside = transmittance(grid, BESIDE, BALL_LIGHT)
    return bool(np.all(behind < 1e-3) and np.all(beside > 0.999))


def test_opaque_ball_shadows_the_points_behind_it():
    assert shadow_ok(ball_grid((0.0, 0.0, 0.0)))


def test_shifted_ball_fails_the_shadow_test():
    assert not shadow_ok(ball_grid((0.45, 0.0, 0.0)))


def test_offset_keeps_a_surface_point_from_shadowing_itself():
    # an opaque slab (50 optical depths per voxel) up to z index 6, a point halfway up its
    # top ramp, light 20 degrees above the horizon
    voxel = 0.05
    sig = np.zeros((60, 20, 20), np.float32)
    sig[:, :, :7] = 50.0 / voxel
    grid = DensityGrid(sig, np.zeros(3), voxel)
    p = np.array([[0.5, 0.5, 6.5 * voxel]], np.float32)
    el = math.radians(20.0)
    light = p[0] + 10.0 * np.array([math.cos(el), 0.0, math.sin(el)])
    n = np.array([[0.0, 0.0, 1.0]], np.float32)
    for push in ("ray", "normal"):
        assert transmittance(grid, p, light, normals=n, push=push)[0] > 0.999
    assert transmittance(grid, p, light)[0] > 0.999  # no normal: 1.5 voxels along the ray
    # twin: without the push the point shadows itself
    assert transmittance(grid, p, light, normals=n, offset=0.0)[0] < 1e-3


def test_push_along_the_ray_stays_on_the_line_to_the_light():
    # an opaque ball (density, interpolated, up to radius 0.575) hides the light from a point
    # below it: the segment from (0.58, 0, -0.9) to the light passes 0.44 from the centre.
    # Pushed 6 voxels (0.3) along the tilted normal (0.6, 0, 0.8) it starts at
    # (0.76, 0, -0.66), and its segment passes 0.61 from the centre, clear of the ball;
    # pushed along the ray, it stays on the blocked line
    grid = ball_grid((0.0, 0.0, 0.0))
    light = np.array([0.0, 0.0, 3.0])
    p = np.array([[0.58, 0.0, -0.9]], np.float32)
    n = np.array([[0.6, 0.0, 0.8]], np.float32)
    off = 6 * grid.voxel
    assert transmittance(grid, p, light, normals=n, offset=off)[0] < 1e-3
    assert transmittance(grid, p, light, normals=n, offset=off, push="normal")[0] > 0.5


def test_shapes_and_range():
    grid = ball_grid((0.0, 0.0, 0.0))
    rng = np.random.default_rng(2)
    pts = rng.uniform(-1.2, 1.2, (4, 5, 3))
    out = transmittance(grid, pts, BALL_LIGHT, normals=rng.normal(size=(4, 5, 3)))
    assert out.shape == (4, 5) and out.dtype == np.float32
    assert np.all((out >= 0) & (out <= 1))
    flat = transmittance(grid, pts.reshape(-1, 3), BALL_LIGHT,
                         normals=rng.normal(size=(20, 3)) * 0)
    assert np.array_equal(flat, transmittance(grid, pts.reshape(-1, 3), BALL_LIGHT))
    assert transmittance(grid, pts[0, 0], BALL_LIGHT).shape == ()
    assert transmittance(grid, np.zeros((0, 3)), BALL_LIGHT).shape == (0,)
    # points and light entirely outside the box: nothing in between
    assert transmittance(grid, [[5.0, 5.0, 5.0]], [6.0, 5.0, 5.0])[0] == 1.0
    # a light closer than the offset: the push stops at the light, not past it and back
    # (pushed 2.0 from z = -0.9 to 1.1 and marched back to the light, it would cross the ball)
    assert transmittance(grid, [[0.0, 0.0, -0.9]], [0.0, 0.0, -0.85], offset=2.0)[0] == 1.0
    assert transmittance(grid, [[0.0, 0.0, 0.9]], [0.0, 0.0, 0.9])[0] == 1.0  # at the light


@pytest.mark.parametrize("kwargs, name", [
    ({"points": np.zeros((5, 2))}, "points"),
    ({"points": np.array([[0.0, np.nan, 0.0]])}, "points"),
    ({"points": np.array(["a", "b", "c"])}, "points"),
    ({"light": [0.0, 1.0]}, "light"),
    ({"light": [0.0, np.inf, 1.0]}, "light"),
    ({"normals": np.zeros((4, 3))}, "normals"),
    ({"normals": np.full((5, 3), np.nan)}, "normals"),
    ({"offset": -0.1}, "offset"),
    ({"offset": float("nan")}, "offset"),
    ({"step": 0.0}, "step"),
    ({"step": "0.1"}, "step"),
    ({"push": "sideways"}, "push"),
    ({"grid": np.zeros((3, 3, 3))}, "grid"),
])
def test_bad_input_names_the_argument(kwargs, name):
    args = {"grid": ball_grid((0.0, 0.0, 0.0)), "points": np.zeros((5, 3)),
            "light": [0.0, 0.0, 3.0]} | kwargs
    with pytest.raises(ValueError, match=rf"^{name}:"):
        transmittance(args.pop("grid"), args.pop("points"), args.pop("light"), **args)


@pytest.mark.parametrize("kwargs, name", [
    ({"sigma": np.zeros((4, 4))}, "sigma"),
    ({"sigma": np.zeros((4, 1, 4))}, "sigma"),
    ({"sigma": -np.ones((4, 4, 4))}, "sigma"),
    ({"sigma": np.full((4, 4, 4), np.inf)}, "sigma"),
    ({"lo": [0.0, 0.0]}, "lo"),
    ({"voxel": 0.0}, "voxel"),
    ({"voxel": True}, "voxel"),
    ({"log_interp": "yes"}, "log_interp"),
])
def test_bad_grid_names_the_field(kwargs, name):
    args = {"sigma": np.zeros((4, 4, 4)), "lo": np.zeros(3), "voxel": 0.1} | kwargs
    with pytest.raises(ValueError, match=rf"^{name}:"):
        DensityGrid(**args)


# -- a real RadianceField -------------------------------------------------------------------

def tiny_field() -> RadianceField:
    """A 16^3 field on [-1, 1]^3 whose raw density makes a soft ball (radius 0.45) with fog.

    log(sigma per voxel) = r + shift falls linearly from 3 inside to -12 over 3 voxels; the
    fog outside (-5) is below the renderer's occupancy threshold, so only near the ball is
    it marched.
    """
    cfg = NerfConfig(res=16, coarse_levels=0, upsample_at=())
    field = RadianceField(Box((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)), cfg)
    ax = [-1.0 + field.voxel * torch.arange(n, dtype=torch.float64) for n in field.shape]
    x, y, z = torch.meshgrid(*ax, indexing="ij")
    rr = torch.sqrt(x ** 2 + y ** 2 + (z - 0.1) ** 2)
    log_sigma = torch.clamp(3.0 - 5.0 * (rr - 0.45) / field.voxel, min=-5.0, max=3.0)
    with torch.no_grad():
        field.density.copy_((log_sigma - field.shift).reshape(-1, 1).float())
    return field


def field_reference(field: RadianceField, pts: np.ndarray, light: np.ndarray,
                    sub: int = 50) -> np.ndarray:
    """Transmittance from each point (no push) to the light through the density the field's
    renderer samples (fine cells occupied at the render threshold, raw density trilinear
    then activated), by a midpoint sum with ``sub`` steps a voxel."""
    occ, _ = field.occupancy(max(RENDER_OCC_THRESHOLD, field.config.occ_threshold),
                             RENDER_OCC_BLOCK)
    hi = torch.tensor([n - 1 for n in field.shape], dtype=torch.float64)
    out = []
    for p in torch.as_tensor(pts, dtype=torch.float64):
        o = (p - field.lo.double()) / field.voxel
        d = (torch.as_tensor(light, dtype=torch.float64) - field.lo.double()) / field.voxel - o
        length = float(d.norm())
        m = int(math.ceil(length * sub))
        u = o + ((torch.arange(m, dtype=torch.float64) + 0.5) / m)[:, None] * d
        u = u[((u >= 0) & (u <= hi)).all(1)]
        c = torch.minimum(u.floor().long(), torch.tensor(occ.shape) - 1)
        u = u[occ[c[:, 0], c[:, 1], c[:, 2]]]
        idx, w = field.corners(u)
        raw = (field.density.detach().double()[idx][..., 0] * w).sum(-1)
        sig = torch.exp(torch.clamp(raw + field.shift, max=MAX_LOG)) / field.voxel
        out.append(math.exp(-float(sig.sum()) * length / m * field.voxel))
    return np.array(out)


FIELD_LIGHT = np.array([0.2, -0.1, 2.5])
FIELD_PTS = np.array([[x, y, -0.85] for x in np.linspace(-0.95, 0.95, 11)
                      for y in (-0.3, 0.05, 0.4)], np.float32)


def test_density_grid_activates_the_raw_grid_like_the_field():
    field = tiny_field()
    grid = density_grid(field)
    raw = field.density.detach().double().reshape(field.shape).numpy()
    want = np.exp(np.minimum(raw + field.shift, MAX_LOG)) / field.voxel
    kept = grid.sigma > 0
    assert grid.sigma.shape == field.shape and grid.voxel == field.voxel
    assert np.allclose(grid.lo, -1.0) and grid.log_interp
    assert np.allclose(grid.sigma[kept], want[kept], rtol=1e-6)
    assert 0 < kept.mean() < 0.5  # the fog far from the ball is pruned, the ball is kept


def test_transmittance_matches_the_fields_own_density():
    field = tiny_field()
    with torch.no_grad():
        want = field_reference(field, FIELD_PTS, FIELD_LIGHT)
    assert want.min() < 1e-3 and want.max() > 0.98  # some rays blocked, some clear, some edge
    assert np.sum((want > 0.05) & (want < 0.95)) >= 3
    grid = density_grid(field)
    fine = transmittance(grid, FIELD_PTS, FIELD_LIGHT, offset=0.0, step=field.voxel / 20)
    assert np.max(np.abs(fine - want)) < 3e-3
    coarse = transmittance(grid, FIELD_PTS, FIELD_LIGHT, offset=0.0)  # default half-voxel step
    assert np.max(np.abs(coarse - want)) < 3e-2
    # twin: interpolating the activated values instead (a fatter ball) misses the tolerance
    lin = density_grid(field, log_interp=False)
    off = transmittance(lin, FIELD_PTS, FIELD_LIGHT, offset=0.0, step=field.voxel / 20)
    assert np.max(np.abs(off - want)) > 3e-2


# -- surface_front ----------------------------------------------------------------------------

def ramp_grid(slope: float = 2.0, log_interp: bool = True) -> DensityGrid:
    """log(sigma x voxel) = slope x (k - 10) on points k along z (a skin growing along +z),
    voxel 0.1, lo 0: the level L is crossed at k = 10 + L / slope."""
    voxel = 0.1
    k = np.arange(21, dtype=np.float64)
    sig = np.broadcast_to(np.exp(slope * (k - 10.0)) / voxel, (4, 4, 21))
    return DensityGrid(np.ascontiguousarray(sig, np.float32), np.zeros(3), voxel,
                       log_interp=log_interp)


def test_surface_front_finds_the_level_on_a_log_linear_skin():
    grid = ramp_grid()
    up = np.array([[0.0, 0.0, 1.0]] * 3)  # camera rays travelling +z, into the skin
    pts = np.array([[0.15, 0.15, 1.03], [0.15, 0.15, 1.08], [0.15, 0.15, 0.90]])
    got = surface_front(grid, pts, up * 3.0)  # directions need not be unit
    # front at k = 10 + FRONT_LOG_TAU / 2 (z 0.975 at -0.5); from 1.08 the window [0.98, 1.08]
    # starts above the level: its start; from 0.90 the density never reaches it: unmoved
    front = 0.1 * (10.0 + FRONT_LOG_TAU / 2.0)
    assert 0.93 < front < 0.98
    assert np.allclose(got[:, 2], [front, 0.98, 0.90], atol=2e-5)
    assert np.allclose(got[:, :2], 0.15)
    # twin: the front at another level is more than the tolerance away
    other = float(surface_front(grid, pts[:1], up[:1], level=FRONT_LOG_TAU - 0.4)[0, 2])
    assert abs(other - front) > 5e-3
    # with normals and a light, a point whose normal faces away from the light stays
    down, light = np.array([[0.0, 0.0, -1.0]] * 3), np.array([0.15, 0.15, 5.0])
    assert np.allclose(surface_front(grid, pts, up, normals=-down, light=light), got)
    assert np.array_equal(surface_front(grid, pts, up, normals=down, light=light),
                          pts.astype(np.float32))
    # a ray along -x moves back along +x (towards the camera); a zero direction leaves its
    # point
    side = surface_front(grid, [[0.2, 0.15, 1.03]], [[-1.0, 0.0, 0.0]])
    assert np.allclose(side, [[0.3, 0.15, 1.03]], atol=2e-5)  # above the level: the start
    across = surface_front(ramp_grid(), [[0.15, 0.15, 1.02]], [[0.0, 0.6, 0.8]])
    # along (0, 0.6, 0.8) the level is crossed 0.045 / 0.8 before the point (z 0.975)
    assert np.allclose(across, [[0.15, 0.15 - 0.6 * (1.02 - front) / 0.8, front]], atol=2e-5)
    assert np.array_equal(surface_front(grid, [[0.2, 0.1, 1.0]], [[0.0, 0.0, 0.0]]),
                          np.array([[0.2, 0.1, 1.0]], np.float32))


def test_surface_front_shapes_and_bad_input():
    grid = ramp_grid()
    pts = np.full((2, 5, 3), 0.15)
    pts[..., 2] = 1.03
    d = np.zeros_like(pts)
    d[..., 2] = 1.0
    assert surface_front(grid, pts, d).shape == (2, 5, 3)
    assert surface_front(grid, np.zeros((0, 3)), np.zeros((0, 3))).shape == (0, 3)
    # the activated values interpolated: the level's crossing between e^-2 (k 9) and 1 (k 10)
    lin = 0.9 + 0.1 * (math.exp(FRONT_LOG_TAU) - math.exp(-2)) / (1 - math.exp(-2))
    near = pts.copy()
    near[..., 2] = 1.01  # the window [0.91, 1.01] starts below that crossing
    assert np.allclose(surface_front(ramp_grid(log_interp=False), near, d)[..., 2], lin,
                       atol=2e-4)
    for kw, name in ((dict(dirs=d[:1]), "dirs"), (dict(level=float("nan")), "level"),
                     (dict(back=-1.0), "back"), (dict(normals=d), "normals, light"),
                     (dict(normals=d[:1], light=[0, 0, 5]), "normals"),
                     (dict(normals=d, light=[0, 0]), "light"),
                     (dict(offsets=np.zeros(10)), "offsets"),
                     (dict(offsets=np.zeros((2, 5)), level=float("nan")), "level")):
        args = {"dirs": d, **kw}
        with pytest.raises(ValueError, match=name):
            surface_front(grid, pts, **args)


def test_front_offsets_found_once_serve_every_light():
    """`front_offsets` is the light-free part of `surface_front`: handed back (one view, many
    lights), the same bits as computing it anew; wrong offsets move the points."""
    grid = ramp_grid()
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(0.1, 0.2, 50), rng.uniform(0.1, 0.2, 50),
                           rng.uniform(0.9, 1.1, 50)])
    d = rng.normal(size=(50, 3)) * [0.2, 0.2, 1.0] + [0.0, 0.0, 1.0]
    nrm = rng.normal(size=(50, 3))
    off = front_offsets(grid, pts, d)
    assert off.shape == (50,) and off.dtype == np.float64
    assert 0.0 <= off.min() and off.max() <= FRONT_BACK_VOXELS * grid.voxel + 1e-12
    assert off.max() > 0.0
    for light in ([0.15, 0.15, 5.0], [3.0, -2.0, 0.5]):
        assert np.array_equal(surface_front(grid, pts, d, normals=nrm, light=light, offsets=off),
                              surface_front(grid, pts, d, normals=nrm, light=light))
    assert np.array_equal(surface_front(grid, pts, d, offsets=off), surface_front(grid, pts, d))
    # twin: offsets of other points move these by other amounts
    assert not np.allclose(surface_front(grid, pts, d, offsets=off[::-1]),
                           surface_front(grid, pts, d))
