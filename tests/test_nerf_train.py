"""Training end to end on the toy dataset: PSNR rises, checkpoints round-trip, the same seed
gives the same model, the CLI writes the contract's files."""

from __future__ import annotations

import numpy as np
import pytest
from test_nerf_toyscene import write_toy_dataset

import nerf
from core.cameras import load_cameras
from core.cli import run
from core.imageio import read_exr
from nerf.__main__ import PROG, main

# A small model for a few seconds of training (the defaults are sized for minutes).
SMALL = {"res": 33, "features": 8, "coarse_levels": 1, "upsample_at": [0.3], "steps": 300,
         "alpha_init": 1e-4, "eval_points": 3, "eval_views": 2}


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("nerf")
    data = write_toy_dataset(root / "data", res=24, views=16)
    stats = nerf.train(data, root / "m.pt", budget_s=None, seed=0, config=SMALL,
                       progress=False)
    return root, data, stats


@pytest.mark.slow
def test_short_training_raises_psnr(trained):
    _, _, stats = trained
    curve = stats["curve"]
    assert stats["steps"] == 300 and len(curve) == 3
    # The first point (100 steps) is a blurry grid; 200 more steps must add >= 2 dB and
    # reach 21 dB on held-out views (an untrained field renders black: ~9 dB here; this run
    # measured 19.7 -> 22.7 dB on the project machine).
    assert curve[-1]["psnr"] >= curve[0]["psnr"] + 2.0, curve
    assert curve[-1]["psnr"] >= 21.0, curve
    assert [c["seconds"] for c in curve] == sorted(c["seconds"] for c in curve)


@pytest.mark.slow
def test_checkpoint_round_trip_renders_identically(trained):
    root, data, _ = trained
    cam = load_cameras(data / "transforms_test.json")[0]
    field = nerf.load_checkpoint(root / "m.pt")
    a = nerf.render_camera(field, cam)
    b = nerf.render_camera(nerf.load_checkpoint(root / "m.pt"), cam)
    for key in ("rgb", "depth", "opacity", "normal"):
        assert a[key].dtype == np.float32
        assert np.array_equal(a[key], b[key]), key
    assert a["rgb"].shape == (24, 24, 3) and a["depth"].shape == (24, 24)
    assert field.curve and field.stats["res"] == 33
    # k = 2: the sub-sample maps, i.e. the camera rendered at twice the resolution
    k2 = nerf.render_camera(field, cam, k=2)
    assert k2["rgb"].shape == (48, 48, 3)
    assert np.array_equal(k2["depth"], nerf.render_camera(field, cam.scaled(2))["depth"])


@pytest.mark.slow
def test_same_seed_same_model(tmp_path):
    data = write_toy_dataset(tmp_path / "data", res=12, views=6)
    cfg = SMALL | {"steps": 12, "eval_points": 1}
    s1 = nerf.train(data, tmp_path / "a.pt", budget_s=None, seed=3, config=cfg, progress=False)
    s2 = nerf.train(data, tmp_path / "b.pt", budget_s=None, seed=3, config=cfg, progress=False)
    assert s1["psnr"] == s2["psnr"]
    cam = load_cameras(data / "transforms_val.json")[0]
    a = nerf.render_camera(nerf.load_checkpoint(tmp_path / "a.pt"), cam)
    b = nerf.render_camera(nerf.load_checkpoint(tmp_path / "b.pt"), cam)
    assert np.array_equal(a["rgb"], b["rgb"])


@pytest.mark.slow
def test_cli_render_writes_the_contract_files(trained, tmp_path):
    root, data, _ = trained
    out = tmp_path / "render"
    code = run(main, ["render", "--ckpt", str(root / "m.pt"), "--cameras",
                      str(data / "transforms_test.json"), "--out", str(out)], PROG)
    assert code == 0
    for frame in ("r_0", "r_1"):
        for name in ("rgb.exr", "depth.exr", "opacity.exr", "normal.exr", "rgb.png"):
            assert (out / frame / name).is_file()
    rgb = read_exr(out / "r_0" / "rgb.exr")
    assert rgb.shape == (24, 24, 3) and rgb.dtype == np.float32
    assert not list(tmp_path.glob(".render.*"))  # no staging folder left behind


def test_train_rejects_a_bad_budget(tmp_path):
    with pytest.raises(ValueError, match="budget_s: expected a finite number of seconds > 0"):
        nerf.train(tmp_path, tmp_path / "m.pt", budget_s=-1.0)
