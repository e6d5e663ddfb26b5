"""The training sampler that stops each ray behind its first surface (`nerf.train_march`):
the same samples as `nerf.sampler.march` cut in torch at the same transmittance, and the
cut drops what lies behind an opaque wall and nothing in front of it."""

from __future__ import annotations

import pytest
import torch
from toy_field import wall_field as _field
from toy_field import wall_rays as _rays

from nerf.render import render_rays
from nerf.sampler import march
from nerf.train_march import march_visible
from nerf.volrend import render_weights

T_STOP = 1e-4


def _torch_cut(field, o, d, off):
    s = march(field, o, d, offset=off)
    with torch.no_grad():
        cidx, cw = field.corners(s.u)
        sig, _ = field.sigma(cidx, cw, tv=False)
        _, trans = render_weights(sig * s.delta, s.ray_idx, o.shape[0])
    keep = trans > T_STOP
    return s, keep


@pytest.mark.parametrize("seed", [0, 1])
def test_the_same_samples_as_the_torch_march_cut_at_the_same_transmittance(seed):
    field = _field(seed)
    o, d, off = _rays(300, seed)
    full, keep = _torch_cut(field, o, d, off)
    v = march_visible(field, o, d, offset=off, t_stop=T_STOP)
    assert 0 < v.t.numel() < full.t.numel()
    assert torch.equal(v.ray_idx, full.ray_idx[keep])
    assert torch.allclose(v.t, full.t[keep], atol=1e-5)
    assert torch.allclose(v.u, full.u[keep], atol=1e-4)
    assert v.delta == full.delta and v.n_seg_max == full.n_seg_max
    mid = march_visible(field, o, d, offset=None, t_stop=T_STOP)  # midpoints, as march
    ref, k2 = _torch_cut(field, o, d, None)
    assert torch.equal(mid.ray_idx, ref.ray_idx[k2])


def test_the_cut_drops_what_is_behind_the_wall_and_keeps_what_is_in_front():
    field = _field()
    o, d, off = _rays(200)
    full = march(field, o, d, offset=off)
    v = march_visible(field, o, d, offset=off, t_stop=T_STOP)
    wall_x = (0.3 - field.box.lo[0]) / field.voxel  # voxel x of the wall's far side
    assert bool((full.u[:, 0] > wall_x + 1).any())  # the twin: march samples behind it
    assert not bool((v.u[:, 0] > wall_x + 1).any())
    front = full.u[:, 0] < (0.2 - field.box.lo[0]) / field.voxel - 1  # before the wall
    # every sample before the wall whose ray still sees through is kept
    _, keep = _torch_cut(field, o, d, off)
    assert int((front & keep).sum()) == int(((v.u[:, 0] < (0.2 - field.box.lo[0])
                                              / field.voxel - 1)).sum())


def test_render_rays_outputs_move_by_less_than_the_cut():
    field = _field()
    o, d, off = _rays(256)
    with torch.no_grad():
        a = render_rays(field, o, d, offset=off, labels=True, distortion_loss=True)
        b = render_rays(field, o, d, offset=off, labels=True, distortion_loss=True,
                        t_stop=T_STOP)
    assert b["n_samples"] < a["n_samples"]
    for k in ("rgb", "opacity", "label_probs"):
        assert torch.allclose(a[k], b[k], atol=1e-3), k
    fg = a["opacity"] > 0.5
    assert torch.allclose(a["depth"][fg], b["depth"][fg], atol=1e-3)


def test_march_visible_rejects_a_bad_t_stop():
    field = _field()
    o, d, off = _rays(4)
    for bad in (0, 1, -1e-4, float("nan")):
        with pytest.raises(ValueError, match="t_stop"):
            march_visible(field, o, d, offset=off, t_stop=bad)


def test_render_rays_without_the_tv_terms_renders_the_same_bits():
    """Training asks for a total variation only when its loss weighs it: the rest is the
    same to the bit, and the terms asked for are the ones computed."""
    field = _field()
    o, d, off = _rays(256)
    with torch.no_grad():
        a = render_rays(field, o, d, offset=off, labels=True)
        b = render_rays(field, o, d, offset=off, labels=True, tv=(False, False))
        c = render_rays(field, o, d, offset=off, labels=True, tv=(True, False))
    for k in ("rgb", "opacity", "depth", "label_probs", "alpha_sum"):
        assert torch.equal(a[k], b[k]), k
    assert float(a["tv_density"]) > 0 and float(a["tv_features"]) > 0
    assert float(b["tv_density"]) == 0 and float(b["tv_features"]) == 0
    assert torch.equal(c["tv_density"], a["tv_density"]) and float(c["tv_features"]) == 0
