"""The scene recovered from RGBA images (`relight.fit`, ``python -m relight fit``).

A scene unlike ``scenes/default.toml`` (moved sphere, other albedos, light and ambient) is
rendered with `reference` into a small RGBA dataset. Tests named ``control_extras`` take the
surface points from the dataset's own depth, normal and label files (ground-truth geometry:
they measure the fit, not a NeRF); tests named ``nerf_rgba`` fit a NeRF trained briefly on
RGBA images alone (slow). Floors are the targets; each has a negative twin: depth
5% long must miss the shape floor and the relighting floor.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from core.cameras import DEFAULT_ANGLE_X, Camera, hemisphere_views, look_at
from core.imageio import srgb_encode
from core.scene import Scene, load_scene
from nerf.config import PLAIN

ROOT = Path(__file__).resolve().parents[1]
CLI = "import sys; from relight.fit.cli import main; sys.exit(main(sys.argv[1:]))"
TRUTH = Scene.from_dict({
    "sphere": {"center": [0.3, -0.2, 0.6], "radius": 0.6, "albedo": [0.25, 0.55, 0.8],
               "specular": 0.5, "shininess": 30.0},
    "plane": {"height": 0.0, "extent": 3.0, "albedo": [0.7, 0.65, 0.6]},
    "light": {"position": [1.5, 1.8, 2.6], "intensity": [9.0, 8.0, 7.0]},
    "ambient": {"radiance": [0.06, 0.05, 0.04]}})
EDIT = {"light_position": (-1.6, 0.8, 3.2), "sphere_albedo": (0.9, 0.3, 0.1)}


def _fit_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", CLI, *args], cwd=ROOT, capture_output=True,
                          text=True, env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
                          timeout=600)


@pytest.fixture(scope="module")
def truth_data(tmp_path_factory) -> Path:
    from reference.dataset import dataset_cameras
    from relight.fit.synthetic import write_rgba_dataset

    out = tmp_path_factory.mktemp("fit") / "data"
    return write_rgba_dataset(TRUTH, out, dataset_cameras(30, 100, seed=0))


@pytest.fixture(scope="module")
def fitted(truth_data, tmp_path_factory) -> Scene:
    """The control fit, through the command line (also checks it writes a loadable file)."""
    out = tmp_path_factory.mktemp("fitout") / "fit.toml"
    r = _fit_cli("--extras", "--data", str(truth_data), "--out", str(out),
                 "--intensity", *map(str, TRUTH.light.intensity))
    assert r.returncode == 0, r.stderr
    return load_scene(out)


class LongDepth:
    """The extras with every depth 5% long: points off their shapes (a perturbed input)."""

    name = "extras, depth x 1.05"

    def maps(self, view):
        from relight.fit import DatasetExtras

        m = DatasetExtras().maps(view)
        return {**m, "depth": m["depth"] * 1.05}


@pytest.fixture(scope="module")
def perturbed(truth_data) -> Scene:
    from relight.fit import fit_scene

    return fit_scene(truth_data, LongDepth(), intensity=TRUTH.light.intensity).scene


def _errors(s: Scene) -> dict[str, float]:
    t = TRUTH

    def rel(a, b) -> float:
        return float(np.max(np.abs(np.subtract(a, b)) / np.abs(b)))
    return {
        "centre": float(np.linalg.norm(np.subtract(s.sphere.center, t.sphere.center))),
        "radius": abs(s.sphere.radius - t.sphere.radius),
        "height": abs(s.plane.height - t.plane.height),
        "albedo": float(max(np.abs(np.subtract(s.sphere.albedo, t.sphere.albedo)).max(),
                            np.abs(np.subtract(s.plane.albedo, t.plane.albedo)).max())),
        "light": float(np.linalg.norm(np.subtract(s.light.position, t.light.position))),
        "ambient": rel(s.ambient.radiance, t.ambient.radiance),
        "specular": rel(s.sphere.specular, t.sphere.specular),
        "shininess": rel(s.sphere.shininess, t.sphere.shininess)}


FLOORS = {"centre": 0.01, "radius": 0.01, "height": 0.01, "albedo": 0.02, "light": 0.05,
          "ambient": 0.10, "specular": 0.20, "shininess": 0.25}
SHAPES = ("centre", "radius", "height")


def _relit_psnr(scene: Scene) -> float:
    """Worst composite PSNR (dB, display values) over 3 unseen views of the edited fitted
    scene (closed form, analytic geometry) against Mitsuba's render of the edited truth."""
    import relight
    from reference.renderer import ReferenceRenderer

    truth = TRUTH.replace(**EDIT)
    r = ReferenceRenderer(truth)
    worst = np.inf
    for i, m in enumerate(hemisphere_views(3, seed=11)):
        cam = Camera(m, 100, 100, DEFAULT_ANGLE_X, f"h_{i}")
        ref = r.render(cam, k=3, components=("composite",))["composite"]
        o, d = cam.rays(3)
        got = relight.relight(scene.replace(**EDIT), o, d, supersample=3)["composite"]
        mse = np.mean((srgb_encode(got) - srgb_encode(ref)) ** 2)
        worst = min(worst, 10 * np.log10(1.0 / max(mse, 1e-20)))
    return float(worst)


