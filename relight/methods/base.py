"""What a relighting method is: one compiled kernel behind one signature.

A method shades (H*k, W*k) sub-sample rays into (H, W) box-averaged components. Its
``kernel`` (any k) and ``kernel1`` (k = 1) have the signatures of `relight.methods.exact`'s;
``params(scene, dtype, rays_d)`` packs the scene (plus whatever the method precomputes, e.g.
the shadow ellipse) into the flat array the kernels read; ``domain_warnings(scene)`` says,
one line each, where the scene leaves the method's validity domain (empty: valid). Output
is always finite, valid or not.
The packed scene reaches the kernel as a tuple: its values are then plain registers to LLVM,
never reloaded after the kernel's stores (an array could alias the outputs).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from core.scene import Scene
from relight.params import INV_SAMPLES


@dataclass(frozen=True)
class KernelMethod:
    name: str
    kernel: Callable[..., None]  # any k
    kernel1: Callable[..., None]  # k = 1 (no accumulation; compiled only if used)
    params: Callable[[Scene, type, np.ndarray], np.ndarray]
    domain_warnings: Callable[[Scene], list[str]]
    summary: str = ""

    def run(self, scene: Scene, o: np.ndarray, d: np.ndarray, depth: np.ndarray | None,
            opacity: np.ndarray | None, k: int, out: dict[str, np.ndarray]) -> None:
        """Fill ``out`` (the arrays of `relight.api.allocate`) in place.

        o, d: (H*k, W*k, 3) C-contiguous, one float dtype; depth, opacity: (H*k, W*k)
        C-contiguous of that dtype, or None (no opacity: 1 wherever depth > 0).
        """
        prm = self.params(scene, d.dtype, d)
        prm[INV_SAMPLES] = 1.0 / (k * k)
        dummy = np.zeros((1, 1), d.dtype)
        dep = dummy if depth is None else depth
        opa = dummy if opacity is None else opacity
        outs = (out["ambient"], out["diffuse"], out["specular"], out["composite"],
                out["shadow"], out["mask"])
        flags = (depth is not None, opacity is not None)
        if k == 1:
            self.kernel1(o, d, dep, opa, *flags, tuple(prm), *outs)
        else:
            self.kernel(o, d, dep, opa, *flags, k, tuple(prm), *outs)
