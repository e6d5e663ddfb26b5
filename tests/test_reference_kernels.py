"""Mitsuba kernels are compiled once: changing the light or a colour compiles nothing.

Checked with Dr.Jit's kernel history (not with time): a kernel is new when it was not in
Dr.Jit's in-memory cache (``cache_hit`` false: compiled now) or came from the on-disk cache
(``cache_disk`` true: not compiled in this process before, so its IR differs from every
kernel run so far).
"""

from __future__ import annotations

import drjit_history
import pytest
from drjit_history import new_kernels

from core.cameras import Camera, hemisphere_views
from core.scene import Scene

LIGHTS = [(0.0, 2.5, 1.5), (1.25, -0.5, 3.0), (-2.0, 0.75, 0.875), (0.3, 0.2, 6.0)]
COLOURS = [(0.8, 0.7, 0.05), (0.1, 0.2, 0.9), (0.33, 0.66, 0.99)]

kernel_history = drjit_history.kernel_history  # the fixture (tests/conftest.py offers it too)


@pytest.mark.slow
def test_lights_and_colours_compile_nothing(kernel_history):
    from reference.renderer import ReferenceRenderer

    dr = kernel_history
    scene = Scene()
    r = ReferenceRenderer(scene)
    views = [Camera(m, 32, 32, name=f"v{i}") for i, m in enumerate(hemisphere_views(3, seed=5))]
    r.render(views[0], k=3)
    r.render(views[0], k=1)
    assert new_kernels(dr), "the first render should compile (or load) its kernels"
    builds = r.builds
    for i, light in enumerate(LIGHTS):
        for j, colour in enumerate(COLOURS):
            r.set_scene(scene.replace(light_position=light, sphere_albedo=colour,
                                      plane_albedo=colour[::-1],
                                      light_intensity=(2.0 + i, 3.0, 4.0 + j),
                                      sphere_specular=0.1 * (j + 1), sphere_shininess=5.0 + i,
                                      ambient_radiance=(0.01 * i, 0.02, 0.03)))
            r.render(views[(i + j) % 3], k=3)
            r.render(views[(i + j) % 3], k=1)
            fresh = new_kernels(dr)
            assert not fresh, (f"light {light}, colour {colour}: {len(fresh)} new kernel(s), "
                               f"hashes {[k['hash'] for k in fresh]}")
    assert r.builds == builds


def test_geometry_change_rebuilds():
    from reference.renderer import ReferenceRenderer

    scene = Scene()
    r = ReferenceRenderer(scene)
    builds = r.builds
    r.set_scene(scene.replace(light_position=(1.0, 1.0, 3.0)))
    assert r.builds == builds
    r.set_scene(scene.replace(sphere_radius=0.25))
    assert r.builds == builds + 1
    assert r.scene.sphere.radius == 0.25
