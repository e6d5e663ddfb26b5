"""`ReferenceRenderer`'s API: shapes, dtypes, subsets, and the messages of bad calls."""

from __future__ import annotations

import numpy as np
import pytest

from core.cameras import Camera, hemisphere_views
from core.scene import Scene

SHAPES = {"ambient": 3, "diffuse": 3, "specular": 3, "composite": 3, "normal": 3,
          "shadow": None, "depth": None, "mask": None}


@pytest.fixture(scope="module")
def renderer():
    from reference.renderer import ReferenceRenderer

    return ReferenceRenderer(Scene())


@pytest.fixture(scope="module")
def camera():
    return Camera(hemisphere_views(1, seed=2)[0], 20, 12, name="c")


def test_every_component_float32_with_its_shape(renderer, camera):
    for k in (1, 2):
        out = renderer.render(camera, k=k)
        assert set(out) == set(SHAPES)
        for name, c in SHAPES.items():
            assert out[name].dtype == np.float32
            assert out[name].shape == ((12, 20, c) if c else (12, 20)), name
        # shadow is a fraction of k*k sub-samples
        assert np.allclose(out["shadow"] * k * k, np.rint(out["shadow"] * k * k), atol=1e-5)
        assert set(np.unique(out["mask"])) <= {0.0, 1.0, 2.0}


def test_subsets_equal_the_full_render(renderer, camera):
    full = renderer.render(camera, k=1)  # one pass
    for names in (("depth",), ("normal", "mask"), ("composite", "shadow")):
        part = renderer.render(camera, k=1, components=names)
        assert set(part) == set(names)
        for n in names:
            np.testing.assert_array_equal(part[n], full[n])
    # geometry is that of the pixel-centre ray whatever k is
    np.testing.assert_array_equal(renderer.render(camera, k=3)["depth"], full["depth"])


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"k": 0}, r"supersample: expected an integer k in \[1, 64\], got 0"),
    ({"k": 2.0}, r"supersample: expected an integer k"),
    ({"components": ("albedo",)}, r"components: unknown \['albedo'\]; expected some of"),
    ({"components": ()}, r"components: unknown empty list"),
])
def test_bad_arguments_are_named(renderer, camera, kwargs, match):
    with pytest.raises(ValueError, match=match):
        renderer.render(camera, **kwargs)


def test_bad_types_are_named(renderer):
    from reference.renderer import ReferenceRenderer

    with pytest.raises(ValueError, match="camera: expected a core.cameras.Camera"):
        renderer.render(np.eye(4))
    with pytest.raises(ValueError, match="scene: expected a core.scene.Scene"):
        renderer.set_scene({"sphere": {}})
    with pytest.raises(ValueError, match="scene: expected a core.scene.Scene"):
        ReferenceRenderer("scenes/default.toml")
