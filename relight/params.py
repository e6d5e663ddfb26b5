"""The scene packed into one flat array, the form the shading kernels read.

Kernels are compiled once per dtype; the scene travels as data (``pack(scene, dtype)``),
so changing the light or a colour never recompiles. Index names below are the layout.
"""

from __future__ import annotations

import numpy as np

from core.scene import Scene

# sphere
CX, CY, CZ, R = 0, 1, 2, 3
SR, SG, SB = 4, 5, 6  # sphere albedo rho
KS, NS = 7, 8  # Phong weight k_s and exponent N
# plane
PH, PE = 9, 10  # height and half side extent
PR, PG, PB = 11, 12, 13  # plane albedo
# light and ambient
LX, LY, LZ = 14, 15, 16
IR, IG, IB = 17, 18, 19  # radiant intensity I
AR, AG, AB = 20, 21, 22  # ambient radiance A
# constants every kernel needs, stored in the kernel's dtype so float32 math stays float32
ZERO, ONE, HALF, TWO, INV_PI, PHONG = 23, 24, 25, 26, 27, 28  # PHONG = k_s (N+2)/(2 pi)
EPS = 29  # smallest positive ray distance accepted as a hit
INV_SAMPLES = 30  # 1/k^2, set per call by the method runner
UNIT_TOL = 31  # |d|^2 within this of 1 counts as unit length (skips a sqrt and a division)
N_BASE = 32


def pack(scene: Scene, dtype=np.float32, extra: np.ndarray | None = None) -> np.ndarray:
    """(N_BASE + len(extra),) array of ``dtype`` holding the scene; ``extra`` is appended."""
    sp, pl, li, am = scene.sphere, scene.plane, scene.light, scene.ambient
    base = [*sp.center, sp.radius, *sp.albedo, sp.specular, sp.shininess,
            pl.height, pl.extent, *pl.albedo,
            *li.position, *li.intensity, *am.radiance,
            0.0, 1.0, 0.5, 2.0, 1.0 / np.pi, sp.specular * (sp.shininess + 2.0) / (2.0 * np.pi),
            1e-6, 1.0, 1e-6 if np.dtype(dtype) == np.float32 else 1e-12]
    assert len(base) == N_BASE
    vals = np.asarray(base, dtype=np.float64)
    if extra is not None:
        vals = np.concatenate([vals, np.asarray(extra, dtype=np.float64)])
    return vals.astype(dtype)
