"""Mitsuba on a scene with several objects: lights and every object's colour change without a
new kernel (Dr.Jit's kernel history, as ``tests/test_reference_kernels.py``), the changes
reach the image, and moving the mesh rebuilds."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from drjit_history import new_kernels

from core.cameras import Camera, hemisphere_views
from core.scene import load_scene

SCENES = Path(__file__).resolve().parent.parent / "scenes"


def recoloured(scene, i: int):
    m = scene.meshes[0]
    mesh = dataclasses.replace(m, albedo=(0.1 * i, 0.5, 0.9 - 0.1 * i), specular=0.1 + 0.1 * i,
                               shininess=5.0 + 3 * i)
    return dataclasses.replace(scene, meshes=(mesh,)).replace(
        light_position=(0.5 * i - 1.0, 2.0, 1.5 + 0.5 * i), sphere_albedo=(0.2 * i, 0.3, 0.4),
        plane_albedo=(0.5, 0.6, 0.1 * i), light_intensity=(4.0 + i, 5.0, 6.0))


@pytest.mark.slow
def test_torus_scene_lights_and_colours_compile_nothing(kernel_history):
    from reference.renderer import ReferenceRenderer

    dr = kernel_history
    scene = load_scene(SCENES / "torus.toml")
    r = ReferenceRenderer(scene)
    cam = Camera(hemisphere_views(1, seed=5)[0], 32, 32, name="v")
    first = r.render(cam, k=3)
    r.render(cam, k=1)
    assert new_kernels(dr)
    builds = r.builds
    for i in range(3):
        s = recoloured(scene, i)
        r.set_scene(s)
        out3 = r.render(cam, k=3)
        out = r.render(cam, k=1)
        fresh = new_kernels(dr)
        assert not fresh, f"change {i}: {len(fresh)} new kernel(s)"
        on_mesh = out["mask"] == 3
        assert on_mesh.sum() > 20
        # the mesh's new albedo reaches its pixels: ambient = rho * A exactly
        np.testing.assert_allclose(out["ambient"][on_mesh],
                                   np.broadcast_to(np.asarray(s.meshes[0].albedo) * 0.05,
                                                   (int(on_mesh.sum()), 3)), rtol=1e-5)
        assert not np.allclose(out3["diffuse"], first["diffuse"])
    assert r.builds == builds


def test_moving_the_mesh_rebuilds():
    from reference.renderer import ReferenceRenderer

    scene = load_scene(SCENES / "torus.toml")
    r = ReferenceRenderer(scene)
    builds = r.builds
    r.set_scene(recoloured(scene, 1))
    assert r.builds == builds
    m = scene.meshes[0]
    r.set_scene(dataclasses.replace(scene, meshes=(dataclasses.replace(
        m, translate=(0.3, 0.2, 0.2)),)))
    assert r.builds == builds + 1
