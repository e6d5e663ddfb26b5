"""A real NeRF, trained on RGBA (+ label PNGs) only, relit with prior ``none`` on unseen views.

One module fixture renders a Mitsuba dataset of the default scene (64 x 64, 36 views), trains
the NeRF with its priors (`nerf.config.PRIORS`, opt in) for a fixed step count (the value does
not depend on the machine's load), and renders two views 5-15 degrees from every training
camera. The relit composite (a new light, exact, prior ``none``: the NeRF's depth points,
normals, labels and transmittance, nothing from the scene's shapes) is held to a floor under
the measured value; the negative twin scales the NeRF's depth by 1.05 (the transmittance
recomputed from the moved points) and must fall below it.

Measured: 29.56 dB (`MEASURED_DB`); depth x 1.05: 25.46 dB. `STEPS` = 2000 trained in 30 s
(at 800 steps fog still hangs where the training cameras' near was, which a camera rendering
from the box meets: docs/decisions.md, "Rendering starts at the box"). The figures of earlier
NeRF and normal choices on this fixture: docs/decisions.md, "tests".
"""

from __future__ import annotations

import pytest
from nerf_relit import relit_psnr

from benchmarks.nerf_relight import LIGHTS, unseen_cameras
from core.cameras import load_cameras
from core.scene import Scene
from nerf.config import PRIORS

STEPS = 2000  # training in well under 90 s here (module docstring)
RES, K = 48, 2
# measured: see the module docstring of benchmarks/nerf_relight.py for the definition
MEASURED_DB = 29.56  # pooled composite PSNR of the two views, this fixture
FLOOR_DB = 27.6      # 1.96 dB under it


@pytest.fixture(scope="module")
def relit(trained_nerf):
    from reference.renderer import ReferenceRenderer
    from relight.geometry import parse_geometry

    scene = Scene()
    root, stats = trained_nerf(scene, views=36, res=64, k=2, seed=0, steps=STEPS,
                               config=PRIORS)
    print(f"trained {stats['steps']} steps in {stats['seconds']:.1f} s")
    assert stats["inputs"] == {"rgba": True, "depth": False, "labels": True}
    train = load_cameras(root / "data" / "transforms_train.json")
    cams = [c for c, _ in unseen_cameras(train, 2, RES)]
    lit = scene.replace(light_position=LIGHTS[0][0], light_intensity=LIGHTS[0][1])
    ren = ReferenceRenderer(lit)
    truths = [ren.render(c, k=K, components=("composite",))["composite"] for c in cams]
    src = parse_geometry(f"nerf:{root / 'm.pt'}")
    maps = [src.maps(c, K, "none") for c in cams]
    return lit, cams, truths, src, maps


@pytest.mark.slow
def test_prior_none_composite_floor(relit):
    got = relit_psnr(relit)
    print(f"prior none composite {got:.2f} dB")
    assert got >= FLOOR_DB


@pytest.mark.slow
def test_depth_five_percent_long_falls_below_floor(relit):
    got = relit_psnr(relit, "depth")
    print(f"depth x 1.05 composite {got:.2f} dB")
    assert got < FLOOR_DB


@pytest.mark.slow
def test_capture_shading_refines_the_normals(relit):
    """The normals refined by the field's colour under the capture light (given besides: the
    capture scene's light, ambient and materials) cost this short NeRF little (its gain is
    measured on 5000-step NeRFs by `benchmarks/nerf_relight.py`: +1.2 to +2.2 dB), and the
    refinement follows the light: refined against a capture light that was not the one used,
    it is over 0.3 dB worse than against the right one (the twin)."""
    plain = relit_psnr(relit)
    got = relit_psnr(relit, capture=Scene())
    wrong = relit_psnr(relit, capture=Scene().replace(light_position=(-2.0, 1.5, 2.5)))
    print(f"prior none {plain:.2f}, refined {got:.2f}, refined to a wrong light {wrong:.2f} dB")
    # measured -0.06 dB on an AMD EPYC (-0.11 with 800 steps, +0.04 on the machine the test
    # was written on): a short NeRF's refinement moves by a tenth of a dB with the CPU
    assert got >= plain - 0.25
    assert wrong < plain - 0.3  # measured -2.86 dB
    assert got - wrong > 0.3   # measured +2.80 dB
