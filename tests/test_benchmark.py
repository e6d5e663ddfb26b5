"""The benchmark (``python -m reference benchmark``) and its scorer (``python -m
validation.score --benchmark``).

One small benchmark (scenes/default.toml, 2 lights x 1 colour, 8 training and 3 evaluation
views at 32 px, 1 sub-sample) is written once. Checks: the layout and the protocol; every
evaluation view at least 5 degrees from every training view; the capture read through a
loader written as nerfacc's Blender loader is (`blender_loader`); the truth equal to a plain
``reference render`` of the same condition; the scorer's maximum for the truth itself under
every alignment, the truth scaled per channel recovered by ``channel`` and ``median`` while
``none`` scores it low (the floor and its twin); a per-channel least-squares alignment
computed here, with scikit-image's PSNR, equal to the scorer's to 1e-6 dB; bad input as one
line, exit 2, nothing written; a missing condition or view named and counted.
"""

from __future__ import annotations

import csv
import json
import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from blender_loader import blender_load, composite

from core.cameras import load_cameras
from core.conditions import ConditionsError, conditions_from_dict
from core.imageio import read_exr, srgb_encode, to_png_bytes, write_exr
from core.scene import load_scene
from core.views import view_angles

ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "scenes" / "default.toml"
CONDITIONS = """
[[lights]]
name = "report"
position = [0.0, 2.5, 1.5]
[[lights]]
name = "side"
position = [2.5, -1.0, 2.0]
intensity = [6.0, 6.0, 6.0]
[[colours]]
name = "blue"
albedo = [0.1, 0.25, 0.8]
"""
SCALE = np.array([0.8, 1.1, 0.9])
ALIGNED_FLOOR_DB = 60.0  # the scaled truth recovered by channel and median
RAW_CEILING_DB = 40.0    # ... while none scores it under this