def test_control_extras_recovers_every_parameter(fitted):
    err = _errors(fitted)
    missed = {k: round(v, 4) for k, v in err.items() if v > FLOORS[k]}
    assert not missed, f"errors above the floors {FLOORS}: {missed} (all: {err})"
    assert fitted.light.intensity == TRUTH.light.intensity


def test_control_extras_long_depth_misses_the_shape_floor(perturbed):
    err = _errors(perturbed)
    assert any(err[k] > FLOORS[k] for k in SHAPES), err


def test_control_extras_relit_unseen_views_reach_35db(fitted):
    assert _relit_psnr(fitted) >= 35.0


def test_control_extras_relit_long_depth_falls_below_35db(perturbed):
    assert _relit_psnr(perturbed) < 35.0


class NoShadow:
    """The extras with every pixel the true light does not reach dropped (depth 0)."""

    name = "extras without shadowed pixels"

    def maps(self, view):
        from relight.fit import DatasetExtras

        m = DatasetExtras().maps(view)
        o, d = view.camera.rays(1)
        x = o + m["depth"][..., None] * d
        lp = np.asarray(TRUTH.light.position)
        lv = lp - x
        n = m["normal"]
        c = np.asarray(TRUTH.sphere.center)
        s = np.clip(np.einsum("...i,...i", c - x, lv) / np.einsum("...i,...i", lv, lv), 0, 1)
        gap = np.linalg.norm(x + s[..., None] * lv - c, axis=-1) - TRUTH.sphere.radius
        lit = (np.einsum("...i,...i", n, lv) > 0) & ((gap > 0.02) | (n[..., 2] < 0.99))
        return {**m, "depth": np.where(lit, m["depth"], 0.0)}


def test_no_shadow_visible_is_refused(truth_data):
    from relight.fit import FitError, fit_scene

    with pytest.raises(FitError, match=r"^ambient: no shadow visible in the training images"):
        fit_scene(truth_data, NoShadow(), intensity=TRUTH.light.intensity)


def _small_dataset(tmp_path: Path, scene: Scene, eyes, res: int = 64) -> Path:
    from relight.fit.synthetic import write_rgba_dataset

    cams = [Camera(look_at(e, (0.0, 0.0, 0.3)), res, res, DEFAULT_ANGLE_X, f"r_{i}")
            for i, e in enumerate(eyes)]
    return write_rgba_dataset(scene, tmp_path / "data", {"train": cams})


@pytest.mark.slow
def test_light_behind_the_camera_is_refused(tmp_path):
    u = np.array([0.2, 1.0, 0.55]) / np.linalg.norm([0.2, 1.0, 0.55])
    rng = np.random.default_rng(1)
    eyes = [4.03 * e / np.linalg.norm(e) for e in u + rng.normal(0.0, 0.08, (8, 3))]
    data = _small_dataset(tmp_path, Scene().replace(light_position=tuple(6.5 * u)), eyes)
    out = tmp_path / "fit.toml"
    r = _fit_cli("--extras", "--data", str(data), "--out", str(out))
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "error: light.position: the light is behind the camera in every training view" \
        in r.stderr
    assert not out.exists()


@pytest.mark.slow
def test_highlight_too_small_is_refused(tmp_path):
    from relight.fit import FitError, fit_scene, provider

    eyes = [m[:3, 3] for m in hemisphere_views(8, seed=2)]
    scene = Scene().replace(sphere_shininess=5000.0, sphere_specular=0.3,
                            light_position=(1.0, 2.0, 2.0))
    data = _small_dataset(tmp_path, scene, eyes)
    with pytest.raises(FitError, match=r"^sphere\.shininess: the highlight is too small"):
        fit_scene(data, provider("extras"))


