"""Geometry sources for the depth priors: what ``oracle:DIR`` and ``nerf:CKPT`` hand to
`relight.relight`, and the command ``python -m relight --prior none`` end to end.

The NeRF is a stand-in module (``nerf`` with ``load_checkpoint``, ``render_camera``,
``nerf.visibility.density_grid``, ``nerf.visibility.surface_front`` and
``nerf.visibility.transmittance``, the contract's signatures) that returns the closed form's
depth, normal and labels, the points themselves as their skin's front (the closed form's depth
is the surface), and a closed-form transmittance at the points it is given (pushed 1e-4 off
the surface along the given normal); fed that, prior ``none`` must reproduce ``exact`` from
analytic geometry. One test runs the real `nerf.visibility.transmittance` on a density grid
of the sphere.
"""

from __future__ import annotations

import numpy as np
import pytest
from fake_nerf import CAM, SCENE, SCENE_FILE

import relight
from core.cameras import Camera, look_at, write_cameras
from core.imageio import read_exr, write_exr
from reference import closed_form as cf
from relight.geometry import ORACLE_NONE, parse_geometry


def test_nerf_source_prior_none(fake_nerf):
    ckpt, calls, _ = fake_nerf
    src = parse_geometry(f"nerf:{ckpt}")
    src.check("none")
    shapes = src.maps(CAM, 2, "shapes")
    assert set(shapes) == {"depth", "opacity"}
    maps = src.maps(CAM, 2, "none")
    assert set(maps) == {"depth", "opacity", "normal", "labels"}
    # prior shapes decides what was hit from the median depth, the others take the surface
    hit = maps["depth"] > 0
    np.testing.assert_allclose(shapes["depth"][hit], maps["depth"][hit] + 0.01, atol=1e-6)
    np.testing.assert_array_equal(src.maps(CAM, 2, "centre")["depth"], maps["depth"])
    assert maps["labels"].dtype == np.uint8 and maps["normal"].shape == (32, 40, 3)
    light = SCENE.light.position
    vis = src.visibility(CAM, 2, maps, light)
    vis2 = src.visibility(CAM, 2, maps, (1.0, 1.0, 3.0))
    assert vis.shape == (32, 40) and vis.dtype == np.float32
    n_hit = int((maps["depth"] > 0).sum())
    assert calls.count(("grid",)) == 1  # the density grid is built once
    assert ("transmittance", "grid", (n_hit, 3), True) in calls
    # from the skin's front, lit points; its offsets found once for the view's two lights
    assert calls.count(("front", "grid", (n_hit, 3), True, True)) == 2
    assert calls.count(("offsets", "grid", (n_hit, 3))) == 1
    assert 0 < vis.mean() < 1 and not np.array_equal(vis, vis2)
    o, d = CAM.rays(2, dtype=np.float32)
    got = relight.relight(SCENE, o, d, prior="none", supersample=2, visibility=vis, **maps)
    want = relight.relight(SCENE, o, d, supersample=2)
    for c in relight.COMPONENTS:
        np.testing.assert_allclose(got[c], want[c], atol=2e-5, err_msg=c)


def test_nerf_source_without_labels_says_how_to_retrain(fake_nerf):
    ckpt, _, set_labels = fake_nerf
    set_labels(False)
    src = parse_geometry(f"nerf:{ckpt}")
    src.check("centre")
    with pytest.raises(ValueError, match=r"^labels: checkpoint .* has no label head.*retrain"):
        src.check("none")


def test_oracle_source_prior_none(tmp_path):
    o, d = CAM.rays(1)
    g = cf.shade_rays(SCENE, o, d)
    folder = tmp_path / "oracle"
    write_exr(folder / CAM.name / "depth.exr", g["depth"])
    write_exr(folder / CAM.name / "normal.exr", g["normal"])
    write_exr(folder / CAM.name / "mask.exr", g["mask"].astype(np.float32))
    src = parse_geometry(f"oracle:{folder}")
    src.check("centre")
    maps = src.maps(CAM, 1, "none")
    np.testing.assert_array_equal(maps["labels"], g["mask"])
    np.testing.assert_allclose(maps["normal"], g["normal"], atol=1e-7)
    assert set(src.maps(CAM, 1, "centre")) == {"depth"}
    for call in (lambda: src.check("none"), lambda: src.visibility(CAM, 1, maps, (0, 0, 3))):
        with pytest.raises(ValueError) as e:
            call()
        assert str(e.value) == ORACLE_NONE and "nerf:CKPT" in str(e.value)
    with pytest.raises(ValueError, match="^prior: 'centre' applies to geometry from depth"):
        parse_geometry("analytic").check("centre")


