"""Bad input everywhere: each class of bad input is refused with one line naming the problem.

For the library loaders (`core.scene.load_scene`, `core.cameras.load_cameras`) the message
is pinned with ``pytest.raises(match=...)``; for every command (``python -m reference
render``, ``python -m relight``, ``python -m nerf``, ``python -m validation.run_matrix``) the
exit code is 2, stderr is one line holding the same message, there is no traceback, and
nothing is written to ``--out`` (nor any staging folder beside it). The commands' refusals all
run in one process (`refusals`, tests/cli_batch.py: each as ``python -m`` runs it; its twin
`test_batch_sees_what_a_process_sees` holds it to real processes); ``validation/run_matrix.py``
as a file is refused in a process of its own.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from cli_batch import run_batch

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


# -- commands: every refusal runs as ``python -m ...`` in one process (tests/cli_batch.py) ---
def _matrix_config(tmp: Path, scene: Path, **matrix) -> Path:
    p = tmp / "m.toml"
    extra = "".join(f"{k} = {v}\n" for k, v in matrix.items())
    p.write_text(f'[matrix]\nscene = "{scene}"\ncache_dir = "{tmp / "cache"}"\n{extra}')
    return p


# A command is ``[module, *args]``: ``python -m module *args``.
def reference_cmd(tmp, scene, cameras, out):
    return ["reference", "render", "--scene", str(scene), "--cameras", str(cameras),
            "--out", str(out)]


def relight_cmd(tmp, scene, cameras, out, method="exact"):
    return ["relight", "--scene", str(scene), "--cameras", str(cameras), "--method", method,
            "--geometry", "analytic", "--out", str(out)]


def matrix_cmd(tmp, scene, cameras, out, **matrix):
    return ["validation.run_matrix", "--config", str(_matrix_config(tmp, scene, **matrix)),
            "--out", str(out), "--no-progress"]


SCENE_CLIS = {"reference": reference_cmd, "relight": relight_cmd, "run_matrix": matrix_cmd}
CAMERA_CLIS = {"reference": reference_cmd, "relight": relight_cmd}


def _inputs(tmp: Path, scene_text: str = GOOD_SCENE, cameras_text: str | None = None):
    scene, cameras = tmp / "scene.toml", tmp / "cameras.json"
    scene.write_text(scene_text)
    cameras.write_text(cameras_text if cameras_text is not None else json.dumps(GOOD_CAMERAS))
    return scene, cameras, tmp / "out"


def _nerf_dataset(tmp: Path, transforms: str) -> Path:
    data = tmp / "data"
    data.mkdir()
    for split in ("train", "val", "test"):
        (data / f"transforms_{split}.json").write_text(transforms)
    return data


def _nerf_case(case: str):
    def build(tmp: Path):
        out = tmp / "out"
        if case == "missing-data":
            data = tmp / "nope"
        elif case == "missing-transforms":
            data = tmp / "empty"
            data.mkdir()
        else:
            text = '{"camera_angle_x": 0.7, "frames": [' if case == "malformed-json" else \
                json.dumps(GOOD_CAMERAS)
            data = _nerf_dataset(tmp, text)
        budget = {"nan-budget": "nan", "negative-budget": "-5"}.get(case, "10")
        return ["nerf", "train", "--data", str(data), "--out", str(out / "model.ckpt"),
                "--budget-s", budget], out
    return build


def _scene_case(make, text):
    def build(tmp):
        scene, cameras, out = _inputs(tmp, text)
        return make(tmp, scene, cameras, out), out
    return build


def _missing_scene_case(make):
    def build(tmp):
        _, cameras, out = _inputs(tmp)
        return make(tmp, tmp / "nope.toml", cameras, out), out
    return build


def _cameras_case(make, text):
    def build(tmp):
        scene, cameras, out = _inputs(tmp, cameras_text=text)
        return make(tmp, scene, cameras, out), out
    return build


def _missing_cameras_case(make):
    def build(tmp):
        scene, _, out = _inputs(tmp)
        return make(tmp, scene, tmp / "nope.json", out), out
    return build


def _malformed_config(tmp):
    bad = tmp / "bad.toml"
    bad.write_text("[matrix\n")
    return ["validation.run_matrix", "--config", str(bad), "--out", str(tmp / "out")], \
        tmp / "out"


NERF_REFUSALS = {
    "missing-data": "data: not a folder: ",
    "missing-transforms": "dataset: missing transforms_train.json in ",
    "malformed-json": "dataset: malformed JSON in ",
    "nan-budget": "budget_s: expected a finite number of seconds > 0, got nan",
    "negative-budget": "budget_s: expected a finite number of seconds > 0, got -5.0",
}

# key -> (build(tmp) -> (command, out), the message stderr must hold)
CASES: dict[str, tuple] = {}
for _cli, _make in SCENE_CLIS.items():
    for _id, _text, _msg in BAD_SCENES:
        CASES[f"scene/{_id}/{_cli}"] = (_scene_case(_make, _text), _msg)
    CASES[f"scene/missing/{_cli}"] = (_missing_scene_case(_make), "scene: file not found:")
for _cli, _make in CAMERA_CLIS.items():
    for _id, _text, _msg in BAD_CAMERAS:
        CASES[f"cameras/{_id}/{_cli}"] = (_cameras_case(_make, _text), _msg)
    CASES[f"cameras/missing/{_cli}"] = (_missing_cameras_case(_make), "cameras: file not found:")
CASES["method/relight"] = (
    lambda t: (relight_cmd(t, *_inputs(t), method="magic"), t / "out"), "magic")
CASES["method/run_matrix"] = (
    lambda t: (matrix_cmd(t, *_inputs(t), methods='["exact", "magic"]'), t / "out"),
    "matrix.methods[1]: unknown value 'magic'; expected one of exact, approx, stylized")
CASES["config/unknown-key"] = (
    lambda t: (matrix_cmd(t, *_inputs(t), resolutoin="100"), t / "out"),
    "matrix.resolutoin: unknown key; expected one of scene, scenes, resolution")
CASES["config/malformed"] = (_malformed_config, "config: malformed TOML in")
CASES["config/missing"] = (
    lambda t: (["validation.run_matrix", "--config", str(t / "nope.toml"), "--out",
                str(t / "out")], t / "out"), "config: file not found:")
for _case, _msg in NERF_REFUSALS.items():
    CASES[f"nerf/{_case}"] = (_nerf_case(_case), _msg)
CASES["benchmark/visibility-lights"] = (
    lambda t: (["benchmarks.visibility", "--lights"], t / "out"), "--lights: needs --ckpt")
CASES["benchmark/nerf-seeds-budget"] = (
    lambda t: (["benchmarks.nerf_seeds", "--budget-s", "-1", "--work", str(t / "out")],
               t / "out"), "--budget-s: expected a positive number, got -1.0")


@pytest.fixture(scope="module")
def refusals(tmp_path_factory):
    """Every case of `CASES` run in one process: key -> (result, its folder, what the folder
    held before the command ran, the command's ``--out``)."""
    jobs, where = [], {}
    for i, (key, (build, _)) in enumerate(CASES.items()):
        tmp = tmp_path_factory.mktemp(f"case{i}")
        cmd, out = build(tmp)
        jobs.append({"module": cmd[0], "args": cmd[1:]})
        where[key] = (tmp, set(tmp.iterdir()), out)
    results = run_batch(jobs, tmp_path_factory.mktemp("batch"))
    return {key: (res, *where[key]) for key, res in zip(CASES, results, strict=True)}


def check_result(r: dict, message: str) -> None:
    err = r["stderr"].strip()
    assert r["returncode"] == 2, f"exit {r['returncode']}; stderr: {r['stderr'][-800:]}"
    assert "Traceback" not in r["stderr"], r["stderr"][-800:]
    assert len(err.splitlines()) == 1, f"expected one line on stderr, got: {r['stderr']!r}"
    assert message in err, f"expected {message!r} in {err!r}"


def check_refused(refusals, key: str) -> None:
    r, tmp, before, out = refusals[key]
    check_result(r, CASES[key][1])
    assert not out.exists(), f"{out} was written"
    assert set(tmp.iterdir()) == before, f"left behind: {set(tmp.iterdir()) - before}"


@pytest.mark.parametrize("cli", list(SCENE_CLIS))
@pytest.mark.parametrize("case", [b[0] for b in BAD_SCENES] + ["missing"])
@pytest.mark.slow
def test_cli_refuses_bad_scene(refusals, case, cli):
    check_refused(refusals, f"scene/{case}/{cli}")


@pytest.mark.parametrize("cli", list(CAMERA_CLIS))
@pytest.mark.parametrize("case", [b[0] for b in BAD_CAMERAS] + ["missing"])
@pytest.mark.slow
def test_cli_refuses_bad_cameras(refusals, case, cli):
    check_refused(refusals, f"cameras/{case}/{cli}")


@pytest.mark.parametrize("cli", ["relight", "run_matrix"])
@pytest.mark.slow
def test_cli_refuses_unknown_method(refusals, cli):
    check_refused(refusals, f"method/{cli}")


@pytest.mark.parametrize("case", ["unknown-key", "malformed", "missing"])
@pytest.mark.slow
def test_run_matrix_refuses_bad_config(refusals, case):
    check_refused(refusals, f"config/{case}")


@pytest.mark.parametrize("case", list(NERF_REFUSALS))
@pytest.mark.slow
def test_nerf_cli_refuses(refusals, case):
    check_refused(refusals, f"nerf/{case}")


@pytest.mark.slow
def test_visibility_benchmark_refuses_lights_without_a_checkpoint(refusals):
    check_refused(refusals, "benchmark/visibility-lights")


@pytest.mark.slow
def test_seeds_benchmark_refuses_a_negative_budget(refusals):
    check_refused(refusals, "benchmark/nerf-seeds-budget")


@pytest.mark.slow
def test_run_matrix_file_refuses_an_unknown_preset(tmp_path):
    """The script as a file, in its own process (it becomes ``python -m
    validation.run_matrix``): an unknown preset is one line, exit 2, nothing written."""
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, str(ROOT / "validation" / "run_matrix.py"),
                        "--preset", "huge", "--out", str(out)], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    check_result({"returncode": r.returncode, "stderr": r.stderr},
                 "argument --preset: invalid choice: 'huge'")
    assert not out.exists() and list(tmp_path.iterdir()) == []


