"""A dataset written by ``python -m reference dataset`` read the way the NeRF-synthetic
(Blender) loaders read one: nerfacc's ``examples/datasets/nerf_synthetic.py`` and
nerfstudio's Blender parser. `blender_load` below is written from their published logic:
``file_path + ".png"`` read with imageio as four 8-bit channels, ``focal = 0.5 * w /
tan(0.5 * camera_angle_x)``, principal point (w/2, h/2), pixel centres at +0.5, an OpenGL
camera (y up, looking along -z), directions rotated by the ``transform_matrix`` and
normalised, and colour composited as ``rgb * alpha + background * (1 - alpha)``.

Checks: its rays equal `core.cameras` rays to 1e-5, and compositing over black equals the
sRGB-encoded render to 1/255. Each floor has a twin that shows it bites. The loader lives in
`blender_loader` (shared with tests/test_benchmark.py).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest
from blender_loader import blender_load, composite

from core.cameras import load_cameras
from core.imageio import read_exr, srgb_encode

ROOT = Path(__file__).resolve().parent.parent
SCENE = ROOT / "benchmarks" / "nerf_scene.toml"
RAY_TOL = 1e-5
COLOUR_TOL = 1.0 / 255.0


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("blender") / "data"
    proc = subprocess.run([sys.executable, "-m", "reference", "dataset", "--scene", str(SCENE),
                           "--views", "10", "--res", "40", "--out", str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.mark.slow
def test_loader_rays_equal_the_project_rays(dataset):
    for split in ("train", "val", "test"):
        got = blender_load(dataset, split)
        assert got["images"].shape[-1] == 4 and got["images"].dtype == np.uint8
        for i, cam in enumerate(load_cameras(dataset / f"transforms_{split}.json")):
            o, d = cam.rays()
            assert np.isclose(got["focal"], cam.focal)
            assert np.abs(got["origins"][i] - o).max() <= RAY_TOL
            assert np.abs(got["viewdirs"][i] - d).max() <= RAY_TOL
    # twin: pixel corners instead of centres (no +0.5) are off by far more than the floor
    off = blender_load(dataset, "test", pixel_offset=0.0)
    _, d = load_cameras(dataset / "transforms_test.json")[0].rays()
    assert np.abs(off["viewdirs"][0] - d).max() > 100 * RAY_TOL


@pytest.mark.slow
def test_compositing_over_black_gives_the_srgb_render(dataset):
    got = blender_load(dataset, "train")
    cams = load_cameras(dataset / "transforms_train.json")
    n_partial = n_clipped = n_total = 0
    for i, cam in enumerate(cams):
        truth = srgb_encode(read_exr(dataset / "train" / f"{cam.name}.exr"))  # (h, w, 3)
        over_black = composite(got["images"][i], (0.0, 0.0, 0.0))
        alpha = got["images"][i][..., 3] / 255.0
        # representable: the sRGB value is at most the 8-bit alpha (every covered pixel)
        ok = np.all(truth <= alpha[..., None] + 0.5 / 255.0, -1)
        err = np.abs(over_black - truth).max(-1)
        assert err[ok].max() <= COLOUR_TOL, (cam.name, err[ok].max() * 255)
        assert np.all(err[alpha == 1.0] <= 0.5 / 255.0 + 1e-6)
        assert np.all(got["images"][i][alpha == 0] == 0)  # empty pixels: (0, 0, 0, 0)
        partial = (alpha > 0) & (alpha < 1)
        n_partial += int(partial.sum())
        n_clipped += int((~ok).sum())
        n_total += alpha.size
        assert np.all(partial[~ok])  # only partly covered pixels can saturate
    assert n_partial > 0  # the plane's border is seen: there are partly covered pixels
    assert n_clipped <= 0.01 * n_total, (n_clipped, n_total)
    # twin: colour stored premultiplied (what an RGB PNG holds) composites too dark at the
    # partly covered pixels, by more than the floor (on the view with most of them)
    i = int(np.argmax([np.sum((im[..., 3] > 0) & (im[..., 3] < 230)) for im in got["images"]]))
    rgba = got["images"][i].astype(np.float64)
    truth = srgb_encode(read_exr(dataset / "train" / f"{cams[i].name}.exr"))
    a = rgba[..., 3:] / 255.0
    assert np.any((a > 0) & (a < 0.9))
    premult = np.round(truth * 255.0) / 255.0 * a
    assert np.abs(premult - truth).max() > COLOUR_TOL


@pytest.mark.slow
def test_an_rgb_png_is_what_the_loaders_refuse(dataset, tmp_path):
    """The old RGB PNGs: a reshape to four channels fails, as nerfacc's loader did."""
    png = tmp_path / "rgb.png"
    imageio.imwrite(png, np.zeros((8, 8, 3), np.uint8))
    with pytest.raises(ValueError, match="cannot reshape"):
        np.asarray(imageio.imread(png)).reshape(8, 8, 4)
    assert imageio.imread(dataset / "train" / "r_0.png").shape == (40, 40, 4)
