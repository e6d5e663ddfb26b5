"""Scene bounds: the axis-aligned box the radiance field lives in, from the cameras alone.

A capture gives cameras, not shapes: the box is a cube around the point all optical axes
pass closest to (what the cameras look at), with half side the largest camera distance to
it, so it holds everything the rig surrounds (for a ground plane reaching out to the
cameras, all of it); a configured box replaces it. ``near``: training samples start this
far along each ray, half the smallest camera distance to that point (the Blender sets' near
2 for cameras at radius 4), so no density can sit on or just before a training camera, where
that camera alone would see it. Rendering starts where the ray enters the box
(`nerf.inference.RENDER_NEAR`): a new camera can see content closer than any training camera
did (a low view over the ground plane), and what no training ray sampled is empty.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core.cameras import Camera


@dataclass(frozen=True)
class Box:
    """Axis-aligned box: ``lo``, ``hi`` (3,) tuples of floats, world units; ``near`` >= 0,
    the distance along every training ray before which nothing is sampled."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    near: float = 0.0

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.lo, float), np.asarray(self.hi, float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(np.isfinite(lo)) or not np.all(
                np.isfinite(hi)) or np.any(hi <= lo):
            raise ValueError(f"bounds: expected finite lo < hi, 3 numbers each, got "
                             f"{self.lo!r}, {self.hi!r}")
        if not (np.isfinite(self.near) and self.near >= 0):
            raise ValueError(f"bounds.near: expected a finite number >= 0, got {self.near!r}")
        object.__setattr__(self, "lo", tuple(float(x) for x in lo))
        object.__setattr__(self, "hi", tuple(float(x) for x in hi))
        object.__setattr__(self, "near", float(self.near))

    @property
    def size(self) -> np.ndarray:
        return np.subtract(self.hi, self.lo)

    def to_dict(self) -> dict:
        return {"lo": list(self.lo), "hi": list(self.hi), "near": self.near}

    @classmethod
    def from_dict(cls, d) -> Box:
        if not isinstance(d, dict) or "lo" not in d or "hi" not in d:
            raise ValueError("bounds: expected a mapping with lo and hi")
        return cls(tuple(d["lo"]), tuple(d["hi"]), float(d.get("near", 0.0)))


def look_at_point(cameras: list[Camera]) -> np.ndarray:
    """(3,) the least-squares point nearest every optical axis."""
    a = np.zeros((3, 3))
    b = np.zeros(3)
    for cam in cameras:
        o, d = cam.origin, -cam.c2w[:3, 2]
        p = np.eye(3) - np.outer(d, d)
        a += p
        b += p @ o
    return np.linalg.lstsq(a, b, rcond=None)[0]


def camera_bounds(cameras: list[Camera], margin: float = 0.02,
                  near_fraction: float = 0.5) -> Box:
    """The cube centred at `look_at_point` with half side the largest camera distance to it
    times (1 + ``margin``); ``near`` = ``near_fraction`` x the smallest camera distance."""
    if not cameras:
        raise ValueError("bounds: no cameras to derive them from")
    centre = look_at_point(cameras)
    dist = np.array([np.linalg.norm(c.origin - centre) for c in cameras])
    half = float(dist.max()) * (1.0 + margin)
    return Box(tuple(centre - half), tuple(centre + half), near_fraction * float(dist.min()))


def configured_box(values, cameras: list[Camera], near_fraction: float = 0.5) -> Box:
    """A box from 6 numbers (lo x, y, z, hi x, y, z); ``near`` still from the cameras."""
    vals = [float(v) for v in values]
    if len(vals) != 6:
        raise ValueError(f"config.box: expected 6 numbers (lo x y z, hi x y z), got {values!r}")
    centre = look_at_point(cameras)
    near = near_fraction * min(float(np.linalg.norm(c.origin - centre)) for c in cameras)
    try:
        return Box(tuple(vals[:3]), tuple(vals[3:]), near)
    except ValueError as e:
        raise ValueError(f"config.box: {e}") from None