def test_bad_input_is_one_line_and_writes_nothing(tmp_path, truth_data):
    import imageio.v3 as iio

    out = tmp_path / "fit.toml"
    r = _fit_cli("--ckpt", str(tmp_path / "missing.pt"), "--data", str(truth_data),
                 "--out", str(out))
    assert (r.returncode, r.stderr.strip()) == (
        2, f"python -m relight fit: error: ckpt: checkpoint not found: {tmp_path}/missing.pt")
    rgb = tmp_path / "rgb"
    (rgb / "train").mkdir(parents=True)
    (rgb / "transforms_train.json").write_text((truth_data / "transforms_train.json")
                                               .read_text())
    for p in (truth_data / "train").glob("*.png"):
        iio.imwrite(rgb / "train" / p.name, iio.imread(p)[..., :3])
    r = _fit_cli("--extras", "--data", str(rgb), "--out", str(out))
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "has no alpha channel; expected an RGBA PNG" in r.stderr
    assert not out.exists()


def _sphere_with_floaters(seed: int = 0):
    rng = np.random.default_rng(seed)
    c, r = np.array([0.6, -0.4, 0.7]), 0.7
    u = rng.normal(size=(3000, 3))
    pts = c + r * u / np.linalg.norm(u, axis=1, keepdims=True)
    pts = pts + rng.normal(0.0, 0.008, pts.shape)  # depth noise like a NeRF's
    floaters = rng.uniform([-1, -1.5, 0.05], [2, 1, 1.8], (1000, 3))  # 25% outliers
    return np.concatenate([pts, floaters]), c, r


def test_sphere_fit_ignores_floaters():
    from relight.fit.shapes import fit_sphere

    pts, c, r = _sphere_with_floaters()
    fc, fr, _ = fit_sphere(pts)
    assert np.linalg.norm(fc - c) < 0.005 and abs(fr - r) < 0.005


def test_plain_least_squares_is_pulled_by_floaters():
    pts, c, r = _sphere_with_floaters()
    a = np.column_stack([2.0 * pts, np.ones(len(pts))])
    sol, *_ = np.linalg.lstsq(a, np.einsum("ij,ij->i", pts, pts), rcond=None)
    fr = np.sqrt(sol[3] + sol[:3] @ sol[:3])
    assert np.linalg.norm(sol[:3] - c) > 0.01 or abs(fr - r) > 0.01


# The NeRF path: a NeRF trained on RGBA images alone (plus its label head), a fixed number of
# steps on a tiny dataset of TRUTH; the fit reads only its depth and label ids, never a
# scene file. Floors are the targets; the twin stretches the NeRF's depth by 5%.
NERF_STEPS = 400


@pytest.fixture(scope="module")
def nerf_rgba(tmp_path_factory) -> tuple[Path, Path]:
    """(dataset, checkpoint): 24 views at 64 px of TRUTH, a 64^3 NeRF trained 400 steps
    without the priors (`nerf.config.PLAIN`: the recipe the fit's floors were set on)."""
    import nerf
    from reference.dataset import write_dataset

    root = tmp_path_factory.mktemp("nerf_rgba")
    write_dataset(TRUTH, root / "data", views=24, res=64, extras=True)
    for p in (root / "data").glob("*/*_depth.exr"):
        p.unlink()  # not a training input (depth weight 0); gone, so nothing can read it
    st = nerf.train(root / "data", root / "m.pt", budget_s=None, steps=NERF_STEPS,
                    progress=False, config={"res": 64, **PLAIN})
    assert st["inputs"] == {"rgba": True, "depth": False, "labels": True}, st["inputs"]
    return root / "data", root / "m.pt"


class LongNerfDepth:
    """The NeRF's maps with every depth 5% long (its labels kept)."""

    name = "nerf, depth x 1.05"

    def __init__(self, ckpt: Path):
        from relight.fit import NerfMaps

        self.inner = NerfMaps(ckpt)

    def maps(self, view):
        m = self.inner.maps(view)
        return {**m, "depth": m["depth"] * 1.05}


@pytest.mark.slow
def test_nerf_rgba_recovers_every_parameter(nerf_rgba):
    from relight.fit import NerfMaps, fit_scene

    data, ckpt = nerf_rgba
    res = fit_scene(data, NerfMaps(ckpt), intensity=TRUTH.light.intensity)
    assert not any(n.startswith("labels:") for n in res.notes), res.notes  # the label head
    err = _errors(res.scene)
    missed = {k: round(v, 4) for k, v in err.items() if v > FLOORS[k]}
    assert not missed, f"errors above the floors {FLOORS}: {missed} (all: {err})"


@pytest.mark.slow
def test_nerf_rgba_long_depth_misses_the_shape_floor(nerf_rgba):
    from relight.fit import fit_scene

    data, ckpt = nerf_rgba
    s = fit_scene(data, LongNerfDepth(ckpt), intensity=TRUTH.light.intensity).scene
    err = _errors(s)
    assert any(err[k] > FLOORS[k] for k in SHAPES), err
