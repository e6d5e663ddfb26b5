"""Mitsuba ground truth (`reference`) against the independent closed form (`closed_form`).

Expected values: ``reference/closed_form.py``, the shading model of ``docs/DESIGN.md``
evaluated in float64 numpy from its formulas (ray-sphere, ray-plane, shadow ray against the
sphere, box-averaged over k x k sub-samples). Thresholds: >= 60 dB PSNR on
``composite`` and >= 50 dB on every other component at k = 3, PSNR on display values
(sRGB-encoded, clipped to [0, 1], data_range 1), ``shadow`` as it is. Depth within 1e-4 of
the analytic distance; normal and mask exact (normal to float32 rounding) where the
pixel-centre ray is not on a silhouette. On failure the images are written to a temporary
folder named in the message.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from reference_views import cameras, display, psnr  # noqa: F401 (importable from here too)

from core.imageio import write_exr
from core.scene import load_scene
from reference import closed_form as cf

SCENES = Path(__file__).resolve().parent.parent / "scenes"
SCENE_FILES = ["default", "test_moved_sphere", "test_raised_plane", "test_low_light",
               "test_high_light"]
RES, K = 128, 3
RGB = ("ambient", "diffuse", "specular", "composite")
THRESHOLD_DB = {"composite": 60.0, "ambient": 50.0, "diffuse": 50.0, "specular": 50.0,
                "shadow": 50.0}


def dump(folder: Path, name: str, ours: np.ndarray, truth: np.ndarray) -> None:
    write_exr(folder / f"{name}_reference.exr", ours)
    write_exr(folder / f"{name}_closed_form.exr", truth)
    write_exr(folder / f"{name}_abs_error.exr", np.abs(ours.astype(np.float64) - truth))


@pytest.fixture(scope="module")
def renderer():
    from reference.renderer import ReferenceRenderer

    return ReferenceRenderer(load_scene(SCENES / "default.toml"))


interior = cf.interior


@pytest.mark.slow
@pytest.mark.parametrize("scene_name", SCENE_FILES)
def test_components_match_closed_form(renderer, scene_name, tmp_path):
    scene = load_scene(SCENES / f"{scene_name}.toml")
    renderer.set_scene(scene)
    failures = []
    for cam in cameras():
        ours = renderer.render(cam, k=K)
        truth = cf.render(scene, cam, K)
        for comp, limit in THRESHOLD_DB.items():
            p = psnr(truth[comp], ours[comp], comp)
            if p < limit:
                dump(tmp_path, f"{scene_name}_{cam.name}_{comp}", ours[comp], truth[comp])
                failures.append(f"{cam.name}/{comp}: {p:.1f} dB < {limit} dB")
    assert not failures, f"{scene_name}: {'; '.join(failures)} (images in {tmp_path})"


@pytest.mark.slow
@pytest.mark.parametrize("scene_name", SCENE_FILES)
def test_geometry_is_the_pixel_centre_ray(renderer, scene_name, tmp_path):
    scene = load_scene(SCENES / f"{scene_name}.toml")
    renderer.set_scene(scene)
    for cam in cameras():
        ours = renderer.render(cam, k=K, components=("depth", "normal", "mask"))
        o, d = cam.rays(1)
        truth = cf.shade_rays(scene, o, d)
        ok = interior(scene, cam)
        assert ok.mean() > 0.9  # the silhouettes are a thin set
        np.testing.assert_array_equal(ours["mask"][ok], truth["mask"][ok])
        err = np.abs(ours["depth"] - truth["depth"])[ok]
        if err.max() > 1e-4:
            dump(tmp_path, f"{scene_name}_{cam.name}_depth", ours["depth"], truth["depth"])
        assert err.max() <= 1e-4, f"{cam.name}: depth off by {err.max():.2e} ({tmp_path})"
        # float32 rounding of the hit point: |n| = 1, so 2e-5 is a few ulps of 4 units.
        np.testing.assert_allclose(ours["normal"][ok], truth["normal"][ok], rtol=0, atol=2e-5)
        assert np.all(np.isin(ours["mask"], (0.0, 1.0, 2.0)))
        assert np.all(ours["depth"][ours["mask"] == 0] == 0.0)


def test_supersampled_depth_is_a_larger_render(renderer):
    """Depth at sub-sample resolution = a plain render k times larger (DESIGN.md fact)."""
    scene = load_scene(SCENES / "default.toml")
    renderer.set_scene(scene)
    cam = cameras(24)[0]
    big = renderer.render(cam.scaled(K), k=1, components=("depth",))["depth"]
    o, d = cam.rays(K)
    truth = cf.shade_rays(scene, o, d)["depth"]
    assert big.shape == (24 * K, 24 * K)
    ok = interior(scene, cam.scaled(K))
    assert np.abs(big - truth)[ok].max() <= 1e-4


def test_near_clip_is_corrected():
    """Mitsuba's camera rays start on the near plane: without the near_clip / cos term the
    depth would be short by exactly that (here checked against the analytic distance)."""
    from reference import mitsuba_scene as ms
    from reference.renderer import ReferenceRenderer

    scene = load_scene(SCENES / "default.toml")
    cam = cameras(32)[1]
    r = ReferenceRenderer(scene)
    raw = r._pass(cam, 1, "geometry")["depth"][..., 0]  # Mitsuba's si.t
    corr = ms.depth_correction(cam)
    o, d = cam.rays(1)
    truth = cf.shade_rays(scene, o, d)["depth"]
    ok = interior(scene, cam) & (truth > 0)
    short = (truth - raw)[ok]
    np.testing.assert_allclose(short, corr[ok], atol=2e-5)
    # the corner ray is further from the axis, so its correction is larger than the centre's
    assert corr[0, 0] > corr[16, 16] >= ms.NEAR_CLIP


@pytest.mark.slow
def test_supersampling_is_the_box_average_of_a_larger_render(renderer):
    """DESIGN.md's fact, Mitsuba against Mitsuba: the stratified, unjittered k x k samples
    with a box filter are the pixel centres of the k-times-larger image, box-averaged."""
    from core.cameras import box_downsample

    scene = load_scene(SCENES / "test_low_light.toml")
    renderer.set_scene(scene)
    for cam in cameras(40):
        small = renderer.render(cam, k=K, components=("composite", "shadow"))
        big = renderer.render(cam.scaled(K), k=1, components=("composite", "shadow"))
        for c in ("composite", "shadow"):
            np.testing.assert_allclose(small[c], box_downsample(big[c], K), rtol=0, atol=1e-5)
