"""`nerf.carve`: what fewer than two training views sample is reset, what two sample is kept;
and rendering (`nerf.geometry_march`, `nerf.render.render_flat`) starts at the box
(`nerf.inference.RENDER_NEAR`), not at the training near, so content a new camera sees closer
than that near is rendered."""

from __future__ import annotations

import numpy as np
import torch

from core.cameras import Camera, look_at
from nerf.bounds import Box
from nerf.carve import carve_unseen, sampling_views
from nerf.config import NerfConfig
from nerf.field import RadianceField
from nerf.geometry_march import march_geometry
from nerf.render import render_flat

NEAR = 1.5


def _field(near: float = NEAR) -> RadianceField:
    box = Box((-2.0, -2.0, -2.0), (2.0, 2.0, 2.0), near)
    return RadianceField(box, NerfConfig(res=41, coarse_levels=0, upsample_at=()))


def _camera(eye, name: str) -> Camera:
    return Camera(look_at(np.asarray(eye, float), (0.0, 0.0, 0.0)), 16, 16, 0.8, name)


def _point_index(field: RadianceField, p) -> tuple[int, int, int]:
    u = (np.asarray(p, float) - field.lo.numpy()) / field.voxel
    return tuple(int(round(x)) for x in u)


def test_points_two_views_sample_are_kept_and_the_rest_reset():
    field = _field()
    a, b = _camera((0.0, -1.9, 0.0), "a"), _camera((-1.9, 0.0, 0.0), "b")
    views = sampling_views(field, [a, b])
    centre = _point_index(field, (0.0, 0.0, 0.0))      # 1.9 from both, in both frusta
    near_a = _point_index(field, (0.0, -1.0, 0.0))     # 0.9 from a: inside its near; b's
    behind = _point_index(field, (0.0, 1.9, -1.9))     # behind both cameras' view
    assert views[centre] == 2 and views[near_a] <= 1 and views[behind] == 0
    with torch.no_grad():
        field.density.fill_(20.0)
    n = carve_unseen(field, [a, b])
    raw = field.density.detach().reshape(field.shape)
    assert raw[centre] == 20.0                          # two views: kept as trained
    assert raw[near_a] == 0.0 and raw[behind] == 0.0    # fewer: back to the initial value
    assert n == int((views < 2).sum()) and 0 < n < raw.numel()
    # the broken twin: one camera alone supports nothing, so everything is reset
    lone = _field()
    with torch.no_grad():
        lone.density.fill_(20.0)
    assert carve_unseen(lone, [a]) == lone.density.numel()


def test_rendering_starts_at_the_box_not_at_the_training_near():
    field = _field()
    with torch.no_grad():  # an opaque slab 1.0 in front of a camera at y = -1.9
        raw = torch.full(field.shape, -30.0)
        j = _point_index(field, (0.0, -0.9, 0.0))[1]
        raw[:, j - 1:j + 2, :] = 30.0
        field.density.copy_(raw.reshape(-1, 1))
    field.update_occupancy()
    o = torch.tensor([[0.0, -1.9, 0.0]])
    d = torch.tensor([[0.0, 1.0, 0.0]])
    got = march_geometry(field, o, d, normals=False, labels=False)
    assert got["opacity"][0] > 0.99 and abs(got["depth"][0] - 1.0) < 2 * field.voxel
    flat = render_flat(field, o, d, normals=False, labels=False)
    assert float(flat["opacity"][0]) > 0.99
    assert abs(float(flat["depth"][0]) - 1.0) < 2 * field.voxel
