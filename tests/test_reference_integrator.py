"""`reference.integrator` (one pass, lobes split) equals Mitsuba's own ``direct`` integrator.

Expected values: Mitsuba 3.9.1's ``direct`` integrator with ``emitter_samples = 1,
bsdf_samples = 0``, same scene, sensor and sampler; with a point light it is deterministic
and returns f cos I / d^2 V, which must equal ``diffuse + specular`` to float32 rounding.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from core.cameras import Camera, hemisphere_views
from core.scene import load_scene

SCENES = Path(__file__).resolve().parent.parent / "scenes"


@pytest.mark.slow
@pytest.mark.parametrize("scene_name", ["default", "test_moved_sphere", "test_low_light"])
def test_diffuse_plus_specular_is_the_direct_integrator(scene_name):
    from reference.renderer import ReferenceRenderer

    scene = load_scene(SCENES / f"{scene_name}.toml")
    r = ReferenceRenderer(scene)
    for m in hemisphere_views(2, seed=11):
        cam = Camera(m, 64, 48)
        for k in (1, 3):
            ours = r.render(cam, k=k, components=("diffuse", "specular", "composite",
                                                  "ambient"))
            direct = r.render_direct(cam, k=k)
            assert direct.shape == (48, 64, 3) and direct.max() > 0.1
            np.testing.assert_allclose(ours["diffuse"] + ours["specular"], direct,
                                       rtol=1e-5, atol=1e-6)
            np.testing.assert_allclose(ours["composite"], direct + ours["ambient"],
                                       rtol=1e-5, atol=1e-6)
