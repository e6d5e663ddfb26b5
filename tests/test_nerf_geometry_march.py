"""The fused geometry (and colour) march (nerf/geometry_march.py) against hand-worked fields
and the torch renderer. Each floor has a twin that shows it bites."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from core.cameras import Camera, look_at
from nerf.bounds import Box
from nerf.config import NerfConfig
from nerf.geometry_march import march_geometry
from nerf.normals import normals_at, onset_log_sigma
from nerf.render import (
    DEPTH_MIN_OPACITY,
    LABEL_MIN_OPACITY,
    MEDIAN_OPACITY,
    SURFACE_OPACITY,
    render_camera,
    render_camera_torch,
    render_flat,
)


def _field(res: int = 33, n_labels: int = 0):
    box = Box((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))
    from nerf.field import RadianceField

    return RadianceField(box, NerfConfig(res=res, coarse_levels=0, upsample_at=()),
                         n_labels=n_labels)


def _slab(alpha: float, ka: int, kb: int):
    """Raw density giving one-step opacity ``alpha`` on the points ka..kb along z, and
    nothing (raw -1e4: the ramp cells next to it contribute exp(-2500)) elsewhere."""
    field = _field()
    r = math.log(-math.log1p(-alpha) / field.config.step_ratio) - field.shift
    with torch.no_grad():
        raw = field.density.view(*field.shape)
        raw.fill_(-1e4)
        raw[:, :, ka:kb + 1] = r
    field.update_occupancy()
    return field


def _down_rays(n: int = 50, seed: int = 0):
    """Rays straight down (-z) from z = 3 over the middle of the box."""
    g = np.random.default_rng(seed)
    o = np.zeros((n, 3))
    o[:, :2] = g.uniform(-0.5, 0.5, (n, 2))
    o[:, 2] = 3.0
    d = np.tile([0.0, 0.0, -1.0], (n, 1))
    return o, d


def _slab_answer(field, alpha: float, ka: int, kb: int, oz: float = 3.0,
                 surface_opacity: float = SURFACE_OPACITY):
    """Expected depth, opacity, sample count and surface depth worked out by hand: the ray
    enters the box at z = 1 (t0 = oz - 1, near is 0), its samples sit at t0 + (i + 0.5) step;
    those in cells ka..kb-1 (2 per cell) have opacity alpha each, every other sample 0. The
    surface: in the first sample i whose end has opacity 1 - (1 - alpha)^(i + 1) >= the
    surface opacity q, at the fraction (ln(1 - q) / ln(1 - alpha) - i) of it."""
    v, step = field.voxel, field.step
    t0 = oz - 1.0
    ts = [t0 + (i + 0.5) * step for i in range(int(round(2.0 / step)))]
    ts = [t for t in ts if ka * v < (oz - t) + 1.0 < kb * v]  # z + 1 = voxel units * v
    w = [alpha * (1 - alpha) ** i for i in range(len(ts))]
    op = sum(w)
    k = math.log1p(-surface_opacity) / math.log1p(-alpha)  # samples to reach q, fractional
    i = math.ceil(k) - 1
    surface = ts[i] + (k - i - 0.5) * step
    return sum(wi * t for wi, t in zip(w, ts, strict=True)) / op, op, len(ts), surface


def test_slab_depth_and_opacity_are_the_hand_worked_series():
    alpha, ka, kb = 0.3, 12, 16
    field = _slab(alpha, ka, kb)
    o, d = _down_rays()
    out = march_geometry(field, o, d, surface_opacity=0.0)  # the expected distance
    depth, op, n, _ = _slab_answer(field, alpha, ka, kb)
    assert n == 8  # 4 cells, 2 samples each
    assert np.max(np.abs(out["opacity"] - op)) < 1e-5
    assert np.max(np.abs(out["depth"] - depth)) < 1e-5
    # the normal of the slab's top face, and the point where it was taken
    assert np.max(np.abs(out["normal"] - [0.0, 0.0, 1.0])) < 1e-5
    assert np.max(np.abs(out["point"] - (o + depth * d))) < 1e-5
    # twin: the slab one voxel lower gives a depth one voxel further, far outside 1e-5
    low = march_geometry(_slab(alpha, ka - 1, kb - 1), o, d, surface_opacity=0.0)
    assert np.min(np.abs(low["depth"] - depth)) > 0.5 * field.voxel
    assert abs(_slab_answer(field, alpha, ka - 1, kb - 1)[0] - low["depth"][0]) < 1e-5


@pytest.mark.parametrize("q", [SURFACE_OPACITY, MEDIAN_OPACITY, 0.9])
def test_slab_surface_is_where_the_opacity_reaches_the_surface_opacity(q):
    # the default depth: inside the first, second and sixth of the slab's samples, the
    # same in the kernel and the torch renderer
    alpha, ka, kb = 0.35, 12, 16
    field = _slab(alpha, ka, kb)
    o, d = _down_rays()
    expected, op, _, surface = _slab_answer(field, alpha, ka, kb, surface_opacity=q)
    out = march_geometry(field, o, d, surface_opacity=q)
    ref = render_flat(field, o, d, labels=False, surface_opacity=q)
    assert np.max(np.abs(out["depth"] - surface)) < 1e-5
    assert np.max(np.abs(ref["depth"].numpy() - surface)) < 1e-5
    assert np.max(np.abs(out["point"] - (o + surface * d))) < 1e-5
    # twin: the expected distance is elsewhere, a thousand times outside 1e-5
    assert abs(expected - surface) > 1e-2
    if q == SURFACE_OPACITY:
        assert np.all(march_geometry(field, o, d)["depth"] == out["depth"])
    # the median depth: the same at opacity 1/2, whatever the depth's own opacity
    median = _slab_answer(field, alpha, ka, kb, surface_opacity=MEDIAN_OPACITY)[3]
    assert np.max(np.abs(out["median_depth"] - median)) < 1e-5
    assert np.max(np.abs(ref["median_depth"].numpy() - median)) < 1e-5
    assert (q == MEDIAN_OPACITY) == bool(abs(median - surface) < 1e-9)


def test_a_ray_below_the_surface_opacity_keeps_its_expected_distance():
    alpha, ka, kb = 0.02, 12, 13   # 2 samples: opacity 0.0396, under 0.3
    field = _slab(alpha, ka, kb)
    o, d = _down_rays()
    expected, op, n, _ = _slab_answer(field, alpha, ka, kb, surface_opacity=0.01)
    assert n == 2 and DEPTH_MIN_OPACITY < op < SURFACE_OPACITY
    out = march_geometry(field, o, d)
    assert np.max(np.abs(out["depth"] - expected)) < 1e-5
    assert np.max(np.abs(out["median_depth"] - expected)) < 1e-5
    ref = render_flat(field, o, d, labels=False)
    assert np.max(np.abs(ref["depth"].numpy() - expected)) < 1e-5


@pytest.mark.parametrize("q", [-0.1, 1.0, float("nan"), True, "0.3"])
def test_surface_opacity_out_of_range_is_refused_naming_it(q):
    field = _slab(0.3, 12, 16)
    o, d = _down_rays(4)
    with pytest.raises(ValueError, match="surface_opacity"):
        march_geometry(field, o, d, surface_opacity=q)
    with pytest.raises(ValueError, match="surface_opacity"):
        render_flat(field, o, d, surface_opacity=q)


def test_opaque_slab_terminates_after_its_window_like_the_renderer():
    # the slab's 36 samples start at sample 24 of the ray; windows are 16 samples, so the
    # ray stops after sample 47 (T = 0.65^24 < 1e-3 there), having composited 24 samples
    alpha, ka, kb = 0.35, 2, 20
    field = _slab(alpha, ka, kb)
    o, d = _down_rays(8)
    out = march_geometry(field, o, d)
    assert _slab_answer(field, alpha, ka, kb)[2] == 36
    want = 1.0 - (1.0 - alpha) ** 24
    assert np.max(np.abs(out["opacity"] - want)) < 1e-6
    ref = render_flat(field, o, d, labels=False)
    assert np.max(np.abs(out["opacity"] - ref["opacity"].numpy())) < 1e-6
    assert np.max(np.abs(out["depth"] - ref["depth"].numpy())) < 1e-5
    # twin: without the stop all 36 samples would count, 3e-5 more opacity
    assert np.min(np.abs(out["opacity"] - (1.0 - (1.0 - alpha) ** 36))) > 1e-5


def _ball(centre=(0.0, 0.0, 0.0), radius=0.5, res=41, n_labels=0, seed=0):
    field = _field(res, n_labels)
    ax = [torch.arange(n, dtype=torch.float32) * field.voxel - 1.0 for n in field.shape]
    pts = torch.stack(torch.meshgrid(*ax, indexing="ij"), -1).reshape(-1, 3)
    sdf = (pts - torch.tensor(centre)).norm(dim=-1) - radius
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        field.density.copy_((-sdf / field.voxel * 4.0).clamp(-20, 20)[:, None] + 10.0)
        field.features.copy_(torch.randn(field.features.shape, generator=g))
        if field.label_head is not None:
            for p in field.label_head.parameters():
                p.copy_(torch.randn(p.shape, generator=g))
    field.update_occupancy()
    return field


def _onset_radius(field, radius: float) -> float:
    """Where the density of `_ball` and `_two_balls` (raw 10 + 4 per voxel inside the
    radius) reaches `nerf.normals.onset_log_sigma`: the surface a normal is read on."""
    return radius - (onset_log_sigma() - field.shift - 10.0) / 4.0 * field.voxel


def _camera(w: int = 24) -> Camera:
    return Camera(look_at([0.4, -2.6, 1.3], [0.0, 0.0, 0.0]), w, w, 0.6, "t")


def test_ball_normals_are_radial():
    """The normal is the ball's own at the point where the ray meets it (where its density
    starts: `nerf.normals.onset_distance`). Twins: the same grid read at the depth point,
    which lies a skin behind, is the normal of another point of the ball; and directions
    from a centre 0.15 away are not the normals."""
    field = _ball()
    o, d = _camera(32).rays(1)
    out = march_geometry(field, o, d)
    hit = out["opacity"] > 0.5
    assert hit.sum() > 200
    oh, dh = o[hit].astype(np.float64), d[hit].astype(np.float64)
    r = _onset_radius(field, 0.5)
    b = (oh * dh).sum(-1)
    t = -b - np.sqrt(b * b - (oh * oh).sum(-1) + r * r)  # every ray here meets the ball
    radial = (oh + t[:, None] * dh) / r

    def err(n):
        return np.degrees(np.arccos(np.clip((n * radial).sum(-1), -1, 1)))

    # measured: 0.58 mean, 1.21 max; at the depth point 4.35 and 11.1
    e = err(out["normal"][hit])
    assert e.mean() < 1.0 and e.max() < 3.0, (e.mean(), e.max())
    at_depth = err(normals_at(field, torch.as_tensor(out["point"][hit])).numpy())
    assert at_depth.mean() > 3.0, at_depth.mean()
    assert np.all(np.abs(np.linalg.norm(out["point"][hit], axis=-1) - 0.5) < 2 * field.voxel)
    off = out["point"][hit] - [0.15, 0.0, 0.0]
    off /= np.linalg.norm(off, axis=-1, keepdims=True)
    bad = np.degrees(np.arccos(np.clip((out["normal"][hit] * off).sum(-1), -1, 1)))
    assert bad.mean() > 5.0
    assert np.all(out["normal"][~(out["opacity"] > 0.01)] == 0.0)
    assert np.all(out["depth"][~(out["opacity"] > 0.01)] == 0.0)


def test_agrees_with_the_torch_renderer_on_a_labelled_field():
    field = _ball(centre=(0.1, -0.05, 0.0), radius=0.55, n_labels=4, seed=3)
    cam = _camera(40)
    ref = render_camera_torch(field, cam, 1)
    fast = render_camera(field, cam, 1, outputs=("depth", "opacity", "normal", "labels"))
    assert set(fast) == {"depth", "opacity", "normal", "labels"}
    fg = ref["opacity"] > 0.01
    assert fg.sum() > 300 and (ref["labels"] > 1).any() and (ref["labels"] == 1).any()
    assert np.max(np.abs(fast["opacity"] - ref["opacity"])) < 1e-4
    assert np.max(np.abs(fast["depth"] - ref["depth"])) < 1e-4
    med = render_camera(field, cam, 1, outputs="median_depth")["median_depth"]
    assert np.max(np.abs(med - ref["median_depth"])) < 1e-4
    assert np.max(np.abs(med - fast["depth"])) > 1e-3  # twin: the surface is in front of it
    cos = (fast["normal"][fg] * ref["normal"][fg]).sum(-1)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 0.1
    assert np.mean(fast["labels"] == ref["labels"]) > 0.999
    assert np.all(fast["labels"][ref["opacity"] < LABEL_MIN_OPACITY - 1e-3] == 0)
    # twin: the same field shifted by one voxel (x) is measured as different
    shifted = _ball(centre=(0.1 + field.voxel, -0.05, 0.0), radius=0.55, n_labels=4, seed=3)
    moved = render_camera(shifted, cam, 1, outputs=("depth", "opacity", "normal", "labels"))
    both = fg & (moved["opacity"] > 0.01)
    assert np.max(np.abs(moved["depth"][both] - ref["depth"][both])) > 1e-2
    assert np.max(np.abs(moved["opacity"] - ref["opacity"])) > 0.5


def _two_balls(res: int = 49):
    """Balls of radius 0.35 at x = -0.36 (object 1) and x = +0.36 (object 2), 0.02 apart,
    with a label head that reads the object from feature 0 (+1 left, -1 right)."""
    field = _field(res, n_labels=3)
    ax = [torch.arange(n, dtype=torch.float32) * field.voxel - 1.0 for n in field.shape]
    pts = torch.stack(torch.meshgrid(*ax, indexing="ij"), -1).reshape(-1, 3)
    sdf = torch.minimum((pts - torch.tensor([-0.36, 0.0, 0.0])).norm(dim=-1),
                        (pts - torch.tensor([0.36, 0.0, 0.0])).norm(dim=-1)) - 0.35
    with torch.no_grad():
        field.density.copy_((-sdf / field.voxel * 4.0).clamp(-20, 20)[:, None] + 10.0)
        field.features.zero_()
        field.features[:, 0] = torch.where(pts[:, 0] < 0, 1.0, -1.0)
        for p in field.label_head.parameters():
            p.zero_()
        first, _, second = field.label_head
        first.weight[0, 0], first.weight[1, 0] = 1.0, -1.0
        second.weight[0, 0], second.weight[1, 1] = 20.0, 20.0
    field.update_occupancy()
    return field


def test_labelled_normals_keep_each_object_apart():
    """Near where two objects meet, each ray's normal comes from its own object's opacity:
    radial to its own ball. The twin: ``smoothed`` at the labelled blur bleeds the other
    ball in (and the default ``smoothed`` blur is worse than ``labelled`` there too)."""
    field = _two_balls()
    cam = Camera(look_at([0.0, -2.6, 0.9], [0.0, 0.0, 0.0]), 48, 48, 0.5, "t")
    o, d = cam.rays(1)
    errs = {}
    for method, blur in (("labelled", None), ("smoothed", 3.0), ("smoothed", None)):
        out = march_geometry(field, o, d, normal_method=method, normal_blur=blur)
        hit = (out["opacity"] > 0.5) & (out["labels"] > 0)
        p = out["point"][hit]
        centre = np.where(out["labels"][hit, None] == 1, [-0.36, 0.0, 0.0], [0.36, 0.0, 0.0])
        # radial where the ray meets its ball (where its density starts)
        oc, dh = o[hit] - centre, d[hit]
        b = (oc * dh).sum(-1)
        disc = b * b - (oc * oc).sum(-1) + _onset_radius(field, 0.35) ** 2
        q = oc + (-b - np.sqrt(np.maximum(disc, 0.0)))[:, None] * dh
        radial = q / np.linalg.norm(q, axis=-1, keepdims=True)
        near = (np.abs(p[:, 0]) < 0.2) & (disc > 0)  # within 0.2 of the gap
        assert near.sum() > 50 and set(np.unique(out["labels"][hit])) == {1, 2}
        cos = np.clip((out["normal"][hit] * radial).sum(-1), -1, 1)
        errs[(method, blur)] = float(np.degrees(np.arccos(cos))[near].mean())
    # measured: labelled 0.22, smoothed at 3 voxels 14.5, smoothed at 1.5 3.7 degrees
    # (against the radial direction where each ray meets its ball; at the depth point,
    # before the onset, 0.14, 10.7 and 1.84 against the radial direction there)
    assert errs[("labelled", None)] < 0.5, errs
    assert errs[("smoothed", 3.0)] > 5.0, errs
    assert errs[("smoothed", None)] > 1.0, errs
    # the torch path gives the same labelled normals
    ref = render_camera_torch(field, cam, 1)
    fast = render_camera(field, cam, 1)
    fg = ref["opacity"] > 0.01
    cos = np.clip((fast["normal"][fg] * ref["normal"][fg]).sum(-1), -1, 1)
    assert np.degrees(np.arccos(cos)).max() < 0.1


def _paint(field, seed: int, bias=(21.0, 0.0, -3.0)):
    """Colour head weights ~ N(0, 0.25) and output bias ``bias``: channel 0 reaches the
    linear branch of softplus (pre-activation > 20), channel 2 its exponential tail."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in field.head.parameters():
            p.copy_(torch.randn(p.shape, generator=g) * 0.5)
        field.head[2].bias += torch.tensor(bias)
    return field


