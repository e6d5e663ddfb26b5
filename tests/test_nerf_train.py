"""Training end to end on the toy dataset: PSNR rises, checkpoints round-trip, the same seed
gives the same model, the inputs used are recorded, labels are learned, the CLI writes the
contract's files."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from toy_dataset import write_toy_dataset

import nerf
from core.cameras import load_cameras
from core.cli import run
from core.imageio import read_exr
from nerf.__main__ import PROG, main

# A small model for a few seconds of training (the defaults are sized for minutes).
SMALL = {"res": 33, "features": 8, "coarse_levels": 1, "upsample_at": [0.3], "steps": 300,
         "alpha_init": 1e-4, "eval_points": 3, "eval_views": 2}
LABEL_FLOOR = 0.85  # held-out label accuracy of the short run (measured 0.95 and more)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("nerf")
    data = write_toy_dataset(root / "data", res=24, views=16)
    stats = nerf.train(data, root / "m.pt", budget_s=None, seed=0, config=SMALL,
                       progress=False)
    return root, data, stats


def _label_accuracy(field, data, swap: bool = False) -> float:
    import imageio.v3 as iio

    ok = n = 0
    for cam in load_cameras(data / "transforms_test.json"):
        got = nerf.render_camera(field, cam)["labels"]
        if swap:  # sphere and plane exchanged
            got = np.where(got == 1, 2, np.where(got == 2, 1, got))
        truth = iio.imread(data / "test" / f"{cam.name}_label.png")
        ok += int(np.sum(got == truth))
        n += truth.size
    return ok / n


@pytest.mark.slow
def test_short_training_raises_psnr(trained):
    _, _, stats = trained
    curve = stats["curve"]
    assert stats["steps"] == stats["steps_planned"] == 300 and len(curve) == 3
    assert stats["budget_hit"] is False
    assert stats["inputs"] == {"rgba": True, "depth": False, "labels": True}
    assert stats["bounds_source"] == "cameras"
    # The first point (100 steps) is a blurry grid; 200 more steps must add >= 0.5 dB and
    # reach 21 dB on held-out views (an untrained field renders black: ~9 dB here; this run
    # measured 20.8 -> 22.0 dB).
    assert curve[-1]["psnr"] >= curve[0]["psnr"] + 0.5, curve
    assert curve[-1]["psnr"] >= 21.0, curve
    assert [c["seconds"] for c in curve] == sorted(c["seconds"] for c in curve)


@pytest.mark.slow
def test_labels_are_learned(trained):
    root, data, _ = trained
    field = nerf.load_checkpoint(root / "m.pt")
    assert field.has_labels and field.inputs["labels"]
    maps = nerf.render_camera(field, load_cameras(data / "transforms_test.json")[0])
    assert maps["labels"].dtype == np.uint8 and set(np.unique(maps["labels"])) <= {0, 1, 2}
    assert np.all(maps["labels"][maps["opacity"] < 0.5] == 0)
    acc = _label_accuracy(field, data)
    assert acc >= LABEL_FLOOR, acc
    assert _label_accuracy(field, data, swap=True) < LABEL_FLOOR  # twin: the floor bites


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
    assert np.array_equal(a["labels"], b["labels"])
    assert a["rgb"].shape == (24, 24, 3) and a["depth"].shape == (24, 24)
    fg = a["opacity"] > 0.01
    assert np.allclose(np.linalg.norm(a["normal"][fg], axis=-1), 1.0, atol=1e-5)
    assert np.all(a["normal"][~fg] == 0)
    assert field.curve and field.stats["res"] == 33
    # k = 2: the sub-sample maps, i.e. the camera rendered at twice the resolution
    k2 = nerf.render_camera(field, cam, k=2)
    assert k2["rgb"].shape == (48, 48, 3)
    assert np.array_equal(k2["depth"], nerf.render_camera(field, cam.scaled(2))["depth"])


@pytest.mark.slow
def test_a_checkpoint_without_a_label_head_still_loads(trained, tmp_path):
    """A version-2 file: no label head, no inputs, a config key this code no longer has."""
    root, data, _ = trained
    blob = torch.load(root / "m.pt", weights_only=True)
    blob["version"] = 2
    blob["config"] = blob["config"] | {"below": 0.0}
    for key in ("inputs", "n_labels"):
        del blob[key]
    blob["state"] = {k: v for k, v in blob["state"].items() if not k.startswith("label_head")}
    torch.save(blob, tmp_path / "old.pt")
    old = nerf.load_checkpoint(tmp_path / "old.pt")
    assert not old.has_labels and old.inputs is None
    maps = nerf.render_camera(old, load_cameras(data / "transforms_test.json")[0])
    assert "labels" not in maps and maps["rgb"].shape == (24, 24, 3)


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
def test_inputs_depth_opt_in_rgba_only_and_the_budget_cap(tmp_path):
    cfg = SMALL | {"steps": 8, "eval_points": 1}
    full = write_toy_dataset(tmp_path / "full", res=12, views=6)
    s = nerf.train(full, tmp_path / "d.pt", budget_s=None, depth_weight=0.1, config=cfg,
                   progress=False)
    assert s["inputs"] == {"rgba": True, "depth": True, "labels": True}
    bare = write_toy_dataset(tmp_path / "bare", res=12, views=6, extras=False)
    assert not list(bare.rglob("*.exr")) and not list(bare.rglob("*_label.png"))
    s = nerf.train(bare, tmp_path / "b.pt", budget_s=None, config=cfg, progress=False)
    assert s["inputs"] == {"rgba": True, "depth": False, "labels": False}
    assert not nerf.load_checkpoint(tmp_path / "b.pt").has_labels
    with pytest.raises(nerf.DatasetError, match="depth: missing"):
        nerf.train(bare, tmp_path / "x.pt", budget_s=None, depth_weight=0.1, config=cfg)
    s = nerf.train(full, tmp_path / "c.pt", budget_s=0.5, steps=10 ** 6,
                   config=cfg | {"labels": False}, progress=False)
    assert s["budget_hit"] is True and 0 < s["steps"] < 10 ** 6
    assert s["steps_planned"] == 10 ** 6 and s["inputs"]["labels"] is False
    assert not (tmp_path / "x.pt").exists()


@pytest.mark.slow
def test_cli_render_writes_the_contract_files(trained, tmp_path):
    root, data, _ = trained
    out = tmp_path / "render"
    code = run(main, ["render", "--ckpt", str(root / "m.pt"), "--cameras",
                      str(data / "transforms_test.json"), "--out", str(out)], PROG)
    assert code == 0
    for frame in ("r_0", "r_1"):
        for name in ("rgb.exr", "depth.exr", "opacity.exr", "normal.exr", "rgb.png",
                     "labels.png"):
            assert (out / frame / name).is_file()
    rgb = read_exr(out / "r_0" / "rgb.exr")
    assert rgb.shape == (24, 24, 3) and rgb.dtype == np.float32
    assert not list(tmp_path.glob(".render.*"))  # no staging folder left behind


def test_train_rejects_a_bad_budget_and_no_schedule(tmp_path):
    with pytest.raises(ValueError, match="budget_s: expected a finite number of seconds > 0"):
        nerf.train(tmp_path, tmp_path / "m.pt", budget_s=-1.0)
    with pytest.raises(ValueError, match="steps: expected a step count > 0"):
        nerf.train(tmp_path, tmp_path / "m.pt", budget_s=None)


def _step_clock(monkeypatch):
    """nerf.train's clock reads one second per training step (render_rays or
    render_rays_fused calls), nothing else: where a time budget cuts a run no longer depends
    on the machine."""
    import importlib

    nt = importlib.import_module("nerf.train")  # the module (nerf.train is the function)
    ticks = [0]

    def counted(real):
        def call(*a, **kw):
            ticks[0] += 1
            return real(*a, **kw)
        return call
    for name in ("render_rays", "render_rays_fused"):
        monkeypatch.setattr(nt, name, counted(getattr(nt, name)))
    monkeypatch.setattr(nt.time, "perf_counter", lambda: float(ticks[0]))


def _state(path):
    return {k: v.clone() for k, v in nerf.load_checkpoint(path).state_dict().items()}


@pytest.mark.slow
def test_a_snapshot_is_the_run_a_budget_would_have_cut(tmp_path, monkeypatch):
    """One 14-step run with snapshots at 5 and 30 "seconds" gives, bit for bit, a run capped
    at 5 s (5 steps) and, for the budget it never reached, its own final model; and it goes
    on exactly as a run without snapshots."""
    _step_clock(monkeypatch)
    data = write_toy_dataset(tmp_path / "data", res=12, views=6)
    cfg = SMALL | {"steps": 14, "eval_points": 2}
    snaps = {5.0: tmp_path / "s5.pt", 30.0: tmp_path / "s30.pt"}
    s = nerf.train(data, tmp_path / "m.pt", budget_s=None, config=cfg, progress=False,
                   snapshots=snaps)
    capped = nerf.train(data, tmp_path / "c5.pt", budget_s=5.0, config=cfg, progress=False)
    nerf.train(data, tmp_path / "p.pt", budget_s=None, config=cfg, progress=False)
    assert capped["budget_hit"] and capped["steps"] == 5
    assert [(x["budget_s"], x["steps"], x["budget_hit"]) for x in s["snapshots"]] == [
        (5.0, 5, True), (30.0, 14, False)]
    assert s["snapshots"][0]["psnr"] == capped["psnr"]
    for a, b in ((snaps[5.0], tmp_path / "c5.pt"), (snaps[30.0], tmp_path / "p.pt"),
                 (tmp_path / "m.pt", tmp_path / "p.pt")):
        sa, sb = _state(a), _state(b)
        assert sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa), (a, b)
    # the twin: the 5 s snapshot is not the final model (the comparison can fail)
    sa, sb = _state(snaps[5.0]), _state(tmp_path / "p.pt")
    assert not all(torch.equal(sa[k], sb[k]) for k in sa if sa[k].shape == sb[k].shape)
    assert nerf.load_checkpoint(snaps[5.0]).stats["budget_s"] == 5.0


def test_snapshots_need_a_step_count_and_seconds(tmp_path):
    with pytest.raises(ValueError, match="snapshots: expected a fixed step count"):
        nerf.train(tmp_path, tmp_path / "m.pt", budget_s=10.0, config={"steps": 0},
                   snapshots={5.0: tmp_path / "s.pt"})
    with pytest.raises(ValueError, match="snapshots: expected seconds > 0"):
        nerf.train(tmp_path, tmp_path / "m.pt", budget_s=None, steps=10,
                   snapshots={-1.0: tmp_path / "s.pt"})
