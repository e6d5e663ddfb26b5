"""The camera convention of DESIGN.md: pixel centres, OpenGL axes, supersampling, JSON."""

import json
import math

import numpy as np
import pytest

from core.cameras import (
    Camera,
    CameraError,
    box_downsample,
    camera_directions,
    frame_name,
    hemisphere_views,
    load_cameras,
    look_at,
    write_cameras,
)


def test_pixel_centre_directions_follow_the_contract():
    w, h, ax = 8, 6, 0.7494921684265137
    f = w / (2 * math.tan(ax / 2))
    d = camera_directions(w, h, ax)
    for i, j in [(0, 0), (7, 5), (3, 2)]:
        u, v = i + 0.5, j + 0.5
        ref = np.array([(u - w / 2) / f, -(v - h / 2) / f, -1.0])
        np.testing.assert_allclose(d[j, i], ref / np.linalg.norm(ref), atol=1e-15)
    # the left edge of the image plane is at half the horizontal field of view
    edge = np.array([-w / 2 / f, 0, -1])
    assert math.isclose(math.atan2(-edge[0], 1), ax / 2)


def test_odd_image_centre_looks_down_minus_z_and_top_row_looks_up():
    d = camera_directions(5, 5, 0.8)
    np.testing.assert_allclose(d[2, 2], [0, 0, -1], atol=1e-15)
    assert d[0, 2, 1] > 0 and d[4, 2, 1] < 0  # row 0 is the top: +y
    assert d[2, 0, 0] < 0 and d[2, 4, 0] > 0  # column 0 is the left: -x


def test_world_rays_use_camera_to_world():
    cam = Camera(look_at((4.0, 0.0, 0.0), (0.0, 0.0, 0.0)), w=3, h=3)
    o, d = cam.rays()
    assert o.shape == d.shape == (3, 3, 3)
    np.testing.assert_allclose(o[1, 1], [4, 0, 0])
    np.testing.assert_allclose(d[1, 1], [-1, 0, 0], atol=1e-12)
    assert d[0, 1, 2] > 0  # top row points up (+z world, the look_at up vector)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0)


def test_subsamples_are_pixel_centres_of_the_k_times_image():
    cam = Camera(look_at((2.0, 1.0, 3.0)), w=4, h=3)
    k = 3
    o, d = cam.rays(k)
    assert d.shape == (9, 12, 3)
    # sub-sample (a, b) of pixel (i, j) sits at (i + (a + 0.5)/k, j + (b + 0.5)/k)
    f = cam.focal
    i, j, a, b = 2, 1, 0, 2
    u, v = i + (a + 0.5) / k, j + (b + 0.5) / k
    dc = np.array([(u - 2) / f, -(v - 1.5) / f, -1.0])
    dw = cam.c2w[:3, :3] @ (dc / np.linalg.norm(dc))
    np.testing.assert_allclose(d[j * k + b, i * k + a], dw, atol=1e-12)
    np.testing.assert_allclose(cam.scaled(k).rays()[1], d)


def test_box_downsample_averages_blocks():
    x = np.arange(16, dtype=np.float32).reshape(4, 4)
    np.testing.assert_allclose(box_downsample(x, 2), [[2.5, 4.5], [10.5, 12.5]])
    rgb = np.ones((6, 6, 3), np.float32)
    assert box_downsample(rgb, 3).shape == (2, 2, 3)
    with pytest.raises(ValueError, match="not a multiple"):
        box_downsample(np.ones((5, 6)), 2)


def test_look_at_is_orthonormal_even_straight_down():
    for eye in [(3.0, 1.0, 2.0), (0.0, 0.0, 4.0)]:
        m = look_at(eye)
        np.testing.assert_allclose(m[:3, :3].T @ m[:3, :3], np.eye(3), atol=1e-12)
        fwd = -m[:3, 2]
        np.testing.assert_allclose(fwd, -np.asarray(eye) / np.linalg.norm(eye), atol=1e-12)


def test_hemisphere_views_are_deterministic_and_on_the_upper_hemisphere():
    a, b = hemisphere_views(20, seed=3), hemisphere_views(20, seed=3)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    for m in a:
        assert math.isclose(np.linalg.norm(m[:3, 3]), 4.03)
        assert m[2, 3] > 0
    assert not np.array_equal(a[0], hemisphere_views(20, seed=4)[0])


def test_transforms_round_trip(tmp_path):
    cams = [Camera(m, 16, 12, 0.7, f"r_{i}") for i, m in enumerate(hemisphere_views(3))]
    p = tmp_path / "transforms_test.json"
    write_cameras(p, cams, [f"./test/r_{i}" for i in range(3)])
    back = load_cameras(p)
    assert [c.name for c in back] == ["r_0", "r_1", "r_2"]
    assert (back[0].w, back[0].h, back[0].camera_angle_x) == (16, 12, 0.7)
    np.testing.assert_array_equal(back[2].c2w, cams[2].c2w)


def test_w_h_default_to_800_and_h_to_w(tmp_path):
    p = tmp_path / "t.json"
    frame = {"file_path": "./test/r_0", "transform_matrix": np.eye(4).tolist()}
    p.write_text(json.dumps({"camera_angle_x": 0.5, "frames": [frame]}))
    assert (load_cameras(p)[0].w, load_cameras(p)[0].h) == (800, 800)
    p.write_text(json.dumps({"camera_angle_x": 0.5, "w": 100, "frames": [frame]}))
    assert (load_cameras(p)[0].w, load_cameras(p)[0].h) == (100, 100)


def test_frame_name():
    assert frame_name("./test/r_0") == "r_0"
    assert frame_name("./train/r_12.png") == "r_12"


@pytest.mark.parametrize("data, match", [
    ("{", r"^cameras: malformed JSON"),
    ("[]", r"^cameras: expected a JSON object"),
    ('{"frames": []}', r"^camera_angle_x: missing"),
    ('{"camera_angle_x": 0.5, "frames": []}', r"^frames: expected a non-empty list"),
    ('{"camera_angle_x": 4.0, "frames": [{"file_path": "a", "transform_matrix": '
     '[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]}', r"^camera_angle_x: expected a number in"),
    ('{"camera_angle_x": 0.5, "w": -3, "frames": [{"file_path": "a", "transform_matrix": '
     '[[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]}', r"^w: expected a positive integer"),
    ('{"camera_angle_x": 0.5, "frames": [{"file_path": "a"}]}',
     r"^frames\[0\]: expected an object with file_path and transform_matrix"),
    ('{"camera_angle_x": 0.5, "frames": [{"file_path": "a", "transform_matrix": [[1,0],[0,1]]}]}',
     r"^frames\[0\]\.transform_matrix: expected a 4x4 matrix"),
    ('{"camera_angle_x": 0.5, "frames": [{"file_path": "a", "transform_matrix": '
     '[[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}]}', r"^frames\[0\]\.transform_matrix: rotation"),
])
def test_bad_cameras_refused_with_one_line(tmp_path, data, match):
    p = tmp_path / "t.json"
    p.write_text(data)
    with pytest.raises(CameraError, match=match) as e:
        load_cameras(p)
    assert "\n" not in str(e.value)


def test_missing_cameras_file(tmp_path):
    with pytest.raises(CameraError, match=r"^cameras: file not found"):
        load_cameras(tmp_path / "none.json")
