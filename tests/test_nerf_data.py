"""What training reads: the transforms and the RGBA PNGs, nothing else required. Broken
datasets and checkpoints are refused with one clear line (API and CLI, exit 2)."""

from __future__ import annotations

import json
import shutil

import imageio.v3 as iio
import numpy as np
import pytest
import torch
from toy_dataset import write_toy_dataset

from core.cli import run
from nerf.__main__ import PROG, main
from nerf.bounds import Box, camera_bounds
from nerf.checkpoint import CheckpointError, load_checkpoint
from nerf.data import DatasetError, load_dataset

HALF = 4.03 * 1.02  # toy cameras at radius 4.03 around the origin, margin 2%


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    return write_toy_dataset(tmp_path_factory.mktemp("toy") / "data", res=12, views=6)


def _copy(toy, tmp_path):
    dst = tmp_path / "data"
    shutil.copytree(toy, dst)
    return dst


def test_loads_rgba_alpha_labels_and_camera_bounds(toy):
    data = load_dataset(toy)
    assert set(data.splits) == {"train", "val", "test"}
    tr = data.splits["train"]
    assert tr.display.shape == tr.images.shape == (2, 12, 12, 3)
    assert tr.alpha.shape == (2, 12, 12) and tr.alpha.min() >= 0 and tr.alpha.max() == 1
    assert tr.labels.dtype == np.uint8 and set(np.unique(tr.labels)) <= {0, 1, 2}
    assert np.all(tr.alpha[tr.labels > 0] > 0)  # a hit pixel centre is (partly) covered
    assert tr.depths is None  # read only when depth supervision asks for it
    assert load_dataset(toy, depth=True).splits["train"].depths.shape == (2, 12, 12)
    # composited over black: straight colour x alpha, no brighter than 1
    raw = iio.imread(toy / "train" / "r_0.png") / 255.0
    assert np.allclose(tr.display[0], raw[..., :3] * raw[..., 3:], atol=1e-6)
    # bounds from the cameras: a cube around the point they look at (the origin)
    assert data.bounds_source == "cameras"
    assert np.allclose(data.bounds.lo, -HALF, atol=1e-6)
    assert np.allclose(data.bounds.hi, HALF, atol=1e-6)
    assert np.isclose(data.bounds.near, 0.5 * 4.03)
    for cam in tr.cameras:  # every camera inside the box, beyond ``near`` of the centre
        assert np.all(np.abs(cam.origin) < HALF)


def test_no_scene_file_and_no_exr_are_read(toy, tmp_path):
    d = _copy(toy, tmp_path)
    (d / "scene.toml").write_text("this is not a scene file [")
    for exr in d.rglob("*.exr"):
        exr.unlink()
    data = load_dataset(d)
    assert data.bounds == load_dataset(toy).bounds
    with pytest.raises(DatasetError, match=r"depth: missing r_0_depth\.exr .*depth_weight > 0"):
        load_dataset(d, depth=True)


def test_configured_box(toy):
    data = load_dataset(toy, box=(-4, -4, -0.5, 4, 4, 1.5))
    assert data.bounds_source == "config" and data.bounds.hi == (4.0, 4.0, 1.5)
    with pytest.raises(ValueError, match="config.box: expected 6 numbers"):
        load_dataset(toy, box=(0, 1))
    with pytest.raises(ValueError, match="bounds: expected finite lo < hi"):
        Box((0, 0, 0), (1, 1, 0))
    # the look-at point of cameras aimed elsewhere moves the cube with it
    from core.cameras import Camera, hemisphere_views

    cams = [Camera(m, 8, 8) for m in hemisphere_views(5, target=(1.0, 2.0, 0.5))]
    box = camera_bounds(cams, margin=0.0)
    assert np.allclose(np.add(box.lo, box.hi) / 2, (1.0, 2.0, 0.5), atol=1e-6)
    assert np.allclose(np.subtract(box.hi, box.lo) / 2, 4.03, atol=1e-6)


