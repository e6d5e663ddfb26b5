"""One origin for every ray (a pinhole camera's, given as (3,)) relights to the same bits as
the grid of its copies, in the one-sphere kernels, the any-scene kernel and a flat batch."""

from __future__ import annotations

import numpy as np
import pytest

import relight
from core.cameras import Camera, look_at
from core.scene import load_scene


@pytest.mark.parametrize("scene_file,method,k", [
    ("scenes/default.toml", "exact", 1), ("scenes/default.toml", "exact", 2),
    ("scenes/default.toml", "approx", 2), ("scenes/default.toml", "stylized", 1),
    ("scenes/two_spheres.toml", "exact", 2)])
def test_one_origin_is_the_grid_of_its_copies(scene_file, method, k):
    scene = load_scene(scene_file)
    cam = Camera(look_at((3.0, -2.0, 2.2)), 20, 16)
    o, d = cam.rays(k)
    want = relight.relight(scene, o, d, method=method, supersample=k)
    got = relight.relight(scene, cam.origin, d, method=method, supersample=k)
    for c in want:
        assert np.array_equal(got[c], want[c]), c
    # the twin: another origin is seen (the comparison is not vacuous)
    moved = relight.relight(scene, cam.origin + 0.05, d, method=method, supersample=k)
    assert not np.array_equal(moved["composite"], want["composite"])


def test_a_flat_batch_with_one_origin():
    scene = load_scene("scenes/default.toml")
    cam = Camera(look_at((3.0, -2.0, 2.2)), 12, 10)
    o, d = cam.rays(1)
    depth = np.full(d.shape[:2], 3.5)
    flat = d.reshape(-1, 3)
    want = relight.relight(scene, o.reshape(-1, 3), flat, depth=depth.ravel())
    got = relight.relight(scene, cam.origin, flat, depth=depth.ravel())
    assert got["composite"].shape == (120, 3)
    for c in want:
        assert np.array_equal(got[c], want[c]), c


def test_origins_along_another_axis_are_not_taken_for_one_point():
    """(3, 1) origins broadcast over (3, 3) rays give each ray its own row's origin (x, x, x),
    not the one point (x0, x1, x2)."""
    scene = load_scene("scenes/default.toml")
    d = np.array([[0.0, 0.3, -1.0], [0.1, 0.0, -1.0], [-0.1, 0.2, -1.0]])
    o = np.array([[0.2], [0.3], [3.0]])
    want = relight.relight(scene, np.broadcast_to(o, d.shape).copy(), d)
    got = relight.relight(scene, o, d)
    for c in want:
        assert np.array_equal(got[c], want[c]), c
