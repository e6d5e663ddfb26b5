"""The capture check (`relight.consistency`): a field's geometry relit under the capture's
light against its own images.

Given: the stand-in ``nerf`` of `test_relight_geometry` (the closed form's depth, normals,
labels and transmittance) and images of the closed form at the same sub-samples. Fed the
truth the check must reach float precision; the same images against normals turned by 10
degrees, or a capture light moved by 0.3, must fall far below; the cap must bound an
outlier's weight. The verdict: a field whose own colour is the closed form's lands (exit 0);
its twin with a floater's patch of wrong colour in one of three views does not, naming that
view (exit 1); the rule's boundary holds on a synthetic result. ``python -m relight check``
runs end to end on an RGBA dataset written here, and refuses bad input in one line (exit 2).
"""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from fake_nerf import CAM, SCENE, SCENE_FILE
from perturb import turn
from PIL import Image

import nerf.data  # noqa: F401  (the real loader, before the stand-in ``nerf`` replaces it)
from core.cameras import Camera, look_at, write_cameras
from core.imageio import srgb_encode
from reference import closed_form as cf
from relight.consistency import CAP, FULL, OUTLIER_DB, CaptureCheck, capture_check, main, view_error
from relight.geometry import parse_geometry

K = 2
CAMS = [CAM, Camera(look_at((-1.5, 3.2, 1.6), (0.0, 0.0, 0.4)), CAM.w, CAM.h, name="r_1")]
CAMS3 = CAMS + [Camera(look_at((2.8, 1.2, 2.0), (0.0, 0.0, 0.4)), CAM.w, CAM.h, name="r_2")]
EXACT_DB = 90.0  # measured 148.0 dB: float32 rounding only (the closed form is float64)
BROKEN_DB = 40.0  # measured broken: 30.6 (normals) and 31.0 dB (light)


def box(a: np.ndarray, cam: Camera) -> np.ndarray:
    """(h*K, w*K, ...) sub-samples -> (h, w, ...) their mean per pixel."""
    return a.reshape(cam.h, K, cam.w, K, *a.shape[2:]).mean(axis=(1, 3))


def images(scene=SCENE, cams=CAMS):
    """(display (n, h, w, 3) sRGB, alpha (n, h, w)) of the closed form at k x k sub-samples,
    box-averaged like the renders (alpha: the share of sub-samples that hit)."""
    disp, alpha = [], []
    for cam in cams:
        o, d = cam.rays(K)
        g = cf.shade_rays(scene, o, d)
        disp.append(srgb_encode(box(g["composite"], cam)))
        alpha.append(box((g["mask"] > 0).astype(np.float64), cam))
    return np.stack(disp), np.stack(alpha)


def test_exact_geometry_reproduces_its_images(fake_nerf):
    ckpt, _, _ = fake_nerf
    disp, alpha = images()
    r = capture_check(parse_geometry(f"nerf:{ckpt}"), SCENE, CAMS, disp, alpha, k=K)
    assert r.psnr >= EXACT_DB, r
    assert [v[0] for v in r.views] == ["r_0", "r_1"] and all(v[2] == 0 for v in r.views)
    assert r.pixels == int((alpha >= FULL).sum())


@pytest.mark.parametrize("broken", ["normals turned 10 deg", "capture light moved 0.3"])
def test_the_check_bites(fake_nerf, monkeypatch, broken):
    ckpt, _, _ = fake_nerf
    disp, alpha = images()
    capture = SCENE
    if broken.startswith("normals"):
        stand_in = sys.modules["nerf"]
        render = stand_in.render_camera

        def turned(model, camera, k=1, **kw):
            out = render(model, camera, k, **kw)
            return dict(out, normal=turn(out["normal"], 10.0))
        monkeypatch.setattr(stand_in, "render_camera", turned)
    else:
        x, y, z = SCENE.light.position
        capture = SCENE.replace(light_position=(x + 0.3, y, z))
    r = capture_check(parse_geometry(f"nerf:{ckpt}"), capture, CAMS, disp, alpha, k=K)
    assert r.psnr < BROKEN_DB, (broken, r)


def test_view_error_caps_an_outlier_and_skips_partial_pixels():
    disp = np.full((2, 3, 3), 0.5)
    alpha = np.ones((2, 3))
    alpha[0, 0] = 0.5                                   # a silhouette pixel: not counted
    lin = np.full((2, 3, 3), (0.5 / 1.055 + 0.055 / 1.055) ** 2.4)  # sRGB 0.5, linear
    lin[0, 0] = 100.0                                   # wrong, but not counted
    lin[1, 2] = 0.0                                     # wrong by 0.5 a channel: capped
    se, n, capped = view_error(lin, disp, alpha)
    assert n == 5 and capped == 1
    assert se == pytest.approx(CAP, abs=1e-9)


