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

Measured: 31.33 dB (`MEASURED_DB`); depth x 1.10: 13.81 dB. `STEPS` = 2000 trained in 30-38 s.
At 800 steps fog still hangs where the training cameras' near was, which a camera rendering
from the box meets (19.54 dB; docs/decisions.md, "Rendering starts at the box").
"""

from __future__ import annotations

import pytest
from nerf_relit import mesh_relit, relit_psnr

STEPS = 2000  # training in well under 90 s here (module docstring)
K = 2
MEASURED_DB = 31.33  # pooled composite PSNR of the two views, this fixture
FLOOR_DB = 29.4      # 1.93 dB under it


@pytest.fixture(scope="module")
def relit(trained_nerf):
    return mesh_relit(trained_nerf, views=36, res=64, steps=STEPS)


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