def _rgb_err(a, b):
    """max |a - b| / max(1, |b|): absolute for values ~1, relative for the bright ones."""
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))))


@pytest.mark.parametrize("n_labels, painted", [(0, False), (4, True)])
def test_rgb_agrees_with_the_torch_renderer(n_labels, painted):
    # measured: max |d rgb| 1.8e-6 (default head, values <= 0.82), 1.2e-5 relative
    # (painted head, values up to 20.6) -- float64 against float32
    field = _ball(centre=(0.1, -0.05, 0.0), radius=0.55, n_labels=n_labels, seed=3)
    if painted:
        _paint(field, 5)
    cam = _camera(40)
    ref = render_camera_torch(field, cam, 1)
    fast = render_camera(field, cam, 1)  # every map from one march of the kernel
    assert list(fast) == list(ref)
    assert ("labels" in fast) == (n_labels > 0)
    fg = ref["opacity"] > 0.5
    assert fg.sum() > 300 and np.all(ref["rgb"][fg].max(-1) > 0.05)
    assert np.all(fast["rgb"][ref["opacity"] == 0] == 0)
    assert _rgb_err(fast["rgb"], ref["rgb"]) < 1e-4
    assert np.max(np.abs(fast["opacity"] - ref["opacity"])) < 1e-4
    if n_labels:
        assert np.mean(fast["labels"] == ref["labels"]) > 0.999
    # the same colour straight from march_geometry, and through render_flat
    o, d = cam.rays(1)
    got = march_geometry(field, o, d, normals=False, labels=False, rgb=True)
    assert np.array_equal(got["rgb"], fast["rgb"])
    flat = render_flat(field, o.reshape(-1, 3), d.reshape(-1, 3), normals=False)
    assert _rgb_err(got["rgb"].reshape(-1, 3), flat["rgb"].numpy()) < 1e-4
    assert np.array_equal(render_camera(field, cam, 1, outputs="rgb")["rgb"], fast["rgb"])


