"""``python -m reference render|dataset``: outputs, and refusals of bad input.

Every invalid scene is refused by both commands with exit code 2, one line on stderr naming
the field (the names of ``docs/DESIGN.md``), and nothing written to ``--out``.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.cameras import Camera, hemisphere_views, write_cameras
from core.imageio import read_exr

ROOT = Path(__file__).resolve().parent.parent
DEFAULT = ROOT / "scenes" / "default.toml"

# (TOML text, field the message must name)
BAD_SCENES = [
    ("[sphere]\ncenter = [0.0, 0.0, 0.2]\n", "sphere.center"),  # below the plane
    ("[light]\nposition = [0.0, 0.0, 0.6]\n", "light.position"),  # inside the sphere
    ("[light]\nposition = [0.0, 2.0, -1.0]\n", "light.position"),  # not above the plane
    ("[sphere]\nalbedo = [0.5, -0.1, 0.2]\n", "sphere.albedo[1]"),  # negative
    ("[sphere]\nradius = nan\n", "sphere.radius"),  # not finite
    ("[plane]\nalbedo = [0.5, 0.5]\n", "plane.albedo"),  # wrong length
    ("[light]\nintensity = [1.0, -2.0, 1.0]\n", "light.intensity[1]"),
    ("[sphere]\ncolour = [1.0, 0.0, 0.0]\n", "sphere.colour"),  # unknown key
    ("[camera]\nfov = 40\n", "camera"),  # unknown section
    ("[sphere]\nshininess = 0.5\n", "sphere.shininess"),
    ("[plane]\nextent = 0.0\n", "plane.extent"),
    ("[sphere\n", "scene"),  # malformed TOML
]


def run(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "reference", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)


def cameras_file(tmp_path: Path, n: int = 1, res: int = 16) -> Path:
    cams = [Camera(m, res, res, name=f"r_{i}") for i, m in enumerate(hemisphere_views(n))]
    path = tmp_path / "cams.json"
    write_cameras(path, cams, [f"./test/r_{i}" for i in range(n)])
    return path


def assert_refused(proc, field: str, out: Path) -> None:
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and field in lines[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert not out.exists()
    assert not [p for p in out.parent.iterdir() if p.name.startswith(f".{out.name}")]


@pytest.mark.slow
@pytest.mark.parametrize(("text", "field"), BAD_SCENES)
def test_bad_scene_is_refused_by_both_commands(tmp_path, text, field):
    scene = tmp_path / "bad.toml"
    scene.write_text(text)
    out = tmp_path / "out"
    assert_refused(run("render", "--scene", scene, "--cameras", cameras_file(tmp_path),
                       "--out", out), field, out)
    assert_refused(run("dataset", "--scene", scene, "--views", 3, "--res", 8, "--out", out),
                   field, out)


@pytest.mark.parametrize(("args", "field"), [
    (("dataset", "--views", 2, "--res", 8), "views"),
    (("dataset", "--views", 3, "--res", 0), "res"),
    (("dataset", "--views", 3, "--res", 8, "--supersample", 0), "--supersample"),
    (("dataset", "--views", "many", "--res", 8), "--views"),
])
def test_bad_options_are_refused(tmp_path, args, field):
    out = tmp_path / "out"
    assert_refused(run(*args, "--scene", DEFAULT, "--out", out), field, out)


def test_out_that_is_a_file_is_refused(tmp_path):
    out = tmp_path / "out"
    out.write_text("not a folder")
    proc = run("dataset", "--scene", DEFAULT, "--views", 3, "--res", 8, "--out", out)
    assert proc.returncode == 2 and "--out" in proc.stderr and len(proc.stderr.splitlines()) == 1
    assert out.read_text() == "not a folder"


def test_bad_cameras_are_refused(tmp_path):
    cams = tmp_path / "cams.json"
    cams.write_text(json.dumps({"frames": []}))
    out = tmp_path / "out"
    assert_refused(run("render", "--scene", DEFAULT, "--cameras", cams, "--out", out),
                   "camera_angle_x", out)


def test_help():
    for cmd in ((), ("render",), ("dataset",)):
        proc = run(*cmd, "--help")
        assert proc.returncode == 0 and "usage" in proc.stdout
    assert "10% val" in run("dataset", "--help").stdout


@pytest.mark.slow
def test_render_writes_every_component(tmp_path):
    out = tmp_path / "out"
    proc = run("render", "--scene", DEFAULT, "--cameras", cameras_file(tmp_path, 2), "--out",
               out, "--supersample", 2)
    assert proc.returncode == 0, proc.stderr
    for frame in ("r_0", "r_1"):
        for comp in ("ambient", "diffuse", "specular", "shadow", "composite", "depth",
                     "normal", "mask"):
            img = read_exr(out / frame / f"{comp}.exr")
            assert img.shape[:2] == (16, 16)
        assert (out / frame / "composite.png").is_file()
        assert set(np.unique(read_exr(out / frame / "mask.exr"))) <= {0.0, 1.0, 2.0}


@pytest.mark.slow
def test_dataset_layout(tmp_path):
    out = tmp_path / "ds"
    proc = run("dataset", "--scene", DEFAULT, "--views", 10, "--res", 12, "--out", out,
               "--seed", 4, "--supersample", 1)
    assert proc.returncode == 0, proc.stderr
    counts = {}
    for split in ("train", "val", "test"):
        meta = json.loads((out / f"transforms_{split}.json").read_text())
        assert meta["camera_angle_x"] == 0.7494921684265137
        assert (meta["w"], meta["h"]) == (12, 12)
        counts[split] = len(meta["frames"])
        for i, fr in enumerate(meta["frames"]):
            assert fr["file_path"] == f"./{split}/r_{i}"
            c2w = np.asarray(fr["transform_matrix"])
            assert abs(np.linalg.norm(c2w[:3, 3]) - 4.03) < 1e-9 and c2w[2, 3] > 0
            stem = out / split / f"r_{i}"
            import imageio.v3 as iio

            assert iio.imread(stem.with_suffix(".png")).shape == (12, 12, 4)  # RGBA
            assert iio.imread(stem.parent / f"r_{i}_label.png").shape == (12, 12)
            assert read_exr(stem.with_suffix(".exr")).shape == (12, 12, 3)
            assert read_exr(stem.parent / f"r_{i}_depth.exr").shape == (12, 12)
            assert read_exr(stem.parent / f"r_{i}_normal.exr").shape == (12, 12, 3)
    assert counts == {"train": 8, "val": 1, "test": 1}
    from core.scene import Scene, load_scene

    assert load_scene(out / "scene.toml") == load_scene(DEFAULT) == Scene()


def test_split_counts():
    from reference.dataset import split_counts

    # 10% val and 10% test, rounded, at least one each; train the rest
    assert split_counts(3) == {"train": 1, "val": 1, "test": 1}
    assert split_counts(100) == {"train": 80, "val": 10, "test": 10}
    assert split_counts(34) == {"train": 28, "val": 3, "test": 3}
    with pytest.raises(ValueError, match="views: expected an integer >= 3"):
        split_counts(2)