def py(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    r = subprocess.run([sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True,
                       timeout=600)
    if check:
        assert r.returncode == 0, r.stderr[-2000:]
    return r


@pytest.fixture(scope="module")
def bench(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("bench")
    (root / "c.toml").write_text(CONDITIONS)
    out = root / "B"
    py("reference", "benchmark", "--scene", str(SCENE), "--conditions", str(root / "c.toml"),
       "--train-views", "8", "--test-views", "3", "--res", "32", "--out", str(out),
       "--supersample", "1")
    return out


def _truth_copy(bench: Path, dest: Path, scale=None, components=None) -> Path:
    """PRED from the truth's EXRs (radiance times ``scale``, per channel)."""
    for cond in json.loads((bench / "conditions.json").read_text()):
        for view in (bench / "test" / cond["name"]).iterdir():
            if not view.is_dir():
                continue
            for f in view.glob("*.exr"):
                if components and f.stem not in components:
                    continue
                img = read_exr(f)
                if scale is not None and img.ndim == 3:
                    img = (img * scale).astype(np.float32)
                write_exr(dest / cond["name"] / view.name / f.name, img)
    return dest


def _score(bench: Path, pred: Path, out: Path, *extra: str) -> list[dict]:
    py("validation.score", "--benchmark", str(bench), "--pred", str(pred), "--out", str(out),
       *extra)
    with open(out / "metrics.csv") as f:
        return list(csv.DictReader(f))


def test_layout_and_protocol(bench: Path):
    conds = json.loads((bench / "conditions.json").read_text())
    assert [c["name"] for c in conds] == ["report_blue", "side_blue"]
    assert conds[1]["intensity"] == [6.0, 6.0, 6.0]
    assert conds[0]["albedo"]["1"] == [0.1, 0.25, 0.8]   # the sphere recoloured
    assert conds[0]["albedo"]["2"] == [0.8, 0.8, 0.8]    # the plane as the scene has it
    train = json.loads((bench / "transforms_train.json").read_text())
    assert train["light"]["position"] == [0.0, 2.5, 1.5]
    assert len(train["frames"]) == 8
    test = load_cameras(bench / "transforms_test.json")
    assert [c.name for c in test] == ["r_0", "r_1", "r_2"]
    for c in conds:
        for cam in test:
            assert (bench / "test" / c["name"] / f"{cam.name}.png").is_file()
            for comp in ("ambient", "diffuse", "specular", "shadow", "composite"):
                assert (bench / "test" / c["name"] / cam.name / f"{comp}.exr").is_file()
    for cam in test:
        for g in ("depth", "normal", "mask", "albedo"):
            assert (bench / "test" / "geometry" / cam.name / f"{g}.exr").is_file()
    text = (bench / "README.md").read_text()
    assert "What a method may use" in text and "--align" in text
    # the capture holds no answer: no depth, normals or scene file
    assert not list((bench / "train").glob("*.exr")) and not (bench / "scene.toml").exists()


def test_evaluation_views_are_held_out(bench: Path):
    train = load_cameras(bench / "transforms_train.json")
    test = load_cameras(bench / "transforms_test.json")
    angles = view_angles(test, [c.c2w for c in train])
    assert min(angles) >= 5.0
    # twin: a training view itself is 0 degrees from the training set
    assert view_angles(train[:1], [c.c2w for c in train]) == [0.0]


def test_capture_reads_through_a_blender_loader(bench: Path):
    got = blender_load(bench, "train")
    ours = load_cameras(bench / "transforms_train.json")
    assert got["images"].shape == (8, 32, 32, 4)
    o, d = ours[0].rays()
    np.testing.assert_allclose(got["viewdirs"][0].reshape(-1, 3), d.reshape(-1, 3), atol=1e-5)
    np.testing.assert_allclose(got["origins"][0].reshape(-1, 3), o.reshape(-1, 3), atol=1e-5)
    rgb = composite(got["images"][0], (0.0, 0.0, 0.0))
    assert rgb.max() > 0.2 and (got["images"][0][..., 3] > 0).mean() > 0.5


def test_truth_equals_a_reference_render(bench: Path, tmp_path: Path):
    """The side light's truth is what ``reference render`` gives for that edited scene."""
    cond = json.loads((bench / "conditions.json").read_text())[1]
    scene = load_scene(SCENE)
    edited = scene.replace(light_position=tuple(cond["light_position"]),
                           light_intensity=tuple(cond["intensity"]),
                           sphere_albedo=tuple(cond["albedo"]["1"]))
    (tmp_path / "s.toml").write_text(edited.to_toml())
    py("reference", "render", "--scene", str(tmp_path / "s.toml"), "--cameras",
       str(bench / "transforms_test.json"), "--out", str(tmp_path / "R"), "--supersample", "1")
    for comp in ("composite", "shadow"):
        a = read_exr(bench / "test" / cond["name"] / "r_1" / f"{comp}.exr")
        b = read_exr(tmp_path / "R" / "r_1" / f"{comp}.exr")
        np.testing.assert_array_equal(a, b)
    png = np.asarray(__import__("imageio.v3", fromlist=["imread"]).imread(
        bench / "test" / cond["name"] / "r_1.png"))
    full = png[..., 3] == 255
    enc = srgb_encode(read_exr(bench / "test" / cond["name"] / "r_1" / "composite.exr"))
    assert np.abs(png[..., :3][full] / 255.0 - enc[full]).max() <= 0.5 / 255 + 1e-6


def test_truth_scores_the_maximum_under_every_alignment(bench: Path, tmp_path: Path):
    rows = _score(bench, _truth_copy(bench, tmp_path / "P"), tmp_path / "O", "--erode", "1")
    assert {r["align"] for r in rows} == {"none", "scale", "channel", "median"}
    assert {r["region"] for r in rows} >= {"all", "fg", "fg_eroded", "sphere", "plane"}
    assert all(math.isinf(float(r["psnr"])) for r in rows)
    assert all(float(r["ssim"]) == pytest.approx(1.0, abs=1e-12) for r in rows)
    assert all(float(r["gain_db"]) == 0.0 for r in rows)


def test_channel_scale_recovered_by_channel_and_median(bench: Path, tmp_path: Path):
    rows = _score(bench, _truth_copy(bench, tmp_path / "P", SCALE), tmp_path / "O")
    comp = [r for r in rows if r["component"] == "composite" and r["region"] == "fg"]
    by = {a: [float(r["psnr"]) for r in comp if r["align"] == a]
          for a in ("none", "scale", "channel", "median")}
    assert max(by["none"]) < RAW_CEILING_DB
    assert min(by["channel"]) >= ALIGNED_FLOOR_DB and min(by["median"]) >= ALIGNED_FLOOR_DB
    assert max(by["scale"]) < ALIGNED_FLOOR_DB  # one factor cannot undo a colour balance
    meta = json.loads((tmp_path / "O" / "metrics.json").read_text())
    s = meta["scales"]["report_blue"]["r_0"]["composite"]["channel"]
    np.testing.assert_allclose(s, 1.0 / SCALE, rtol=1e-5)
    gains = [float(r["gain_db"]) for r in comp if r["align"] == "channel"]
    assert min(gains) > 20.0


def test_channel_alignment_equals_an_independent_least_squares():
    """On fixed arrays: s_c = sum(t p) / sum(p p) over the foreground, computed here, then
    scikit-image's PSNR on the sRGB-encoded clipped values of the foreground."""
    from skimage.metrics import peak_signal_noise_ratio

    from validation.score import score_view

    rng = np.random.default_rng(3)
    mask = np.where(rng.random((24, 24)) < 0.8, 2.0, 0.0)
    mask[8:16, 8:16] = 1.0
    truth = rng.uniform(0.0, 0.9, (24, 24, 3))
    pred = np.clip(truth * (0.7, 1.2, 0.95) + rng.normal(0, 0.03, truth.shape), 0, None)
    fg = mask > 0
    s = (truth[fg] * pred[fg]).sum(0) / (pred[fg] * pred[fg]).sum(0)
    want = peak_signal_noise_ratio(np.clip(srgb_encode(truth), 0, 1)[fg],
                                   np.clip(srgb_encode(pred * s), 0, 1)[fg], data_range=1.0)
    rows, scales, _ = score_view({"composite": truth}, {"composite": pred}, mask,
                                 ("none", "channel"))
    got = next(r["psnr"] for r in rows if r["align"] == "channel" and r["region"] == "fg")
    assert abs(got - want) < 1e-6
    np.testing.assert_allclose(scales["composite"]["channel"], s, rtol=1e-12)
    raw = next(r["psnr"] for r in rows if r["align"] == "none" and r["region"] == "fg")
    assert want - raw > 3.0  # the twin: unaligned, the same prediction scores far lower


def test_png_predictions_and_missing_are_named(bench: Path, tmp_path: Path):
    """A composite PNG per view (the truth's own) scores; a missing condition and a missing
    view are each named on stderr and counted in metrics.json."""
    pred = tmp_path / "P"
    shutil.copytree(bench / "test" / "report_blue", pred / "report_blue",
                    ignore=shutil.ignore_patterns("r_*[0-9]"))  # the PNGs only
    (pred / "report_blue" / "r_2.png").unlink()
    r = py("validation.score", "--benchmark", str(bench), "--pred", str(pred), "--out",
           str(tmp_path / "O"))
    assert "missing: report_blue/r_2" in r.stderr
    assert "missing: condition side_blue (all 3 views)" in r.stderr
    meta = json.loads((tmp_path / "O" / "metrics.json").read_text())
    assert meta["scored"] == 2 and len(meta["missing"]) == 4
    with open(tmp_path / "O" / "metrics.csv") as f:
        rows = [x for x in csv.DictReader(f) if x["region"] == "fg" and x["align"] == "none"]
    assert {x["source"] for x in rows} == {"png"}
    assert min(float(x["psnr"]) for x in rows) > 40.0  # 8-bit sRGB of the truth itself


def _refused(bench: Path, pred: Path, out: Path, *extra: str, match: str) -> None:
    r = py("validation.score", "--benchmark", str(bench), "--pred", str(pred), "--out", str(out),
           *extra, check=False)
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and match in lines[0], r.stderr
    assert not out.exists()


@pytest.mark.slow
def test_bad_input_is_one_line_and_writes_nothing(bench: Path, tmp_path: Path):
    good = _truth_copy(bench, tmp_path / "P", components=("composite",))
    _refused(bench, good, tmp_path / "O1", "--align", "none,exposure", match="--align: unknown")
    _refused(tmp_path, good, tmp_path / "O2", match="is not a benchmark")
    nan = _truth_copy(bench, tmp_path / "PN", components=("composite",))
    img = read_exr(nan / "report_blue" / "r_1" / "composite.exr")
    img[3, 4, 1] = np.nan
    write_exr(nan / "report_blue" / "r_1" / "composite.exr", img)
    _refused(bench, nan, tmp_path / "O3", match="r_1/composite.exr holds 1 non-finite")
    small = tmp_path / "PS"
    (small / "report_blue").mkdir(parents=True)
    (small / "report_blue" / "r_0.png").write_bytes(to_png_bytes(np.zeros((16, 16, 4), np.uint8)))
    _refused(bench, small, tmp_path / "O4", match="r_0.png is 16x16, the truth's 32x32")
    _refused(bench, good, tmp_path / "O5", "--erode", "-1", match="--erode")


def test_benchmark_command_refuses_bad_input(tmp_path: Path):
    (tmp_path / "c.toml").write_text(CONDITIONS.replace("albedo", "colour"))
    r = py("reference", "benchmark", "--scene", str(SCENE), "--conditions",
           str(tmp_path / "c.toml"), "--train-views", "4", "--test-views", "2", "--res", "16",
           "--out", str(tmp_path / "B"), check=False)
    assert r.returncode == 2 and "colours[0].colour: unknown key" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not (tmp_path / "B").exists()


def test_conditions_names_the_field():
    scene = load_scene(SCENE)
    with pytest.raises(ConditionsError, match=r"lights\[0\]\.position: inside the sphere"):
        conditions_from_dict({"lights": [{"name": "in", "position": [0, 0, 0.5]}],
                              "colours": [{"name": "c", "albedo": [1, 1, 1]}]}, scene)
    with pytest.raises(ConditionsError, match=r"colours\[0\]\.object: the scene has no object 7"):
        conditions_from_dict({"lights": [{"name": "l", "position": [0, 2, 2]}],
                              "colours": [{"name": "c", "albedo": [1, 1, 1], "object": 7}]},
                             scene)
    with pytest.raises(ConditionsError, match="render: unknown section"):
        conditions_from_dict({"render": {}}, scene)
    got = conditions_from_dict({"lights": [{"name": "l", "position": [0, 2, 2]}],
                                "colours": [{"name": "p", "albedo": [0.2, 0.3, 0.4],
                                             "object": "plane"}], "matrix": {}}, scene)
    assert got[0].name == "l_p" and dict(got[0].albedo)[2] == (0.2, 0.3, 0.4)
    assert got[0].apply(scene).plane.albedo == (0.2, 0.3, 0.4)
