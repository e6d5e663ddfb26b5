"""A stand-in ``nerf`` package for the geometry sources' tests (``fake_nerf``): the
contract's signatures (``load_checkpoint``, ``render_camera``, ``nerf.visibility.density_grid``,
``surface_front`` and ``transmittance``) answered from the closed form of the default scene
(``SCENE``, seen by ``CAM``). Shared by tests/test_relight_geometry.py and
tests/test_relight_consistency.py."""

from __future__ import annotations

import sys
import types
from pathlib import Path

import numpy as np
import pytest

from core.cameras import Camera, look_at
from core.scene import Scene
from reference import closed_form as cf

SCENE = Scene()
SCENE_FILE = str(Path(__file__).resolve().parent.parent / "scenes" / "default.toml")
CAM = Camera(look_at((2.8, -2.0, 2.2), (0.0, 0.0, 0.3)), 20, 16, name="r_0")


def closed_form_transmittance(points, light, normals):
    """(N,) 0/1: the segment from each point (pushed 1e-4 along its normal) to the light
    misses the sphere."""
    p = points + 1e-4 * normals
    to_light = np.asarray(light) - p
    dist = np.linalg.norm(to_light, axis=-1)
    t = cf.intersect_sphere(p, to_light / dist[..., None], SCENE.sphere.center,
                            SCENE.sphere.radius, t_min=0.0)
    return np.where(t < dist, 0.0, 1.0).astype(np.float32)


@pytest.fixture
def fake_nerf(monkeypatch, tmp_path):
    """(checkpoint path, calls, set_labels): a stand-in ``nerf`` package."""
    calls = []
    state = {"labels": True}

    class Model:
        @property
        def has_labels(self):
            return state["labels"]

    def render_camera(model, camera, k=1, **kwargs):
        calls.append(("render", camera.name, k))
        o, d = camera.rays(k)
        g = cf.shade_rays(SCENE, o, d)
        out = {"rgb": np.zeros((*g["mask"].shape, 3), np.float32),
               "depth": g["depth"].astype(np.float32),
               # the median a little behind the surface where something is hit
               "median_depth": np.where(g["mask"] > 0, g["depth"] + 0.01, 0.0).astype(np.float32),
               "opacity": (g["mask"] > 0).astype(np.float32),
               "normal": g["normal"].astype(np.float32)}
        if state["labels"]:
            out["labels"] = g["mask"].astype(np.uint8)
        return out

    def transmittance(grid, points, light, *, normals=None, offset=None):
        calls.append(("transmittance", grid, points.shape, normals is not None))
        return closed_form_transmittance(points, light, normals)

    def front_offsets(grid, points, dirs):
        # the stand-in's depth is the exact surface: its front is the point itself
        calls.append(("offsets", grid, points.shape))
        return np.zeros(points.shape[:-1])

    def surface_front(grid, points, dirs, *, normals=None, light=None, offsets=None):
        calls.append(("front", grid, points.shape, normals is not None and light is not None,
                      offsets is not None))
        return np.asarray(points, np.float32)

    nerf = types.ModuleType("nerf")
    vis = types.ModuleType("nerf.visibility")
    vis.transmittance = transmittance
    vis.front_offsets = front_offsets
    vis.surface_front = surface_front
    nerf.visibility = vis
    nerf.load_checkpoint = lambda path: calls.append(("load",)) or Model()
    nerf.render_camera = render_camera
    vis.density_grid = lambda model: calls.append(("grid",)) or "grid"
    monkeypatch.setitem(sys.modules, "nerf", nerf)
    monkeypatch.setitem(sys.modules, "nerf.visibility", vis)
    ckpt = tmp_path / "nerf.pt"
    ckpt.write_bytes(b"")
    return ckpt, calls, lambda v: state.update(labels=v)
