"""The NeRF-only path on a mesh scene: a real NeRF (RGBA + label PNGs), relit with ``exact`` and
prior ``none`` on held-out views to a new light and a new mesh colour, against Mitsuba.

One module fixture renders a Mitsuba dataset of ``tests/mesh_scene.toml`` (a torus and a sphere
that no other test or benchmark tunes on; 64 x 64, 36 views), trains the NeRF with its priors
(`nerf.config.PRIORS`, opt in) for a fixed step count (the NeRF does not depend on the
machine's load), and takes two views 5-15 degrees from every training camera. The relit
composite (the NeRF's depth points, normals, learned labels choosing the materials, and its
transmittance for the shadows; nothing from the scene's shapes) is held to a floor under the
measured value; the negative twin lengthens the NeRF's depth by 10% (the transmittance
recomputed from the moved points) and must fall below it. By 5% it no longer does: the shadow
rays start at the skin's front, searched up to a voxel before the depth
(`nerf.visibility.surface_front`), which takes back a voxel of that 2.3-voxel error.

Measured: 23.71 dB (`MEASURED_DB`); depth x 1.05: 16.54 dB. With the shadow rays from the
skin's front: 22.97 dB (23.02 from the depth points); depth x 1.05 22.31, x 1.10 13.91 dB.
`STEPS` = 800 trained in 57 s, inside the issue's 90 s limit. Earlier figures:
docs/decisions.md, "tests".
"""

from __future__ import annotations

from dataclasses import replace

import pytest
from nerf_relit import MESH_ALBEDO as NEW_ALBEDO
from nerf_relit import MESH_LIGHT as NEW_LIGHT
from nerf_relit import MESH_SCENE as SCENE
from nerf_relit import relit_psnr

from benchmarks.nerf_relight import unseen_cameras
from core.cameras import load_cameras
from core.scene import load_scene
from nerf.config import PRIORS

STEPS = 800  # training in at most 90 s here (module docstring)
RES, K = 48, 2
MEASURED_DB = 23.71  # pooled composite PSNR of the two views, this fixture
FLOOR_DB = 21.8      # 1.91 dB under it


@pytest.fixture(scope="module")
def relit(trained_nerf):
    from reference.renderer import ReferenceRenderer
    from relight.geometry import parse_geometry

    scene = load_scene(SCENE)
    root, stats = trained_nerf(scene, views=36, res=64, k=2, seed=0, steps=STEPS,
                               config=PRIORS)
    print(f"trained {stats['steps']} steps in {stats['seconds']:.1f} s")
    assert stats["inputs"] == {"rgba": True, "depth": False, "labels": True}
    train = load_cameras(root / "data" / "transforms_train.json")
    cams = [c for c, _ in unseen_cameras(train, 2, RES)]
    lit = scene.replace(light_position=NEW_LIGHT)
    lit = replace(lit, meshes=(replace(lit.meshes[0], albedo=NEW_ALBEDO),))
    ren = ReferenceRenderer(lit)
    truths = [ren.render(c, k=K, components=("composite",))["composite"] for c in cams]
    src = parse_geometry(f"nerf:{root / 'm.pt'}")
    maps = [src.maps(c, K, "none") for c in cams]
    return lit, cams, truths, src, maps


@pytest.mark.slow
def test_mesh_scene_prior_none_composite_floor(relit):
    got = relit_psnr(relit, k=K)
    print(f"mesh scene, prior none composite {got:.2f} dB")
    assert got >= FLOOR_DB


@pytest.mark.slow
def test_mesh_scene_depth_ten_percent_long_falls_below_floor(relit):
    got = relit_psnr(relit, "depth", k=K, depth_scale=1.10)
    print(f"mesh scene, depth x 1.10 composite {got:.2f} dB")
    assert got < FLOOR_DB
