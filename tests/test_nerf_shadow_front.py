"""Shadow rays from the front of a real NeRF's skin (`nerf.visibility.surface_front`), on a
mesh scene, against Mitsuba.

One module fixture renders a Mitsuba dataset of ``tests/mesh_scene.toml`` (a torus and a
sphere; 100 x 100, 48 views: at 64 x 64 the NeRF's skin is too soft for the start to matter),
trains the NeRF with its priors for a fixed step count, and relights two views 5-15 degrees
from every training camera to a new light and a new torus colour (``exact``, prior ``none``:
the NeRF's depth points, normals, labels and transmittance). The composite and the shadow are
held to floors under the measured values; the twin starts the shadow rays from the depth
points themselves, as before the front, and must fall below both: the opacity-0.3 depth lies
about a third of a voxel inside the skin (docs/decisions.md).

Measured: composite 31.70 dB, shadow 15.39 dB; the twin 29.97 and 12.92 dB. `STEPS` = 3000
trained in 29 s.
"""

from __future__ import annotations

import pytest
from nerf_relit import mesh_relit, relit_psnr

STEPS = 3000
DATA_RES, VIEWS = 100, 48
K = 2
MEASURED_DB, FLOOR_DB = 31.70, 30.8         # composite; the twin 29.97
MEASURED_SHADOW_DB, SHADOW_FLOOR_DB = 15.39, 14.2  # shadow; the twin 12.92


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
def test_shadow_rays_from_the_depth_fall_below_the_floors(relit):
    comp = relit_psnr(relit, "no front", k=K)
    shadow = relit_psnr(relit, "no front", k=K, component="shadow")
    print(f"from the depth: composite {comp:.2f}, shadow {shadow:.2f} dB")
    assert comp < FLOOR_DB
    assert shadow < SHADOW_FLOOR_DB
