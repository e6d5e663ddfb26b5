"""``python -m relight``: files written, values equal to the library's, and bad input refused.

The written EXRs must equal `relight.relight` on the same rays (float32 round trip); oracle
geometry (``oracle:DIR``) read from ``DIR/<frame>/depth.exr`` at sub-sample resolution must
reproduce the analytic result; bad specs exit 2 with one line and write nothing.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_batch import run_batch

import relight
from core.cameras import Camera, look_at, write_cameras
from core.imageio import read_exr, write_exr
from core.scene import Scene
from reference import closed_form as cf

# every test runs `python -m relight` in a subprocess (the refusals all in one, tests/cli_batch.py):
# `make test`, not `make check`
pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "scenes" / "default.toml"


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "relight", *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=600)


@pytest.fixture(scope="module")
def cams(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("relight_cli")
    cams = [Camera(look_at((2.8, -2.0, 2.2)), 24, 18, name="r_0"),
            Camera(look_at((-1.0, 3.0, 2.5)), 24, 18, name="r_1")]
    write_cameras(tmp / "cams.json", cams, ["./test/r_0", "./test/r_1"])
    return tmp, cams


def test_cli_writes_every_component(cams):
    tmp, cameras = cams
    out = tmp / "out"
    r = cli("--scene", str(SCENE), "--cameras", str(tmp / "cams.json"), "--method", "exact",
            "--geometry", "analytic", "--out", str(out), "--supersample", "3")
    assert r.returncode == 0, r.stderr
    for cam in cameras:
        o, d = cam.rays(3, dtype=np.float32)
        want = relight.relight(Scene(), o, d, supersample=3)
        for c in relight.COMPONENTS:
            np.testing.assert_array_equal(read_exr(out / cam.name / f"{c}.exr"), want[c])
        assert (out / cam.name / "composite.png").is_file()
    assert not list(tmp.glob(".out.*"))  # no staging folder left


def test_cli_oracle_geometry_at_subsample_resolution(cams):
    tmp, cameras = cams
    scene = Scene()
    oracle = tmp / "oracle"
    for cam in cameras:  # what a reference render with the 2x camera holds
        o, d = cam.scaled(2).rays(1)
        write_exr(oracle / cam.name / "depth.exr", cf.shade_rays(scene, o, d)["depth"])
    out = tmp / "out_oracle"
    r = cli("--scene", str(SCENE), "--cameras", str(tmp / "cams.json"), "--method", "exact",
            "--geometry", f"oracle:{oracle}", "--out", str(out), "--supersample", "2")
    assert r.returncode == 0, r.stderr
    for cam in cameras:
        o, d = cam.rays(2, dtype=np.float32)
        want = relight.relight(scene, o, d, supersample=2)["composite"]
        np.testing.assert_allclose(read_exr(out / cam.name / "composite.exr"), want, atol=2e-6)
    # the same folder at the wrong resolution is refused with a hint
    r = cli("--scene", str(SCENE), "--cameras", str(tmp / "cams.json"), "--method", "exact",
            "--geometry", f"oracle:{oracle}", "--out", str(tmp / "x"), "--supersample", "3")
    assert r.returncode == 2 and "render" in r.stderr and len(r.stderr.splitlines()) == 1
    assert not (tmp / "x").exists()


def test_cli_warns_outside_the_domain(cams):
    tmp, _ = cams
    r = cli("--scene", str(SCENE), "--cameras", str(tmp / "cams.json"), "--method", "approx",
            "--out", str(tmp / "out_approx"))
    assert r.returncode == 0
    assert "warning: approx: light not distant" in r.stderr


BAD_GEOMETRY = {
    "oracle:": "geometry: bad spec 'oracle:'; expected one of analytic, oracle:DIR, nerf:CKPT",
    "nerf:/no/such.ckpt": "geometry: NeRF checkpoint not found: /no/such.ckpt",
    "mesh": "geometry: bad spec 'mesh'; expected one of analytic, oracle:DIR, nerf:CKPT",
}
BAD_PRIOR = [
    (["--geometry", "analytic", "--prior", "centre"],
     "prior: --prior centre applies to geometry from depth"),
    (["--geometry", "analytic", "--prior", "none"],
     "prior: --prior none needs a field to march for the shadow rays (--geometry nerf:CKPT)"),
    (["--geometry", "oracle:{oracle}", "--prior", "none"],
     "prior: 'none' needs a field to march for the visibility (nerf:CKPT)"),
    (["--geometry", "oracle:{oracle}", "--prior", "centre", "--method", "approx"],
     "prior: method approx implements --prior shapes only"),
    (["--geometry", "oracle:{oracle}", "--prior", "sphere"], "argument --prior: invalid choice"),
    (["--geometry", "oracle:{oracle}", "--prior", "centre", "--capture", "{scene}"],
     "capture: --capture refines a NeRF's own normals; it needs --prior none and --geometry "
     "nerf:CKPT"),
]


@pytest.fixture(scope="module")
def refusals(cams, tmp_path_factory):
    """Every bad geometry and prior of the tests below, ``python -m relight`` on each in one
    process (tests/cli_batch.py): key -> (result, the ``--out`` it named)."""
    tmp, _ = cams
    (tmp / "oracle_any").mkdir(exist_ok=True)
    jobs = {}
    for i, geometry in enumerate(BAD_GEOMETRY):
        jobs[f"geometry/{geometry}"] = (["--method", "exact", "--geometry", geometry],
                                        tmp / f"bad{i}")
    for i, (args, _) in enumerate(BAD_PRIOR):
        args = [a.format(oracle=tmp / "oracle_any", scene=SCENE) for a in args]
        if "--method" not in args:
            args += ["--method", "exact"]
        jobs[f"prior/{i}"] = (args, tmp / f"bad_prior{i}")
    results = run_batch([{"module": "relight", "args": [
        "--scene", str(SCENE), "--cameras", str(tmp / "cams.json"), "--out", str(out), *args]}
        for args, out in jobs.values()], tmp_path_factory.mktemp("batch"))
    return {key: (r, out) for (key, (_, out)), r in zip(jobs.items(), results, strict=True)}


@pytest.mark.parametrize("geometry", list(BAD_GEOMETRY))
def test_cli_bad_geometry(refusals, geometry):
    r, out = refusals[f"geometry/{geometry}"]
    assert r["returncode"] == 2
    assert r["stderr"].strip() == f"python -m relight: error: {BAD_GEOMETRY[geometry]}"
    assert not out.exists()


@pytest.mark.parametrize("case", range(len(BAD_PRIOR)))
def test_cli_bad_prior(refusals, case):
    """Each exits 2 with one line naming the field, and writes nothing."""
    r, out = refusals[f"prior/{case}"]
    assert r["returncode"] == 2, r["stderr"]
    assert len(r["stderr"].splitlines()) == 1
    assert r["stderr"].startswith(f"python -m relight: error: {BAD_PRIOR[case][1]}"), r["stderr"]
    assert not out.exists() and not list(out.parent.glob(f".{out.name}*"))


def test_cli_prior_centre_from_oracle_depth(cams):
    tmp, cameras = cams
    oracle = tmp / "oracle_centre"
    for cam in cameras:
        o, d = cam.rays(1)
        write_exr(oracle / cam.name / "depth.exr", cf.shade_rays(Scene(), o, d)["depth"])
    out = tmp / "out_centre"
    r = cli("--scene", str(SCENE), "--cameras", str(tmp / "cams.json"), "--method", "exact",
            "--geometry", f"oracle:{oracle}", "--prior", "centre", "--out", str(out))
    assert r.returncode == 0, r.stderr
    for cam in cameras:
        o, d = cam.rays(1, dtype=np.float32)
        depth = read_exr(oracle / cam.name / "depth.exr")
        want = relight.relight(Scene(), o, d, depth=depth, prior="centre")
        np.testing.assert_array_equal(read_exr(out / cam.name / "composite.exr"),
                                      want["composite"])


def test_nerf_geometry_source_calls_the_nerf_api(tmp_path, monkeypatch):
    """``nerf:CKPT`` loads the checkpoint once (lazily) and asks `nerf.render_camera` for
    the median depth and opacity (prior ``shapes``, the default) at sub-sample resolution; a
    stand-in module records the calls."""
    import types

    from relight.geometry import parse_geometry

    calls = []
    scene = Scene()

    def render_camera(model, camera, k=1, outputs=None, **kwargs):
        calls.append(("render", model, camera.name, k, tuple(outputs)))
        o, d = camera.rays(k)
        depth = cf.shade_rays(scene, o, d)["depth"].astype(np.float32)
        out = {"rgb": np.zeros((*depth.shape, 3), np.float32), "median_depth": depth,
               "depth": np.where(depth > 0, depth - 0.01, 0.0).astype(np.float32),
               "opacity": (depth > 0).astype(np.float32)}
        return {n: out[n] for n in outputs}

    fake = types.ModuleType("nerf")
    fake.load_checkpoint = lambda path: calls.append(("load", str(path))) or "model"
    fake.render_camera = render_camera
    monkeypatch.setitem(sys.modules, "nerf", fake)
    ckpt = tmp_path / "nerf.pt"
    ckpt.write_bytes(b"")
    src = parse_geometry(f"nerf:{ckpt}")
    cam = Camera(look_at((2.8, -2.0, 2.2)), 16, 12, name="r_0")
    for _ in range(2):
        maps = src.maps(cam, 2)
        assert maps["depth"].shape == maps["opacity"].shape == (24, 32)
    want_call = ("render", "model", "r_0", 2, ("median_depth", "opacity"))
    assert calls == [("load", str(ckpt)), want_call, want_call]
    o, d = cam.rays(2)
    got = relight.relight(scene, o, d, supersample=2, **maps)
    want = relight.relight(scene, o, d, supersample=2)
    np.testing.assert_allclose(got["composite"], want["composite"], atol=1e-5)


def test_cli_fit_subcommand_dispatches(tmp_path):
    """``python -m relight fit`` reaches relight.fit's CLI: its own usage and its own errors."""
    r = subprocess.run([sys.executable, "-m", "relight", "fit", "--help"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and "python -m relight fit" in r.stdout and "--intensity" in r.stdout
    out = tmp_path / "fit.toml"
    r = subprocess.run([sys.executable, "-m", "relight", "fit", "--ckpt", str(tmp_path / "no.pt"),
                        "--data", str(tmp_path), "--out", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "ckpt" in r.stderr and not out.exists()