def test_png_without_alpha_is_refused(toy, tmp_path, capsys):
    d = _copy(toy, tmp_path)
    png = d / "val" / "r_1.png"
    iio.imwrite(png, iio.imread(png)[..., :3])
    with pytest.raises(DatasetError, match=r"image: .*r_1\.png has no alpha channel"):
        load_dataset(d)
    out = tmp_path / "m.pt"
    assert run(main, ["train", "--data", str(d), "--out", str(out)], PROG) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "has no alpha channel" in err and not out.exists()


def test_missing_image(toy, tmp_path):
    d = _copy(toy, tmp_path)
    (d / "train" / "r_1.png").unlink()
    with pytest.raises(DatasetError, match=r"image: missing r_1\.png in .*train"):
        load_dataset(d)


def test_malformed_json(toy, tmp_path):
    d = _copy(toy, tmp_path)
    (d / "transforms_val.json").write_text('{"camera_angle_x": 0.7, "frames": [')
    with pytest.raises(DatasetError, match=r"dataset: malformed JSON in .*transforms_val\.json"):
        load_dataset(d)
    (d / "transforms_val.json").write_text(json.dumps({"frames": []}))
    with pytest.raises(DatasetError, match=r"transforms_val\.json: camera_angle_x: missing"):
        load_dataset(d)


def test_wrong_image_and_label_size(toy, tmp_path):
    d = _copy(toy, tmp_path)
    iio.imwrite(d / "test" / "r_0.png", np.zeros((10, 12, 4), np.uint8))
    with pytest.raises(DatasetError, match=r"image: .*r_0\.png is 12x10; the transforms file "
                                           r"says 12x12"):
        load_dataset(d)
    d2 = _copy(toy, tmp_path / "b")
    iio.imwrite(d2 / "test" / "r_0_label.png", np.zeros((12, 12, 3), np.uint8))
    with pytest.raises(DatasetError, match=r"labels: .*r_0_label\.png .* expected an 8-bit "
                                           r"single-channel PNG"):
        load_dataset(d2)


def test_labels_are_optional(toy, tmp_path):
    d = _copy(toy, tmp_path)
    (d / "train" / "r_0_label.png").unlink()  # one frame without: the split has none
    data = load_dataset(d)
    assert data.splits["train"].labels is None and not data.has_labels
    assert data.splits["val"].labels is not None


def test_missing_train_split(tmp_path):
    with pytest.raises(DatasetError, match="dataset: missing transforms_train.json"):
        load_dataset(tmp_path)


def test_bad_checkpoints(tmp_path):
    p = tmp_path / "junk.pt"
    p.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match=r"checkpoint: cannot read .*junk\.pt"):
        load_checkpoint(p)
    torch.save({"format": "something-else"}, p)
    with pytest.raises(CheckpointError, match="is not a nerf-relight-grid checkpoint"):
        load_checkpoint(p)
    torch.save({"format": "nerf-relight-grid", "version": 99}, p)
    with pytest.raises(CheckpointError, match="has version 99; this code reads versions 1, 2, 3"):
        load_checkpoint(p)
    with pytest.raises(CheckpointError, match="checkpoint: file not found"):
        load_checkpoint(tmp_path / "absent.pt")


def test_cli_refuses_with_one_line_and_exit_2(toy, tmp_path, capsys):
    d = _copy(toy, tmp_path)
    (d / "val" / "r_0.png").unlink()
    out = tmp_path / "m.pt"
    assert run(main, ["train", "--data", str(d), "--out", str(out)], PROG) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"{PROG}: error: image: missing r_0.png")
    assert not out.exists()
    for args, field in ((["--steps", "0"], "--steps"), (["--depth-weight", "-1"],
                                                         "--depth-weight")):
        assert run(main, ["train", "--data", str(toy), "--out", str(out), *args], PROG) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and field in err and not out.exists()
    (tmp_path / "junk.pt").write_bytes(b"xx")
    code = run(main, ["render", "--ckpt", str(tmp_path / "junk.pt"), "--cameras",
                      str(toy / "transforms_test.json"), "--out", str(tmp_path / "r")], PROG)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "checkpoint: cannot read" in err
    assert not (tmp_path / "r").exists()
    with pytest.raises(SystemExit) as e:
        main(["train", "--data", str(d)])
    assert e.value.code == 2