@pytest.mark.parametrize("layer, column", [(0, 1), (0, -2), (2, None)])
def test_rgb_comparison_bites_on_a_perturbed_colour_head(layer, column):
    """Twin: a colour head off by 0.1 in one feature column (layer 0, column 1), one view-
    direction column (layer 0, column -2: an SH degree-3 term) or the output bias fails the
    1e-4 of the agreement test by far (measured: 8.3e-6 unperturbed; 0.11, 0.094, 0.064)."""
    field = _paint(_ball(centre=(0.1, -0.05, 0.0), radius=0.55, seed=3), 5, (0.0, 0.0, 0.0))
    cam = _camera(32)
    ref = render_camera_torch(field, cam, 1)["rgb"]
    assert _rgb_err(render_camera(field, cam, 1, outputs="rgb")["rgb"], ref) < 1e-4
    with torch.no_grad():
        lin = field.head[layer]
        if column is None:
            lin.bias += 0.1
        else:
            lin.weight[:, column] += 0.1
    assert _rgb_err(render_camera(field, cam, 1, outputs="rgb")["rgb"], ref) > 1e-3


def test_other_normal_methods_stay_on_the_torch_path():
    field = _ball(res=25)
    cam = _camera(12)
    for method in ("samples", "depth"):
        got = render_camera(field, cam, 1, normal_method=method)
        want = render_camera_torch(field, cam, 1, normal_method=method)
        assert list(got) == list(want)
        for key in got:
            assert np.array_equal(got[key], want[key]), (method, key)
    # twin: the kernel's maps are not bit-equal to the torch path's
    fast = render_camera(field, cam, 1)
    ref = render_camera_torch(field, cam, 1)
    assert not all(np.array_equal(fast[key], ref[key]) for key in fast)


