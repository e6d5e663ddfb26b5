"""The failure regions of scenes of several objects (`validation.regions`): the torus's
hole and the plane's contact with each object, located on Mitsuba's truth."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from core.cameras import Camera, look_at
from core.scene import load_scene
from validation.regions import CONTACT_DIST, describe, failure_masks, footprint, regions

TORUS = "scenes/torus.toml"


def _torus_axis(scene):
    m = scene.meshes[0]
    lo, hi = m.bounds
    return (lo[:2] + hi[:2]) / 2.0


def test_the_torus_outline_has_its_hole_and_spheres_have_none():
    fp = footprint(load_scene(TORUS))
    assert fp.names == ("contact", "hole")
    (lo, cell, hole), = fp.holes
    # the hole of a torus of major radius 0.5 and tube 0.2: a disc of radius 0.3 (0.283);
    # the 48-gon mesh and the closing of the outline take a little off it
    area = hole.sum() * cell[0] * cell[1]
    assert 0.25 < area < math.pi * 0.3 ** 2, area
    assert footprint(load_scene("scenes/two_spheres.toml")).names == ("contact",)


@pytest.fixture(scope="module")
def torus_truth():
    """The torus scene from above and from 40 degrees elevation, 96 px, Mitsuba's truth."""
    from reference.renderer import ReferenceRenderer

    scene = load_scene(TORUS)
    cx, cy = _torus_axis(scene)
    cams = [Camera(look_at((cx, cy, 4.0), (cx, cy, 0.0), up=(0.0, 1.0, 0.0)), 96, 96, 0.7,
                   "top"),
            Camera(look_at((cx + 2.5, cy - 2.0, 2.8), (cx, cy, 0.0)), 96, 96, 0.7, "oblique")]
    r = ReferenceRenderer(scene)
    return scene, [(c, r.render(c, k=1, components=("depth", "mask"))) for c in cams]


@pytest.mark.slow
def test_hole_and_contact_pixels_are_where_the_geometry_says(torus_truth):
    scene, views = torus_truth
    fp = footprint(scene)
    cx, cy = _torus_axis(scene)
    mesh = scene.meshes[0]
    off = replace(scene, meshes=(replace(mesh, translate=(mesh.translate[0] + 0.6,
                                                          *mesh.translate[1:])),))
    for cam, t in views:
        m = failure_masks(fp, cam, t["depth"], t["mask"])
        moved = failure_masks(footprint(off), cam, t["depth"], t["mask"])
        o, d = cam.rays(1)
        p = o + t["depth"][..., None] * d
        plane = np.rint(t["mask"]) == 2
        assert np.abs(p[plane][:, 2]).max() < 1e-3  # depth is the distance along the ray
        rho = np.hypot(p[..., 0] - cx, p[..., 1] - cy)
        hole, contact = m["hole"], m["contact"]
        assert hole.sum() > 20 and contact.sum() > 20, (cam.name, hole.sum(), contact.sum())
        assert not (hole & ~plane).any() and not (contact & ~plane).any()
        # the hole's plane points lie inside the inner radius 0.3, the contact ring's near
        # the torus's contact circle (radius 0.5) or under the sphere
        assert rho[hole].max() < 0.31
        torus_ring = np.abs(rho - 0.5) < 0.35
        sphere_c, sphere_r = np.asarray(scene.sphere.center), scene.sphere.radius
        near_sphere = np.linalg.norm(p - sphere_c, axis=-1) - sphere_r < CONTACT_DIST + 1e-6
        assert (torus_ring | near_sphere)[contact].all()
        # the twin: the regions of the torus moved 0.6 in x (wrong geometry) fail the check
        m = moved["hole"]
        assert m.any() and rho[m].max() >= 0.31, cam.name


@pytest.mark.slow
def test_the_matrix_regions_of_a_torus_scene_include_the_failure_regions(torus_truth):
    scene, views = torus_truth
    cam, t = views[0]
    regs = regions(scene, t["mask"], cam, t["depth"])
    assert {"contact", "hole"} <= set(regs) and {"object_1", "object_3"} <= set(regs)
    assert [o["region"] for o in describe(scene)][-2:] == ["contact", "hole"]
    # the one-sphere scene keeps its three regions
    one = load_scene("scenes/default.toml")
    assert set(regions(one, np.full((4, 4), 2.0))) == {"all", "sphere", "plane"}


def test_a_depth_map_of_the_wrong_shape_is_refused():
    scene = load_scene(TORUS)
    cam = Camera(look_at((0.0, 0.0, 4.0), (0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0)), 8, 8)
    with pytest.raises(ValueError, match="depth: expected shape"):
        failure_masks(footprint(scene), cam, np.zeros((4, 8)), np.zeros((8, 8)))
