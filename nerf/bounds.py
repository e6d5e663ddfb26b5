"""Scene bounds: the axis-aligned box the radiance field lives in.

From the scene file when the dataset has one (the square plane and the sphere, plus a margin
so the density can build a surface on both sides of the plane); otherwise from the cameras
(a cube around the point all optical axes pass closest to, big enough to fill every view).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.cameras import Camera
from core.scene import Scene


@dataclass(frozen=True)
class Box:
    """Axis-aligned box: ``lo``, ``hi`` (3,) tuples of floats, world units."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.lo, float), np.asarray(self.hi, float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite(lo)) or not np.all(
                np.isfinite(hi)) or np.any(hi <= lo):
            raise ValueError(f"bounds: expected finite lo < hi, 3 numbers each, got "
                             f"{self.lo!r}, {self.hi!r}")
        object.__setattr__(self, "lo", tuple(float(x) for x in lo))
        object.__setattr__(self, "hi", tuple(float(x) for x in hi))

    @property
    def size(self) -> np.ndarray:
        return np.subtract(self.hi, self.lo)

    def to_dict(self) -> dict[str, list[float]]:
        return {"lo": list(self.lo), "hi": list(self.hi)}

    @classmethod
    def from_dict(cls, d) -> Box:
        if not isinstance(d, dict) or "lo" not in d or "hi" not in d:
            raise ValueError("bounds: expected a mapping with lo and hi")
        return cls(tuple(d["lo"]), tuple(d["hi"]))


def scene_bounds(scene: Scene, margin: float = 0.02, below: float = 0.0) -> Box:
    """The plane's square and the sphere, grown by ``margin`` x the largest half extent,
    and by at least ``below`` (world units) under the plane.

    Room under the plane matters: a grid builds a surface as a density ramp about a voxel
    thick, and with no room below the plane the coarse grids put that ramp above it (the
    plane comes out a coarse voxel too high, and stays there).
    """
    sp, pl = scene.sphere, scene.plane
    c = np.asarray(sp.center)
    half = max(pl.extent, abs(c[0]) + sp.radius, abs(c[1]) + sp.radius)
    m = margin * half
    lo = (-half - m, -half - m, pl.height - max(m, below))
    top = max(c[2] + sp.radius, pl.height + m)
    hi = (half + m, half + m, top + m)
    return Box(lo, hi)


def camera_bounds(cameras: list[Camera]) -> Box:
    """A cube around the least-squares point nearest every optical axis.

    Half side = the mean camera distance to it times tan(camera_angle_x / 2) times sqrt(2),
    so the cube covers what the cameras frame around that point.
    """
    a = np.zeros((3, 3))
    b = np.zeros(3)
    for cam in cameras:
        o, d = cam.origin, -cam.c2w[:3, 2]
        p = np.eye(3) - np.outer(d, d)
        a += p
        b += p @ o
    centre = np.linalg.lstsq(a, b, rcond=None)[0]
    dist = np.mean([np.linalg.norm(c.origin - centre) for c in cameras])
    half = dist * math.tan(0.5 * cameras[0].camera_angle_x) * math.sqrt(2.0)
    return Box(tuple(centre - half), tuple(centre + half))