def test_cli_prior_none_from_the_field(fake_nerf, tmp_path, capsys):
    """``--prior none`` with ``nerf:CKPT`` renders the field's maps once per camera and its
    transmittance per camera, and gives ``exact``'s image when they are the truth."""
    from relight.cli import entry

    ckpt, calls, _ = fake_nerf
    write_cameras(tmp_path / "cams.json", [CAM], ["./test/r_0"])
    out = tmp_path / "out"
    rc = entry(["--scene", SCENE_FILE, "--cameras", str(tmp_path / "cams.json"),
                "--method", "exact", "--geometry", f"nerf:{ckpt}", "--prior", "none",
                "--supersample", "2", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    assert calls.count(("render", "r_0", 2)) == 1
    o, d = CAM.rays(2, dtype=np.float32)
    want = relight.relight(SCENE, o, d, supersample=2)
    for c in relight.COMPONENTS:
        np.testing.assert_allclose(read_exr(out / CAM.name / f"{c}.exr"), want[c], atol=2e-5)


def test_cli_prior_none_without_labels_writes_nothing(fake_nerf, tmp_path, capsys):
    from relight.cli import entry

    ckpt, _, set_labels = fake_nerf
    set_labels(False)
    write_cameras(tmp_path / "cams.json", [CAM], ["./test/r_0"])
    out = tmp_path / "out"
    rc = entry(["--scene", SCENE_FILE, "--cameras", str(tmp_path / "cams.json"),
                "--method", "exact", "--geometry", f"nerf:{ckpt}", "--prior", "none",
                "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.splitlines()) == 1
    assert err.startswith("python -m relight: error: labels: checkpoint") and "retrain" in err
    assert not out.exists() and not list(tmp_path.glob(".out*"))


def sphere_grid(center, radius: float, n: int = 96) -> object:
    """A `nerf.visibility.DensityGrid` of the scene's sphere alone: sigma 200 per world unit
    inside it, 0 outside, on n^3 points over [-1.5, 1.5]^2 x [-0.5, 2.5]."""
    from nerf.visibility import DensityGrid

    voxel = 3.0 / (n - 1)
    lo = np.array([-1.5, -1.5, -0.5])
    axes = [lo[i] + voxel * np.arange(n) for i in range(3)]
    x, y, z = np.meshgrid(*axes, indexing="ij")
    c = np.asarray(center)
    inside = (x - c[0]) ** 2 + (y - c[1]) ** 2 + (z - c[2]) ** 2 <= radius ** 2
    return DensityGrid(np.ascontiguousarray(np.where(inside, 200.0, 0.0), np.float32), lo, voxel)


# measured with the grid above (96^3, voxel 0.032) at 64x64: pixels whose shadow differs
# from the closed form's by more than 0.5: 0.85 % (the shadow's edge); the sphere moved by
# 0.1 in the grid: 4.7 %
SHADOW_EDGE_FRACTION = 0.02


@pytest.mark.parametrize(("shift", "ok"), [(0.0, True), (0.1, False)])
def test_nerf_source_with_the_real_transmittance(monkeypatch, tmp_path, shift, ok):
    """The NeRF source's visibility through the real `nerf.visibility.transmittance`, on a
    density grid of the sphere: its shadow is the closed form's but for the edge; a grid
    whose sphere is moved by 0.1 is not (the floor bites)."""
    pytest.importorskip("torch")
    import nerf
    import nerf.visibility

    c = np.asarray(SCENE.sphere.center) + (shift, 0.0, 0.0)
    grid = sphere_grid(c, SCENE.sphere.radius)

    def render_camera(model, camera, k=1, **kwargs):
        o, d = camera.rays(k)
        g = cf.shade_rays(SCENE, o, d)
        return {"depth": g["depth"].astype(np.float32),
                "opacity": (g["mask"] > 0).astype(np.float32),
                "normal": g["normal"].astype(np.float32), "labels": g["mask"].astype(np.uint8)}

    class Model:
        has_labels = True

    monkeypatch.setattr(nerf, "load_checkpoint", lambda path: Model(), raising=False)
    monkeypatch.setattr(nerf, "render_camera", render_camera, raising=False)
    monkeypatch.setattr(nerf.visibility, "density_grid", lambda model: grid)
    ckpt = tmp_path / "nerf.pt"
    ckpt.write_bytes(b"")
    src = parse_geometry(f"nerf:{ckpt}")
    cam = Camera(look_at((2.8, -2.0, 2.2), (0.0, 0.0, 0.3)), 64, 64, name="v")
    maps = src.maps(cam, 1, "none")
    vis = src.visibility(cam, 1, maps, SCENE.light.position)
    o, d = cam.rays(1, dtype=np.float32)
    got = relight.relight(SCENE, o, d, prior="none", visibility=vis, **maps)
    want = relight.relight(SCENE, o, d)
    off = float(np.mean(np.abs(np.asarray(got["shadow"]) - want["shadow"]) > 0.5))
    assert (off <= SHADOW_EDGE_FRACTION) == ok, off
