"""The toy dataset's tracer (tests/toy_dataset.py, the NeRF tests' stand-in for
``python -m reference dataset``) against closed forms.
"""

from __future__ import annotations

import math

import numpy as np
from toy_dataset import trace, write_toy_dataset  # noqa: F401 (importable from here too)

from core.scene import Scene


def test_toy_tracer_closed_forms():
    scene = Scene()
    # Straight down through the sphere's top from z = 4: hits at z = 1, depth 3.
    o = np.array([[0.0, 0.0, 4.0]])
    d = np.array([[0.0, 0.0, -1.0]])
    img = trace(scene, o, d)
    assert np.isclose(img["depth"][0], 3.0)
    # Plane point (2, -2, 0) seen from above: lit, n.l = 1.5 / |L - x|, no highlight.
    x = np.array([2.0, -2.0, 0.0])
    img = trace(scene, x[None] + [[0, 0, 3.0]], d)
    lx = np.array(scene.light.position) - x
    dist = np.linalg.norm(lx)
    e = 8.0 * (lx[2] / dist) / dist ** 2
    expect = 0.8 * 0.05 + 0.8 / math.pi * e
    assert np.allclose(img["rgb"][0], expect)
    # Plane point right behind the sphere from the light: in shadow, ambient only.
    # The segment to the light (0, 2.5, 1.5) passes 0.19 from the centre (< radius 0.5).
    shadow = np.array([0.0, -0.6, 0.0])
    o2 = shadow + np.array([0.0, -3.0, 3.0])
    d2 = (shadow - o2) / np.linalg.norm(shadow - o2)
    img = trace(scene, o2[None], d2[None])
    assert np.allclose(img["rgb"][0], 0.8 * 0.05)
    # Missing everything: black, depth 0.
    img = trace(scene, np.array([[0.0, 0.0, 4.0]]), np.array([[0.0, 0.0, 1.0]]))
    assert img["depth"][0] == 0 and np.all(img["rgb"][0] == 0)
