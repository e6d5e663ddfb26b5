"""``relight.relight`` on scenes other than one sphere: several spheres and a mesh.

- ``exact`` from analytic geometry against Mitsuba on ``scenes/two_spheres.toml`` and
  ``scenes/torus.toml`` at >= 50 dB composite (k = 3), the mask of object ids at the pixel
  centres; negative twin: the same call on the scene stripped to its first sphere (what the
  single-sphere kernel sees) is below the floor.
- ``approx`` and ``stylized`` refuse those scenes (one line naming ``scene``; the CLI exits 2
  and writes nothing); priors ``shapes``/``centre`` refuse them naming ``prior``.
- prior ``none`` fed the true depth, normal, object ids and 0/1 visibility (from the
  analytic ray cast) matches analytic ``exact`` on the torus scene at >= 50 dB, so labels 3+
  take the mesh's material; negative twin: the normals turned 10 degrees miss the floor.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from reference_views import cameras, psnr

import relight
from core.cameras import Camera, look_at, write_cameras
from core.scene import load_scene

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"
K = 3
FLOOR = 50.0
MULTI = ("two_spheres", "torus")


def first_sphere_only(scene):
    return dataclasses.replace(scene, more_spheres=(), meshes=())


@pytest.fixture(scope="module", params=MULTI)
def mitsuba(request):
    from reference.renderer import ReferenceRenderer

    scene = load_scene(SCENES / f"{request.param}.toml")
    cams = cameras(48)
    r = ReferenceRenderer(scene)
    return scene, cams, [r.render(cam, k=K) for cam in cams]


@pytest.mark.slow
def test_exact_on_any_scene_matches_mitsuba(mitsuba):
    scene, cams, refs = mitsuba
    for cam, ref in zip(cams, refs, strict=True):
        o, d = cam.rays(K, dtype=np.float32)
        ours = relight.relight(scene, o, d, method="exact", supersample=K)
        p = psnr(ref["composite"], ours["composite"], "composite")
        assert p >= FLOOR, f"{cam.name}: composite {p:.1f} dB < {FLOOR} dB"
        assert ours["composite"].dtype == np.float32 and ours["mask"].dtype == np.uint8
        assert ours["composite"].shape == ref["composite"].shape
        assert set(np.unique(ref["mask"])) <= set(np.unique(ours["mask"]))
        assert np.mean(ours["mask"] == ref["mask"]) >= 0.98, cam.name


@pytest.mark.slow
def test_the_first_sphere_alone_fails_the_floor(mitsuba):
    """Negative twin: what the single-sphere kernel shades (the extra objects ignored) is
    below 50 dB of Mitsuba on some view."""
    scene, cams, refs = mitsuba
    worst = min(psnr(ref["composite"], relight.relight(
        first_sphere_only(scene), *cam.rays(K, dtype=np.float32), supersample=K)["composite"],
        "composite") for cam, ref in zip(cams, refs, strict=True))
    assert worst < FLOOR


def test_float64_and_flat_batches_keep_their_kind():
    scene = load_scene(SCENES / "torus.toml")
    cam = cameras(16)[0]
    o, d = cam.rays(1)
    img = relight.relight(scene, o.astype(np.float64), d.astype(np.float64))
    flat = relight.relight(scene, o.reshape(-1, 3).astype(np.float64),
                           d.reshape(-1, 3).astype(np.float64))
    assert img["composite"].dtype == np.float64 and flat["composite"].shape == (o.size // 3, 3)
    np.testing.assert_array_equal(flat["composite"].reshape(img["composite"].shape),
                                  img["composite"])
    np.testing.assert_array_equal(flat["mask"].reshape(img["mask"].shape), img["mask"])
    assert 3 in img["mask"]


@pytest.mark.parametrize("name", MULTI)
@pytest.mark.parametrize("method", ["approx", "stylized"])
def test_sphere_only_methods_refuse_other_scenes(name, method):
    scene = load_scene(SCENES / f"{name}.toml")
    o, d = cameras(8)[0].rays(1)
    with pytest.raises(ValueError, match=r"^scene: ") as e:
        relight.relight(scene, o, d, method=method)
    assert "\n" not in str(e.value)
    single = first_sphere_only(scene)  # the twin: one sphere is accepted
    assert relight.relight(single, o, d, method=method)["composite"].shape == (*o.shape[:2], 3)


@pytest.mark.parametrize("prior", ["shapes", "centre"])
def test_sphere_priors_refuse_other_scenes(prior):
    scene = load_scene(SCENES / "two_spheres.toml")
    o, d = cameras(8)[0].rays(1)
    depth = np.ones(o.shape[:2], np.float32)
    with pytest.raises(ValueError, match=r"^prior: ") as e:
        relight.relight(scene, o, d, depth=depth, prior=prior)
    assert "\n" not in str(e.value)
    relight.relight(first_sphere_only(scene), o, d, depth=depth, prior=prior)


def test_labels_beyond_the_scene_are_refused():
    scene = load_scene(SCENES / "torus.toml")
    o, d = cameras(8)[0].rays(1)
    lead = o.shape[:2]
    with pytest.raises(ValueError, match=r"^labels: object id 4 "):
        relight.relight(scene, o, d, depth=np.ones(lead), prior="none",
                        normal=np.ones(o.shape), labels=np.full(lead, 4),
                        visibility=np.ones(lead))


def test_cli_refuses_approx_on_the_torus(tmp_path):
    cams = [Camera(look_at((2.8, -2.0, 2.2)), 12, 9, name="r_0")]
    write_cameras(tmp_path / "cams.json", cams, ["./test/r_0"])
    r = subprocess.run([sys.executable, "-m", "relight", "--scene", str(SCENES / "torus.toml"),
                        "--cameras", str(tmp_path / "cams.json"), "--method", "approx",
                        "--out", str(tmp_path / "out")], capture_output=True, text=True,
                       cwd=ROOT, timeout=600)
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.splitlines()) == 1
    assert r.stderr.startswith("python -m relight: error: scene: "), r.stderr
    assert not (tmp_path / "out").exists() and not list(tmp_path.glob(".out*"))


def turned(normal: np.ndarray, deg: float) -> np.ndarray:
    """Normals (..., 3) turned by ``deg`` about the world x axis."""
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    rot = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    return normal @ rot.T


def prior_none_worst(deg: float) -> float:
    """Worst composite PSNR over the views of prior none fed the analytic truth's depth,
    normal (turned by ``deg``), ids and 0/1 visibility, against analytic exact (k = 1)."""
    from relight.shapes.exact import render_exact

    scene = load_scene(SCENES / "torus.toml")
    worst = np.inf
    for cam in cameras(48):
        o, d = cam.rays(1)
        truth = render_exact(scene, o, d, 1)
        assert np.sum(truth["mask"] == 3) >= 50
        ours = relight.relight(scene, o, d, depth=truth["depth"], prior="none",
                               normal=turned(truth["normal"], deg), labels=truth["mask"],
                               visibility=truth["shadow"])
        np.testing.assert_array_equal(ours["mask"], truth["mask"])
        worst = min(worst, psnr(truth["composite"], ours["composite"], "composite"))
    return worst


def test_prior_none_with_true_maps_matches_exact_on_the_torus():
    assert prior_none_worst(0.0) >= FLOOR


def test_prior_none_with_turned_normals_fails_the_floor():
    assert prior_none_worst(10.0) < FLOOR
