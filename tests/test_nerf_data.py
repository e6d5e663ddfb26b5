"""Broken datasets and checkpoints are refused with one clear line (API and CLI, exit 2)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from test_nerf_toyscene import write_toy_dataset

from core.cli import run
from core.imageio import write_exr
from core.scene import Scene
from nerf.__main__ import PROG, main
from nerf.bounds import Box, camera_bounds, scene_bounds
from nerf.checkpoint import CheckpointError, load_checkpoint
from nerf.data import DatasetError, load_dataset


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    return write_toy_dataset(tmp_path_factory.mktemp("toy") / "data", res=12, views=6)


def _copy(toy, tmp_path):
    import shutil

    dst = tmp_path / "data"
    shutil.copytree(toy, dst)
    return dst


def test_loads_splits_masks_and_bounds(toy):
    data = load_dataset(toy)
    assert set(data.splits) == {"train", "val", "test"}
    tr = data.splits["train"]
    assert tr.images.shape == (2, 12, 12, 3) and tr.masks.shape == (2, 12, 12)
    assert tr.depths.shape == (2, 12, 12) and np.array_equal(tr.masks, tr.depths > 0)
    assert np.all(tr.depths[tr.masks] > 0)
    # scene.toml: the square plane of half side 4 grown by 2% of 4, z from -0.08 to 1.08
    assert data.bounds_source == "scene.toml"
    assert np.allclose(data.bounds.lo, (-4.08, -4.08, -0.08))
    assert np.allclose(data.bounds.hi, (4.08, 4.08, 1.08))


def test_bounds_from_cameras_contain_the_look_at_point(toy):
    data = load_dataset(toy)
    box = camera_bounds(data.splits["train"].cameras + data.splits["val"].cameras)
    # cameras at radius 4.03 look at the origin: centre ~0, half side 4.03 tan(0.375) sqrt 2
    half = 4.03 * np.tan(0.5 * 0.7494921684265137) * np.sqrt(2)
    assert np.allclose(np.add(box.lo, box.hi) / 2, 0, atol=1e-6)
    assert np.allclose(np.subtract(box.hi, box.lo) / 2, half, rtol=1e-6)
    with pytest.raises(ValueError, match="bounds: expected finite lo < hi"):
        Box((0, 0, 0), (1, 1, 0))
    assert np.isclose(scene_bounds(Scene()).hi[2], 1.08)


def test_missing_image(toy, tmp_path):
    d = _copy(toy, tmp_path)
    (d / "train" / "r_1.exr").unlink()
    (d / "train" / "r_1.png").unlink()
    with pytest.raises(DatasetError, match=r"image: missing r_1\.exr or r_1\.png in .*train"):
        load_dataset(d)


def test_malformed_json(toy, tmp_path):
    d = _copy(toy, tmp_path)
    (d / "transforms_val.json").write_text('{"camera_angle_x": 0.7, "frames": [')
    with pytest.raises(DatasetError, match=r"dataset: malformed JSON in .*transforms_val\.json"):
        load_dataset(d)
    (d / "transforms_val.json").write_text(json.dumps({"frames": []}))
    with pytest.raises(DatasetError, match=r"transforms_val\.json: camera_angle_x: missing"):
        load_dataset(d)


def test_wrong_image_size(toy, tmp_path):
    d = _copy(toy, tmp_path)
    write_exr(d / "test" / "r_0.exr", np.zeros((10, 12, 3), np.float32))
    with pytest.raises(DatasetError, match=r"image: .*r_0 is 12x10; the transforms file says "
                                           r"12x12"):
        load_dataset(d)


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
    with pytest.raises(CheckpointError, match="has version 99; this code reads versions 1, 2"):
        load_checkpoint(p)
    with pytest.raises(CheckpointError, match="checkpoint: file not found"):
        load_checkpoint(tmp_path / "absent.pt")


def test_cli_refuses_with_one_line_and_exit_2(toy, tmp_path, capsys):
    d = _copy(toy, tmp_path)
    (d / "val" / "r_0.exr").unlink()
    (d / "val" / "r_0.png").unlink()
    out = tmp_path / "m.pt"
    assert run(main, ["train", "--data", str(d), "--out", str(out)], PROG) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"{PROG}: error: image: missing r_0.exr")
    assert not out.exists()
    (tmp_path / "junk.pt").write_bytes(b"xx")
    code = run(main, ["render", "--ckpt", str(tmp_path / "junk.pt"), "--cameras",
                      str(toy / "transforms_test.json"), "--out", str(tmp_path / "r")], PROG)
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "checkpoint: cannot read" in err
    assert not (tmp_path / "r").exists()
    with pytest.raises(SystemExit) as e:
        main(["train", "--data", str(d)])
    assert e.value.code == 2
