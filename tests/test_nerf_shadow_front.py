"""Shadow rays from the front of a real NeRF's skin (`nerf.visibility.surface_front`), on a
mesh scene, against Mitsuba.

One module fixture renders a Mitsuba dataset of ``tests/mesh_scene.toml`` (a torus and a
sphere; 100 x 100, 48 views: at 64 x 64 the NeRF's skin is too soft for the start to matter),
trains the NeRF with its priors for a fixed step count, and relights two views 5-15 degrees
from every training camera to a new light and a new torus colour (``exact``, prior ``none``:
the NeRF's depth points, normals, labels and transmittance). The composite and the shadow are
held to floors under the measured values. Two twins: the shadow rays started from the depth
points themselves, as before the front, must fall below the shadow floor (the opacity-0.3
depth lies about a third of a voxel inside the skin: docs/decisions.md); the depth points
moved 5 % farther (the transmittance recomputed from them) must fall below both.

Measured: composite 35.41 dB, shadow 25.67 dB; from the depth points 35.26 and 24.73 dB; depth
x 1.05 29.52 and 15.78 dB. `STEPS` = 3000 trained in 41 s.
"""

from __future__ import annotations

import pytest
from nerf_relit import mesh_relit, relit_psnr

STEPS = 3000
DATA_RES, VIEWS = 100, 48
K = 2
MEASURED_DB, FLOOR_DB = 35.41, 34.5         # composite; depth x 1.05: 29.52
MEASURED_SHADOW_DB, SHADOW_FLOOR_DB = 25.67, 25.2  # shadow; from the depth 24.73, x 1.05 15.78


@pytest.fixture(scope="module")
def relit(trained_nerf):
    return mesh_relit(trained_nerf, views=VIEWS, res=DATA_RES, steps=STEPS,
                      components=("composite", "shadow"))


@pytest.mark.slow
def test_shadow_rays_from_the_front_hold_the_floors(relit):
    comp, shadow = relit_psnr(relit, k=K), relit_psnr(relit, k=K, component="shadow")
    print(f"from the front: composite {comp:.2f}, shadow {shadow:.2f} dB")
    assert comp >= FLOOR_DB
    assert shadow >= SHADOW_FLOOR_DB


@pytest.mark.slow
def test_shadow_rays_from_the_depth_fall_below_the_shadow_floor(relit):
    comp = relit_psnr(relit, "no front", k=K)
    shadow = relit_psnr(relit, "no front", k=K, component="shadow")
    print(f"from the depth: composite {comp:.2f}, shadow {shadow:.2f} dB")
    assert shadow < SHADOW_FLOOR_DB


@pytest.mark.slow
def test_depth_five_percent_long_falls_below_the_floors(relit):
    comp = relit_psnr(relit, "depth", k=K)
    shadow = relit_psnr(relit, "depth", k=K, component="shadow")
    print(f"depth x 1.05: composite {comp:.2f}, shadow {shadow:.2f} dB")
    assert comp < FLOOR_DB
    assert shadow < SHADOW_FLOOR_DB