def test_shapes_and_requested_outputs():
    field = _ball()
    cam = _camera(10)
    o, d = cam.rays(2)
    out = march_geometry(field, o, d)
    assert out["depth"].shape == out["opacity"].shape == (20, 20)
    assert out["normal"].shape == out["point"].shape == (20, 20, 3)
    assert "labels" not in out and out["depth"].dtype == np.float32
    maps = render_camera(field, cam, 2, outputs=["depth"])
    assert list(maps) == ["depth"] and np.array_equal(maps["depth"], out["depth"])
    assert set(render_camera(field, cam, 1, outputs=("rgb", "depth"))) == {"rgb", "depth"}
    rgb = march_geometry(field, o, d, rgb=True)["rgb"]
    assert rgb.shape == (20, 20, 3) and rgb.dtype == np.float32
    assert "rgb" not in out
    assert "normal" not in march_geometry(field, o, d, normals=False)
    empty = march_geometry(field, np.zeros((0, 3)), np.zeros((0, 3)), rgb=True)
    assert empty["depth"].shape == (0,) and empty["rgb"].shape == (0, 3)
    lab = _ball(n_labels=3)
    got = march_geometry(lab, o, d)
    assert got["labels"].shape == (20, 20) and got["labels"].dtype == np.uint8
    assert "labels" not in march_geometry(lab, o, d, labels=False)


