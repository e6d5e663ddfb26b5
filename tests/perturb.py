"""Normals turned by a fixed angle: the perturbation of the priors' and the capture check's
negative twins (tests/test_relight_priors.py, tests/test_relight_consistency.py)."""

from __future__ import annotations

import numpy as np


def turn(n: np.ndarray, degrees: float) -> np.ndarray:
    """Every nonzero normal turned by ``degrees`` about an axis perpendicular to it."""
    axis = np.cross(n, np.array([0.3, 0.5, 0.8]))
    axis /= np.maximum(np.linalg.norm(axis, axis=-1, keepdims=True), 1e-12)
    a = np.radians(degrees)
    out = np.cos(a) * n + np.sin(a) * np.cross(axis, n)
    return np.where(np.linalg.norm(n, axis=-1, keepdims=True) > 0, out, 0.0).astype(n.dtype)