@pytest.fixture
def coloured(fake_nerf, monkeypatch):
    """The stand-in field's own colour: the closed form's composite; ``floater(name)`` puts a
    patch of grey (a floater's colour) over part of view ``name``'s instead."""
    stand_in = sys.modules["nerf"]
    render = stand_in.render_camera
    state = {"floater": None}

    def with_colour(model, camera, k=1, **kw):
        out = render(model, camera, k, **kw)
        o, d = camera.rays(k)
        rgb = cf.shade_rays(SCENE, o, d)["composite"].astype(np.float32)
        if camera.name == state["floater"]:
            rgb[: rgb.shape[0] // 2, : rgb.shape[1] // 2] = 0.2
        return dict(out, rgb=rgb)
    monkeypatch.setattr(stand_in, "render_camera", with_colour)
    return lambda name: state.update(floater=name)


def test_verdict_landed_and_its_floater_twin(fake_nerf, coloured):
    ckpt, _, _ = fake_nerf
    disp, alpha = images(cams=CAMS3)
    r = capture_check(parse_geometry(f"nerf:{ckpt}"), SCENE, CAMS3, disp, alpha, k=K)
    assert r.landed is True and r.verdict == "landed", r
    assert min(r.own) >= EXACT_DB, r.own
    coloured("r_1")
    r = capture_check(parse_geometry(f"nerf:{ckpt}"), SCENE, CAMS3, disp, alpha, k=K)
    assert r.landed is False and [n for n, _ in r.outliers] == ["r_1"], r
    assert r.verdict.startswith("NOT LANDED") and "r_1" in r.verdict, r.verdict
    assert r.psnr >= EXACT_DB  # the relit geometry is the truth's: only the colour tells


def test_verdict_rule():
    views = [(f"r_{i}", 40.0, 0.0) for i in range(7)]

    def check(own):
        return CaptureCheck(40.0, views, 100, own)
    at = 41.0 - OUTLIER_DB  # the median view 41 dB
    assert check([40.0, 41.0, 42.0, 41.0, 41.0, at + 0.01, at + 0.5]).landed is True
    bad = check([40.0, 41.0, 42.0, 41.0, 41.0, at - 0.01, at - 1.0])
    assert bad.landed is False and [n for n, _ in bad.outliers] == ["r_6", "r_5"]
    assert "r_6" in bad.verdict and "r_5" in bad.verdict and "r_0" not in bad.verdict
    assert check([float("nan"), 41.0, 42.0, 41.0, 41.0, 40.0, 41.0]).landed is True  # empty
    assert CaptureCheck(40.0, views, 100).landed is None  # no colour of its own (analytic)
    assert CaptureCheck(40.0, views, 100).verdict.startswith("unknown")


def write_dataset(root, cams=CAMS):
    disp, alpha = images(cams=cams)
    (root / "train").mkdir(parents=True)
    write_cameras(root / "transforms_train.json", cams, [f"./train/{c.name}" for c in cams])
    for cam, img, a in zip(cams, disp, alpha, strict=True):
        rgb = np.where(a[..., None] > 0, img / np.maximum(a[..., None], 1e-9), 0.0)
        rgba = np.concatenate([rgb, a[..., None]], -1)
        Image.fromarray(np.round(np.clip(rgba, 0, 1) * 255).astype(np.uint8), "RGBA").save(
            root / "train" / f"{cam.name}.png")


def test_cli_end_to_end(fake_nerf, coloured, tmp_path, capsys):
    ckpt, _, _ = fake_nerf
    write_dataset(tmp_path / "D", CAMS3)
    argv = ["--ckpt", str(ckpt), "--data", str(tmp_path / "D"), "--capture", SCENE_FILE]
    rc = main(argv)
    out = capsys.readouterr().out.splitlines()
    assert rc == 0, out
    assert [line.split()[0] for line in out[1:]] == ["r_0", "r_1", "r_2", "pooled", "verdict:"]
    assert float(out[-2].split()[1]) > 45.0  # 8-bit PNGs, quantisation only: measured 58.7
    assert out[-1] == "verdict: landed"
    coloured("r_2")
    assert main(argv) == 1
    out = capsys.readouterr().out.splitlines()
    assert out[-1].startswith("verdict: NOT LANDED") and "r_2" in out[-1], out[-1]


def test_cli_bad_input(fake_nerf, tmp_path, capsys):
    ckpt, _, set_labels = fake_nerf
    write_dataset(tmp_path / "D")
    base = ["--ckpt", str(ckpt), "--data", str(tmp_path / "D"), "--capture", SCENE_FILE]
    cases = [
        (["--ckpt", str(tmp_path / "no.pt")] + base[2:], "geometry: NeRF checkpoint not found"),
        (base[:4] + ["--capture", str(tmp_path / "no.toml")], "scene: file not found"),
        (base + ["--split", "test"], "split:"),
        (base + ["--supersample", "0"], "supersample: expected a positive integer"),
        (["--ckpt", str(ckpt), "--data", str(tmp_path / "none"), "--capture", SCENE_FILE],
         "data: dataset folder not found"),
    ]
    for argv, msg in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert len(err.splitlines()) == 1 and f"error: {msg}" in err, (argv, err)
    set_labels(False)
    assert main(base) == 2
    assert "labels: checkpoint" in capsys.readouterr().err
    meta = json.loads((tmp_path / "D" / "transforms_train.json").read_text())
    assert len(meta["frames"]) == 2  # nothing was written over
