"""A view and light's colours from two relights: what the matrix's colours share.

The contract's shading is linear in an object's albedo rho: ambient = rho A and diffuse =
rho / pi E, while specular, the shadow and the region mask do not depend on rho at all
(DESIGN.md "Shading model"; `relight.shading.shade`). A method whose every sub-sample is that
shading (`relight.methods` ``albedo_linear``: ``exact`` and ``approx``; not ``stylized``,
whose flat colour goes through the sRGB curve) gives, for object o's albedo a per channel,

    ambient(a) = ambient(0) + a (ambient(1) - ambient(0)),  diffuse alike,
    composite = ambient + diffuse + specular (summed in that order, as the kernels store it),

with ambient(0) and ambient(1) the images relit with o's albedo 0 and 1: the box average over
a pixel's sub-samples is linear too, so a pixel that mixes o and the plane is exact as well.
The matrix relights a view and light's colours as those two images (`Basis`) and composes
each colour from them: two relights where there were four. The composed image equals the
direct relight to rounding (relative 1e-15; the plane's pixels, where the difference is 0,
bit for bit): ``tests/test_colour_basis.py``. `Basis.compose` writes the three images in one
compiled pass over the pixels' rows on the kernel threads (`core.threads.over_rows`), the same
bits as numpy's five passes in half their time (13.5 against 26 ms at 800 x 800).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from core.conditions import recolour, resolve
from core.scene import Scene
from core.threads import over_rows

Albedo = tuple[float, float, float]


def basis_scenes(scene: Scene, obj: int | str | None) -> tuple[Scene, Scene]:
    """``scene`` with object ``obj``'s albedo 0 and 1 (every channel)."""
    return recolour(scene, obj, (0.0, 0.0, 0.0)), recolour(scene, obj, (1.0, 1.0, 1.0))


def carries(scene: Scene, obj: int | str | None, albedo: Albedo) -> bool:
    """True if ``scene``'s object ``obj`` has ``albedo`` (the colour is composable there)."""
    try:
        have = resolve(scene, obj).shape.albedo
    except ValueError:
        return False
    return tuple(float(x) for x in have) == tuple(float(x) for x in albedo)


@njit(nogil=True, cache=True)
def _compose(sa, za, sd, zd, sp, a0, a1, a2, amb, dif, com):
    """amb = sa a + za, dif = sd a + zd, com = (amb + dif) + sp, per channel; (h, w, 3) each
    (no fastmath: each product and sum rounded as numpy rounds it)."""
    h, w, _ = sa.shape
    for i in range(h):
        for j in range(w):
            x0 = sa[i, j, 0] * a0 + za[i, j, 0]
            x1 = sa[i, j, 1] * a1 + za[i, j, 1]
            x2 = sa[i, j, 2] * a2 + za[i, j, 2]
            y0 = sd[i, j, 0] * a0 + zd[i, j, 0]
            y1 = sd[i, j, 1] * a1 + zd[i, j, 1]
            y2 = sd[i, j, 2] * a2 + zd[i, j, 2]
            amb[i, j, 0], amb[i, j, 1], amb[i, j, 2] = x0, x1, x2
            dif[i, j, 0], dif[i, j, 1], dif[i, j, 2] = y0, y1, y2
            com[i, j, 0] = (x0 + y0) + sp[i, j, 0]
            com[i, j, 1] = (x1 + y1) + sp[i, j, 1]
            com[i, j, 2] = (x2 + y2) + sp[i, j, 2]


@dataclass
class Basis:
    """The two relights of one case's view and light: ``zero`` (the object's albedo 0: every
    component but the composite, the mask included) and the differences ``ambient`` and
    ``diffuse`` of the albedo-1 relight from it; ``seconds``: one relight call's wall time
    (what relighting one image of the case costs)."""

    zero: dict[str, np.ndarray]
    ambient: np.ndarray
    diffuse: np.ndarray
    seconds: float

    @classmethod
    def of(cls, zero: dict[str, np.ndarray], one: dict[str, np.ndarray],
           seconds: float) -> Basis:
        """From the relights at albedo 0 and 1 ({component: (h, w[, 3])}, `relight`'s); the
        arrays it keeps are read-only, as every composed image shares them."""
        # C-contiguous, as the compiled compose reads them; the composite is composed anew
        zero = {c: np.ascontiguousarray(v) for c, v in zero.items() if c != "composite"}
        b = cls(zero, np.subtract(one["ambient"], zero["ambient"]),
                np.subtract(one["diffuse"], zero["diffuse"]), seconds)
        for a in (*b.zero.values(), b.ambient, b.diffuse):
            a.flags.writeable = False
        return b

    def compose(self, albedo: Albedo) -> dict[str, np.ndarray]:
        """The image relit with the object's albedo ``albedo`` (module docstring); the
        colour components are (h, w, 3), as `relight` and the backend return them."""
        z = self.zero
        a = np.asarray(albedo, dtype=z["ambient"].dtype)
        parts = (self.ambient, z["ambient"], self.diffuse, z["diffuse"], z["specular"])
        amb, dif, com = (np.empty_like(parts[0]) for _ in range(3))
        over_rows(_compose, amb.shape[0], (*parts, *a.tolist(), amb, dif, com),
                  (1, 1, 1, 1, 1, 0, 0, 0, 1, 1, 1))
        return {"ambient": amb, "diffuse": dif, "specular": z["specular"], "composite": com,
                "shadow": z["shadow"], "mask": z["mask"]}
