"""`relight`'s ``exact`` method against the Mitsuba ground truth (`reference`).

Thresholds: at k = 3, ``exact`` from analytic geometry >= 60 dB PSNR on
``composite`` and >= 50 dB on every other component; from the reference's own depth at
sub-sample resolution (a render k times larger, DESIGN.md) >= 50 dB on every component.
PSNR on display values (sRGB-encoded, clipped to [0, 1], data_range 1), ``shadow`` as it
is, as in ``tests/test_reference_accuracy.py``. Scenes: the default and the non-default
scene files of ``scenes/``. On failure the images are written to a temporary folder named in
the message.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from skimage.metrics import peak_signal_noise_ratio

import relight
from core.cameras import Camera, hemisphere_views, look_at
from core.imageio import srgb_encode, write_exr
from core.scene import load_scene

pytest.importorskip("mitsuba")

SCENES = Path(__file__).resolve().parent.parent / "scenes"
SCENE_FILES = ["default", "test_moved_sphere", "test_high_light", "test_low_light"]
RES, K = 96, 3
ANALYTIC_DB = {"composite": 60.0, "ambient": 50.0, "diffuse": 50.0, "specular": 50.0,
               "shadow": 50.0}
ORACLE_DB = dict.fromkeys(ANALYTIC_DB, 50.0)


def cameras(res: int = RES) -> list[Camera]:
    views = [Camera(m, res, res, name=f"h{i}") for i, m in enumerate(hemisphere_views(2,
                                                                                       seed=3))]
    low = Camera(look_at((3.6, 1.2, 1.0), (0.0, 0.0, 0.4)), res, res * 3 // 4, name="low")
    return views + [low]


def psnr(ref: np.ndarray, test: np.ndarray, component: str) -> float:
    f = (lambda x: np.asarray(x, np.float64)) if component == "shadow" else srgb_encode
    a, b = f(ref), f(test)
    if np.array_equal(a, b):
        return float("inf")
    return float(peak_signal_noise_ratio(a, b, data_range=1.0))


@pytest.fixture(scope="module")
def renderer():
    from reference.renderer import ReferenceRenderer

    return ReferenceRenderer(load_scene(SCENES / "default.toml"))


def check(truth, ours, limits, tag, folder: Path) -> list[str]:
    bad = []
    for comp, limit in limits.items():
        p = psnr(truth[comp], ours[comp], comp)
        if p < limit:
            write_exr(folder / f"{tag}_{comp}_reference.exr", truth[comp])
            write_exr(folder / f"{tag}_{comp}_relight.exr", np.asarray(ours[comp]))
            bad.append(f"{tag}/{comp}: {p:.1f} dB < {limit} dB")
    return bad


@pytest.mark.slow
@pytest.mark.parametrize("scene_name", SCENE_FILES)
def test_exact_analytic_matches_mitsuba(renderer, scene_name, tmp_path):
    scene = load_scene(SCENES / f"{scene_name}.toml")
    renderer.set_scene(scene)
    failures = []
    for cam in cameras():
        truth = renderer.render(cam, k=K)
        o, d = cam.rays(K, dtype=np.float32)
        ours = relight.relight(scene, o, d, supersample=K)
        failures += check(truth, ours, ANALYTIC_DB, f"{scene_name}_{cam.name}", tmp_path)
        # the region mask is the pixel-centre ray's, like the reference's (odd k)
        assert np.mean(ours["mask"] != truth["mask"]) < 0.002
    assert not failures, f"{'; '.join(failures)} (images in {tmp_path})"


@pytest.mark.slow
@pytest.mark.parametrize("scene_name", ["default", "test_moved_sphere"])
def test_exact_from_reference_depth_matches_mitsuba(renderer, scene_name, tmp_path):
    scene = load_scene(SCENES / f"{scene_name}.toml")
    renderer.set_scene(scene)
    failures = []
    for cam in cameras()[:2]:
        truth = renderer.render(cam, k=K)
        depth = renderer.render(cam.scaled(K), k=1, components=("depth",))["depth"]
        o, d = cam.rays(K, dtype=np.float32)
        ours = relight.relight(scene, o, d, depth=depth, supersample=K)
        failures += check(truth, ours, ORACLE_DB, f"{scene_name}_{cam.name}_oracle", tmp_path)
    assert not failures, f"{'; '.join(failures)} (images in {tmp_path})"