TWIN = """import os, sys
print("to stdout")
os.write(2, b"to fd 2\\n")
if sys.argv[1] == "code":
    sys.exit(3)
if sys.argv[1] == "message":
    sys.exit("a message")
raise RuntimeError("boom")
"""


def test_batch_sees_what_a_process_sees(tmp_path):
    """The batch's twin: a command that prints (through ``sys`` and to the file descriptor),
    exits with a code or a message, or fails with a traceback gives the batch the exit code,
    stdout and stderr a process of its own gives (the traceback's frames aside)."""
    (tmp_path / "twin_cmd.py").write_text(TWIN)
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    cases = ["code", "message", "raise"]
    batch = run_batch([{"module": "twin_cmd", "args": [c]} for c in cases], tmp_path, env)
    for case, got in zip(cases, batch, strict=True):
        r = subprocess.run([sys.executable, "-m", "twin_cmd", case], cwd=ROOT, env=env,
                           capture_output=True, text=True, timeout=120)
        assert (got["returncode"], got["stdout"]) == (r.returncode, r.stdout), case
        if case == "raise":
            assert got["stderr"].startswith("to fd 2\nTraceback")
            assert got["stderr"].splitlines()[-1] == r.stderr.splitlines()[-1]
        else:
            assert got["stderr"] == r.stderr, case