@pytest.mark.parametrize("kwargs, field_name", [
    ({"rays_o": np.zeros((4, 2))}, "rays_o"),
    ({"rays_d": np.zeros((5, 3))}, "rays_d"),
    ({"rays_o": np.full((4, 3), np.nan)}, "rays_o"),
    ({"rays_d": np.array([["a", "b", "c"]] * 4)}, "rays_d"),
    ({"normal_blur": -1.0}, "normal_blur"),
    ({"normal_method": "samples"}, "normal_method"),
    ({"field": "nerf.pt"}, "field"),
])
def test_bad_input_names_the_field(kwargs, field_name):
    args = {"field": _ball(res=17), "rays_o": np.zeros((4, 3)),
            "rays_d": np.tile([0.0, 0.0, 1.0], (4, 1))}
    opts = {"normal_blur": kwargs.pop("normal_blur", 1.5),
            "normal_method": kwargs.pop("normal_method", "labelled")}
    args.update(kwargs)
    with pytest.raises(ValueError, match=f"^{field_name}:"):
        march_geometry(args["field"], args["rays_o"], args["rays_d"], **opts)


def test_render_camera_rejects_unknown_outputs():
    with pytest.raises(ValueError, match="^outputs:"):
        render_camera(_ball(res=17), _camera(4), 1, outputs=("depth", "albedo"))
    with pytest.raises(ValueError, match="^outputs:"):
        render_camera(_ball(res=17), _camera(4), 1, outputs=())
