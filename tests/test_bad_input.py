"""Bad input everywhere: each class of bad input is refused with one line naming the problem.

For the library loaders (`core.scene.load_scene`, `core.cameras.load_cameras`) the message
is pinned with ``pytest.raises(match=...)``; for every command (``python -m reference
render``, ``python -m relight``, ``python -m nerf``, ``validation/run_matrix.py``) the exit code
is 2, stderr is one line holding the same message, there is no traceback, and nothing is
written to ``--out`` (nor any staging folder beside it).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from core.cameras import CameraError, load_cameras
from core.scene import SceneError, load_scene

ROOT = Path(__file__).resolve().parent.parent
GOOD_SCENE = (ROOT / "scenes" / "default.toml").read_text()
GOOD_CAMERAS = {"camera_angle_x": 0.7494921684265137, "w": 8, "h": 8, "frames": [
    {"file_path": "./test/r_0", "transform_matrix": [[1, 0, 0, 0], [0, 1, 0, 0],
                                                     [0, 0, 1, 4.03], [0, 0, 0, 1]]}]}


def _edit(section: str, key: str, value: str) -> str:
    """The default scene with ``section.key`` set to the TOML ``value`` (or added)."""
    lines, out, inside, done = GOOD_SCENE.splitlines(), [], False, False
    for ln in lines:
        if ln.startswith("["):
            if inside and not done:
                out.append(f"{key} = {value}")
                done = True
            inside = ln.strip() == f"[{section}]"
        if inside and ln.split("=")[0].strip() == key:
            ln, done = f"{key} = {value}", True
        out.append(ln)
    if inside and not done:
        out.append(f"{key} = {value}")
    return "\n".join(out) + "\n"


# (id, scene TOML text, pinned message)
BAD_SCENES = [
    ("unknown-key", _edit("sphere", "colour", "[1.0, 0.0, 0.0]"),
     "sphere.colour: unknown key; expected one of center, radius, albedo, specular, "
     "shininess"),
    ("unknown-section", GOOD_SCENE + "\n[camera]\nfov = 1.0\n",
     "camera: unknown section; expected one of sphere, plane, light, ambient"),
    ("wrong-type", _edit("sphere", "radius", '"big"'),
     "sphere.radius: expected a number, got 'big'"),
    ("wrong-length", _edit("sphere", "albedo", "[0.5, 0.5]"),
     "sphere.albedo: expected a list of 3 numbers, got 2 values"),
    ("nan", _edit("sphere", "radius", "nan"), "sphere.radius: expected a finite number, got nan"),
    ("negative-albedo", _edit("sphere", "albedo", "[0.5, -0.1, 0.5]"),
     "sphere.albedo[1]: expected a number >= 0, got -0.1"),
    ("sphere-below-plane", _edit("sphere", "center", "[0.0, 0.0, 0.2]"),
     "sphere.center: sphere below the plane (center.z - radius = -0.3 < plane.height = 0)"),
    ("light-inside-sphere", _edit("light", "position", "[0.0, 0.1, 0.6]"),
     "light.position: inside the sphere"),
    ("light-below-plane", _edit("light", "position", "[0.0, 2.5, -1.0]"),
     "light.position: not above the plane (z = -1 <= plane.height = 0)"),
    ("malformed-toml", "[sphere\nradius = 0.5\n", "scene: malformed TOML in"),
]

BAD_CAMERAS = [
    ("malformed-json", '{"camera_angle_x": 0.7, "frames": [', "cameras: malformed JSON in"),
    ("wrong-length", json.dumps({**GOOD_CAMERAS, "frames": [
        {"file_path": "./r_0", "transform_matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}]}),
     "frames[0].transform_matrix: expected a 4x4 matrix, got shape (3, 3)"),
    ("nan", json.dumps({**GOOD_CAMERAS, "frames": [
        {"file_path": "./r_0", "transform_matrix": [[1, 0, 0, 0], [0, 1, 0, 0],
                                                    [0, 0, 1, float("nan")], [0, 0, 0, 1]]}]}),
     "frames[0].transform_matrix: expected a finite 4x4 matrix"),
    ("wrong-type", json.dumps({**GOOD_CAMERAS, "w": "wide"}),
     "w: expected a positive integer, got 'wide'"),
    ("missing-key", json.dumps({"frames": GOOD_CAMERAS["frames"]}), "camera_angle_x: missing"),
]


# -- library loaders ------------------------------------------------------------------------
@pytest.mark.parametrize(("text", "message"), [b[1:] for b in BAD_SCENES],
                         ids=[b[0] for b in BAD_SCENES])
def test_load_scene_refuses(tmp_path, text, message):
    p = tmp_path / "s.toml"
    p.write_text(text)
    with pytest.raises(SceneError) as e:
        load_scene(p)
    assert str(e.value).startswith(message) and "\n" not in str(e.value)


def test_load_scene_missing_file(tmp_path):
    with pytest.raises(SceneError, match=r"^scene: file not found: .*nope.toml$"):
        load_scene(tmp_path / "nope.toml")


@pytest.mark.parametrize(("text", "message"), [b[1:] for b in BAD_CAMERAS],
                         ids=[b[0] for b in BAD_CAMERAS])
def test_load_cameras_refuses(tmp_path, text, message):
    p = tmp_path / "c.json"
    p.write_text(text)
    with pytest.raises(CameraError) as e:
        load_cameras(p)
    assert str(e.value).startswith(message) and "\n" not in str(e.value)


def test_load_cameras_missing_file(tmp_path):
    with pytest.raises(CameraError, match=r"^cameras: file not found: .*nope.json$"):
        load_cameras(tmp_path / "nope.json")


# -- commands -------------------------------------------------------------------------------
def _matrix_config(tmp: Path, scene: Path, **matrix) -> Path:
    p = tmp / "m.toml"
    extra = "".join(f"{k} = {v}\n" for k, v in matrix.items())
    p.write_text(f'[matrix]\nscene = "{scene}"\ncache_dir = "{tmp / "cache"}"\n{extra}')
    return p


def reference_cmd(tmp, scene, cameras, out):
    return [sys.executable, "-m", "reference", "render", "--scene", str(scene), "--cameras",
            str(cameras), "--out", str(out)]


def relight_cmd(tmp, scene, cameras, out, method="exact"):
    return [sys.executable, "-m", "relight", "--scene", str(scene), "--cameras", str(cameras),
            "--method", method, "--geometry", "analytic", "--out", str(out)]


def matrix_cmd(tmp, scene, cameras, out, **matrix):
    return [sys.executable, str(ROOT / "validation" / "run_matrix.py"), "--config",
            str(_matrix_config(tmp, scene, **matrix)), "--out", str(out), "--no-progress"]


SCENE_CLIS = {"reference": reference_cmd, "relight": relight_cmd, "run_matrix": matrix_cmd}
CAMERA_CLIS = {"reference": reference_cmd, "relight": relight_cmd}


def check_refused(cmd: list[str], tmp: Path, out: Path, message: str) -> None:
    before = set(tmp.iterdir())
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    err = r.stderr.strip()
    assert r.returncode == 2, f"exit {r.returncode}; stderr: {r.stderr[-800:]}"
    assert "Traceback" not in r.stderr, r.stderr[-800:]
    assert len(err.splitlines()) == 1, f"expected one line on stderr, got: {r.stderr!r}"
    assert message in err, f"expected {message!r} in {err!r}"
    assert not out.exists(), f"{out} was written"
    assert set(tmp.iterdir()) == before, f"left behind: {set(tmp.iterdir()) - before}"


def _inputs(tmp: Path, scene_text: str = GOOD_SCENE, cameras_text: str | None = None):
    scene, cameras = tmp / "scene.toml", tmp / "cameras.json"
    scene.write_text(scene_text)
    cameras.write_text(cameras_text if cameras_text is not None else json.dumps(GOOD_CAMERAS))
    return scene, cameras, tmp / "out"


@pytest.mark.parametrize("cli", list(SCENE_CLIS))
@pytest.mark.parametrize(("text", "message"), [b[1:] for b in BAD_SCENES],
                         ids=[b[0] for b in BAD_SCENES])
@pytest.mark.slow
def test_cli_refuses_bad_scene(tmp_path, cli, text, message):
    scene, cameras, out = _inputs(tmp_path, text)
    check_refused(SCENE_CLIS[cli](tmp_path, scene, cameras, out), tmp_path, out, message)


@pytest.mark.parametrize("cli", list(SCENE_CLIS))
@pytest.mark.slow
def test_cli_refuses_missing_scene(tmp_path, cli):
    _, cameras, out = _inputs(tmp_path)
    missing = tmp_path / "nope.toml"
    check_refused(SCENE_CLIS[cli](tmp_path, missing, cameras, out), tmp_path, out,
                  "scene: file not found:")


@pytest.mark.parametrize("cli", list(CAMERA_CLIS))
@pytest.mark.parametrize(("text", "message"), [b[1:] for b in BAD_CAMERAS],
                         ids=[b[0] for b in BAD_CAMERAS])
@pytest.mark.slow
def test_cli_refuses_bad_cameras(tmp_path, cli, text, message):
    scene, cameras, out = _inputs(tmp_path, cameras_text=text)
    check_refused(CAMERA_CLIS[cli](tmp_path, scene, cameras, out), tmp_path, out, message)


@pytest.mark.parametrize("cli", list(CAMERA_CLIS))
@pytest.mark.slow
def test_cli_refuses_missing_cameras(tmp_path, cli):
    scene, _, out = _inputs(tmp_path)
    check_refused(CAMERA_CLIS[cli](tmp_path, scene, tmp_path / "nope.json", out), tmp_path,
                  out, "cameras: file not found:")


@pytest.mark.parametrize(("cmd", "message"), [
    (lambda t, s, c, o: relight_cmd(t, s, c, o, method="magic"), "magic"),
    (lambda t, s, c, o: matrix_cmd(t, s, c, o, methods='["exact", "magic"]'),
     "matrix.methods[1]: unknown value 'magic'; expected one of exact, approx, stylized"),
], ids=["relight", "run_matrix"])
@pytest.mark.slow
def test_cli_refuses_unknown_method(tmp_path, cmd, message):
    scene, cameras, out = _inputs(tmp_path)
    check_refused(cmd(tmp_path, scene, cameras, out), tmp_path, out, message)


@pytest.mark.slow
def test_run_matrix_refuses_bad_config(tmp_path):
    scene, cameras, out = _inputs(tmp_path)
    check_refused(matrix_cmd(tmp_path, scene, cameras, out, resolutoin="100"), tmp_path, out,
                  "matrix.resolutoin: unknown key; expected one of scene, scenes, resolution")
    bad = tmp_path / "bad.toml"
    bad.write_text("[matrix\n")
    cmd = [sys.executable, str(ROOT / "validation" / "run_matrix.py"), "--config", str(bad),
           "--out", str(out)]
    check_refused(cmd, tmp_path, out, "config: malformed TOML in")
    cmd[3] = str(tmp_path / "nope.toml")
    check_refused(cmd, tmp_path, out, "config: file not found:")
    cmd = [sys.executable, str(ROOT / "validation" / "run_matrix.py"), "--preset", "huge",
           "--out", str(out)]
    check_refused(cmd, tmp_path, out, "argument --preset: invalid choice: 'huge'")


# -- the NeRF command: its inputs are a dataset folder and options ----------------------------
def _nerf_dataset(tmp: Path, transforms: str) -> Path:
    data = tmp / "data"
    data.mkdir()
    for split in ("train", "val", "test"):
        (data / f"transforms_{split}.json").write_text(transforms)
    return data


@pytest.mark.parametrize(("case", "message"), [
    ("missing-data", "data: not a folder: "),
    ("missing-transforms", "dataset: missing transforms_train.json in "),
    ("malformed-json", "dataset: malformed JSON in "),
    ("nan-budget", "budget_s: expected a finite number of seconds > 0, got nan"),
    ("negative-budget", "budget_s: expected a finite number of seconds > 0, got -5.0"),
])
@pytest.mark.slow
def test_nerf_cli_refuses(tmp_path, case, message):
    out = tmp_path / "out"
    ckpt = out / "model.ckpt"
    if case == "missing-data":
        data = tmp_path / "nope"
    elif case == "missing-transforms":
        data = tmp_path / "empty"
        data.mkdir()
    else:
        text = '{"camera_angle_x": 0.7, "frames": [' if case == "malformed-json" else \
            json.dumps(GOOD_CAMERAS)
        data = _nerf_dataset(tmp_path, text)
    budget = {"nan-budget": "nan", "negative-budget": "-5"}.get(case, "10")
    cmd = [sys.executable, "-m", "nerf", "train", "--data", str(data), "--out", str(ckpt),
           "--budget-s", budget]
    check_refused(cmd, tmp_path, out, message)
