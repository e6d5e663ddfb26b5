"""The view-dependence penalty (`view_weight`): zero for a colour head that ignores the view
direction, positive for one that does not, and composited per ray by `render_rays`."""

from __future__ import annotations

import pytest
import torch

from nerf.bounds import Box
from nerf.config import ConfigError, NerfConfig
from nerf.field import RadianceField
from nerf.render import render_rays


def _field() -> RadianceField:
    box = Box((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0), near=0.5)
    field = RadianceField(box, NerfConfig(res=17, coarse_levels=0, upsample_at=()))
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        field.density.view(*field.shape).fill_(30.0)
        field.features.normal_(generator=g)
        for p in field.head.parameters():
            p.normal_(generator=g)
    field.update_occupancy()
    return field


def _rays(n: int = 64):
    g = torch.Generator().manual_seed(1)
    o = torch.tensor([0.0, 0.0, 3.0]) + torch.randn(n, 3, generator=g) * 0.1
    d = torch.tensor([0.0, 0.0, -1.0]) + torch.randn(n, 3, generator=g) * 0.1
    return o, d / d.norm(dim=-1, keepdim=True)


def test_the_residual_is_zero_for_a_head_blind_to_the_view_and_positive_otherwise():
    field = _field()
    o, d = _rays()
    with torch.no_grad():
        seeing = render_rays(field, o, d, view_residual=True)["view_residual"]
        n_feat = field.config.features
        field.head[0].weight[:, n_feat + 1:] = 0.0  # the SH terms above degree 0 cut off
        blind = render_rays(field, o, d, view_residual=True)["view_residual"]
    assert seeing.shape == (o.shape[0],)
    assert float(seeing.min()) > 0
    assert float(blind.abs().max()) < 1e-6


def test_the_residual_is_composited_by_the_weights():
    field = _field()
    o, d = _rays()
    with torch.no_grad():
        full = render_rays(field, o, d, view_residual=True)
        field.density.view(*field.shape).fill_(-30.0)  # empty: nothing to composite
        field.update_occupancy()
        empty = render_rays(field, o, d, view_residual=True)
    assert float(full["opacity"].min()) > 0.99
    assert float(empty["view_residual"].abs().max()) < 1e-6


def test_bad_prior_weights_are_refused_naming_the_field():
    for key, bad in (("view_weight", -0.1), ("train_t_stop", 1.0), ("train_t_stop", -1e-4),
                     ("tv_density", float("nan"))):
        with pytest.raises(ConfigError, match=rf"config\.{key}"):
            NerfConfig.from_dict({key: bad})


def test_the_priors_are_the_default_and_the_files_name_both_recipes():
    from pathlib import Path

    from core.tomlfile import read_toml
    from nerf.config import PLAIN, PRIORS

    root = Path(__file__).resolve().parent.parent / "nerf"
    assert read_toml(root / "priors.toml", what="config", error=ValueError) == PRIORS
    assert read_toml(root / "plain.toml", what="config", error=ValueError) == PLAIN
    default = NerfConfig()
    assert all(getattr(default, k) == v for k, v in PRIORS.items())  # on by default
    off = NerfConfig.from_dict(PLAIN)
    assert all(getattr(off, k) == 0 for k in PLAIN) and set(PLAIN) == set(PRIORS)
