"""``relight(scene, rays_o, rays_d, ...)``: the library's one entry point (DESIGN.md contract).

Shapes: rays_o, rays_d (..., 3) (rays_o may be anything that broadcasts, e.g. one (3,)
camera centre); depth, opacity (...). With ``supersample = k`` the rays are (h*k, w*k, 3)
sub-sample rays (``Camera.rays(k)``) and every output is the box average over each pixel's
k x k sub-samples, (h, w, ...). Components: ``ambient``, ``diffuse``, ``specular``,
``composite`` (..., 3), ``shadow`` (...) and the region ``mask`` (...) uint8, 0 none,
1 sphere, 2 plane, of the sub-sample at (k//2, k//2) in each pixel: for odd k that is the
pixel-centre ray, like the reference's AOVs; for even k it is the sub-sample just below and
right of the centre.

Kinds and dtypes: numpy in, numpy out; torch in, torch out on the input's device (a CPU
tensor's memory is shared, nothing is copied; another device round-trips through the CPU).
float64 rays compute and return float64; anything else computes and returns float32.
``rays_d`` need not be unit length (it is normalised); depth is the Euclidean distance along
the unit ray, 0 where nothing was hit. Depth and opacity are checked (finite, depth >= 0);
rays are not checked for NaN (that would be one more pass over the largest input): a NaN ray
gives unspecified, but no crashing, output for its pixel.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from core.scene import Scene
from relight import methods
from relight.arrays import Kind, to_numpy

COMPONENTS = ("ambient", "diffuse", "specular", "composite", "shadow")
OUTPUTS = (*COMPONENTS, "mask")


def allocate(h: int, w: int, dtype) -> dict[str, np.ndarray]:
    """Uninitialised outputs for an (h, w) image: four (h, w, 3), shadow (h, w), mask uint8."""
    out = {c: np.empty((h, w, 3), dtype) for c in COMPONENTS[:4]}
    out["shadow"] = np.empty((h, w), dtype)
    out["mask"] = np.empty((h, w), np.uint8)
    return out


def _check_k(k: Any) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"supersample: expected a positive integer, got {k!r}")
    return int(k)


def _prepare(rays_o, rays_d, depth, opacity, k: int):
    """Validated numpy views: (o, d, depth, opacity, lead shape, kind)."""
    d, kind = to_numpy(rays_d, "rays_d")
    o, _ = to_numpy(rays_o, "rays_o")
    if d.ndim < 1 or d.shape[-1] != 3:
        raise ValueError(f"rays_d: expected shape (..., 3), got {d.shape}")
    try:
        o = np.broadcast_to(o, d.shape)
    except ValueError:
        raise ValueError(f"rays_o: shape {o.shape} does not broadcast to rays_d's "
                         f"{d.shape}; expected (..., 3) like rays_d") from None
    dtype = np.float64 if d.dtype == np.float64 else np.float32
    lead = d.shape[:-1]
    if k > 1:
        if d.ndim != 3 or d.shape[0] % k or d.shape[1] % k:
            raise ValueError(f"rays_d: with supersample={k} expected (h*{k}, w*{k}, 3) "
                             f"sub-sample rays, got {d.shape}")
    maps = []
    for name, a in (("depth", depth), ("opacity", opacity)):
        if a is None:
            maps.append(None)
            continue
        a, _ = to_numpy(a, name)
        if a.shape != lead:
            raise ValueError(f"{name}: expected shape {lead} (rays_d's without the last "
                             f"axis), got {a.shape}")
        a = np.ascontiguousarray(a, dtype=dtype)
        if not np.isfinite(a).all():
            raise ValueError(f"{name}: expected finite values, found NaN or inf")
        maps.append(a)
    dep, opa = maps
    if dep is None and opa is not None:
        raise ValueError("opacity: given without depth; pass depth too, or neither "
                         "(analytic geometry)")
    if dep is not None and dep.min(initial=0.0) < 0.0:
        raise ValueError("depth: expected distances >= 0 (0 where nothing was hit)")
    # one memory layout (C-contiguous) per dtype: one compiled kernel variant each
    o = np.ascontiguousarray(o, dtype=dtype)
    d = np.ascontiguousarray(d, dtype=dtype)
    if d.ndim != 3:  # any (..., 3) batch becomes one row of rays
        o, d = o.reshape(1, -1, 3), d.reshape(1, -1, 3)
        dep = None if dep is None else dep.reshape(1, -1)
        opa = None if opa is None else opa.reshape(1, -1)
    return o, d, dep, opa, lead, kind


def relight(scene: Scene, rays_o, rays_d, *, depth=None, opacity=None,
            method: str = "exact", supersample: int = 1) -> dict[str, Any]:
    """Shade rays of ``scene`` with ``method``; returns the components (module docstring).

    ``depth`` (and optionally ``opacity``) supply geometry (oracle or NeRF); without them the
    geometry is the exact intersection with the known shapes. Raises ValueError, naming the
    argument, for a wrong scene, method, shape, supersample or non-finite/negative depth.
    """
    if not isinstance(scene, Scene):
        raise ValueError(f"scene: expected a core.scene.Scene (see relight.load_scene), "
                         f"got {type(scene).__name__}")
    m = methods.get(method)
    k = _check_k(supersample)
    o, d, dep, opa, lead, kind = _prepare(rays_o, rays_d, depth, opacity, k)
    h, w = d.shape[0] // k, d.shape[1] // k
    out = allocate(h, w, d.dtype)
    m.run(scene, o, d, dep, opa, k, out)
    if k == 1 and len(lead) != 2:
        out = {c: a.reshape((*lead, *a.shape[2:])) for c, a in out.items()}
    return {c: kind.wrap(a) for c, a in out.items()}


__all__ = ["COMPONENTS", "OUTPUTS", "Kind", "allocate", "relight"]
