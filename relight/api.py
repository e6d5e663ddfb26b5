"""``relight(scene, rays_o, rays_d, ...)``: the library's one entry point (DESIGN.md contract).

Shapes: rays_o, rays_d (..., 3) (rays_o may be anything that broadcasts, e.g. one (3,)
camera centre); depth, opacity, visibility (...), normal (..., 3), labels (...) (integer
object ids; uint8 is what a NeRF label head gives). With ``supersample = k`` the rays (and
every per-ray input) are at the (h*k, w*k) sub-samples (``Camera.rays(k)``) and every output
is the box average over each pixel's k x k sub-samples, (h, w, ...). Components:
``ambient``, ``diffuse``, ``specular``, ``composite`` (..., 3), ``shadow`` (...) and the
region ``mask`` (...) uint8, 0 none, 1 sphere, 2 plane (with prior ``none``: the given
label), of the sub-sample at (k//2, k//2) in each pixel: for odd k that is the pixel-centre
ray, like the reference's AOVs; for even k it is the sub-sample just below and right of the
centre.

Kinds and dtypes: numpy in, numpy out; torch in, torch out on the input's device (a CPU
tensor's memory is shared, nothing is copied; another device round-trips through the CPU).
float64 rays compute and return float64; anything else computes and returns float32.
``rays_d`` need not be unit length (it is normalised); depth is the Euclidean distance along
the unit ray, 0 where nothing was hit. Per-ray inputs are checked (finite, depth >= 0,
visibility in [0, 1], labels ids of the scene's objects); rays are not checked for NaN (that
would be one more pass over the largest input): a NaN ray gives unspecified, but no
crashing, output for its pixel.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from core.scene import Scene
from relight import methods
from relight.arrays import Kind, to_numpy
from relight.checks import finite_range
from relight.params import ANALYTIC, PRIORS, n_labels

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


def _map(a, name: str, want: tuple, dtype) -> tuple[np.ndarray, float, float]:
    """(a per-ray input as C-contiguous ``dtype``, its min, its max), checked for shape and
    finiteness (of the values the kernel gets, in one pass: `relight.checks`)."""
    a, _ = to_numpy(a, name)
    if a.shape != want:
        what = "rays_d's" if name == "normal" else "rays_d's without the last axis"
        raise ValueError(f"{name}: expected shape {want} ({what}), got {a.shape}")
    a = np.ascontiguousarray(a, dtype=dtype)
    ok, lo, hi = finite_range(a)
    if not ok:
        raise ValueError(f"{name}: expected finite values, found NaN or inf")
    return a, lo, hi


def _labels(a, want: tuple, n_labels: int) -> np.ndarray:
    """Object ids (DESIGN.md: 0 nothing, 1 sphere, 2 plane, ...) as C-contiguous uint8."""
    a, _ = to_numpy(a, "labels")
    if a.shape != want:
        raise ValueError(f"labels: expected shape {want} (rays_d's without the last axis), "
                         f"got {a.shape}")
    if a.size and a.dtype.kind not in "biu" and (not np.isfinite(a).all()
                                                 or np.any(a != np.round(a))):
        raise ValueError("labels: expected integer object ids")
    if a.size and (a.min() < 0 or a.max() >= n_labels):
        raise ValueError(f"labels: object id {int(a.max() if a.max() >= n_labels else a.min())}"
                         f" is not in the scene (ids 0 nothing .. {n_labels - 1})")
    return np.ascontiguousarray(a, dtype=np.uint8)


def _prepare(rays_o, rays_d, maps: dict, k: int, labels: int):
    """Validated numpy views: (o, d, maps, lead shape, kind); ``maps`` holds the given
    per-ray inputs by name (depth, opacity, visibility (...), normal (..., 3), labels, ids
    below ``labels``)."""
    d, kind = to_numpy(rays_d, "rays_d")
    o, _ = to_numpy(rays_o, "rays_o")
    if d.ndim < 1 or d.shape[-1] != 3:
        raise ValueError(f"rays_d: expected shape (..., 3), got {d.shape}")
    try:
        full = np.broadcast_to(o, d.shape)
    except ValueError:
        raise ValueError(f"rays_o: shape {o.shape} does not broadcast to rays_d's "
                         f"{d.shape}; expected (..., 3) like rays_d") from None
    dtype = np.float64 if d.dtype == np.float64 else np.float32
    lead = d.shape[:-1]
    if k > 1:
        if d.ndim != 3 or d.shape[0] % k or d.shape[1] % k:
            raise ValueError(f"rays_d: with supersample={k} expected (h*{k}, w*{k}, 3) "
                             f"sub-sample rays, got {d.shape}")
    out, ranges = {}, {}
    for name, a in maps.items():
        if a is None:
            continue
        if name == "labels":
            out[name] = _labels(a, lead, labels)
        else:
            out[name], *ranges[name] = _map(a, name, d.shape if name == "normal" else lead,
                                            dtype)
    if "depth" in out and ranges["depth"][0] < 0.0:
        raise ValueError("depth: expected distances >= 0 (0 where nothing was hit)")
    if "visibility" in out and (ranges["visibility"][0] < 0.0
                                or ranges["visibility"][1] > 1.0):
        raise ValueError("visibility: expected values in [0, 1] (a transmittance)")
    # one memory layout (C-contiguous) per dtype: one compiled kernel variant each; one
    # origin for every ray (a pinhole camera's) stays one (1, 1, 3) origin, which the kernels
    # read for each ray instead of a grid of copies
    one = o.size == 3 and o.shape[-1] == 3  # (3,), (1, 3), (1, 1, 3): one point
    o = np.ascontiguousarray(o.reshape(1, 1, 3) if one else full, dtype=dtype)
    d = np.ascontiguousarray(d, dtype=dtype)
    if d.ndim != 3:  # any (..., 3) batch becomes one row of rays
        d = d.reshape(1, -1, 3)
        o = o if o.shape[:2] == (1, 1) else o.reshape(1, -1, 3)
        out = {n: a.reshape(1, -1, *a.shape[len(lead):]) for n, a in out.items()}
    return o, d, out, lead, kind


PRIOR_INPUTS = ("normal", "labels", "visibility")


def _mode(method, prior: Any, maps: dict) -> int:
    """The geometry mode for ``prior`` given which inputs came; ValueError naming the one
    that is wrong or missing."""
    if not isinstance(prior, str) or prior not in PRIORS:
        raise ValueError(f"prior: unknown prior {prior!r}; expected one of "
                         f"{', '.join(PRIORS)}")
    if maps.get("depth") is None:
        if maps.get("opacity") is not None:
            raise ValueError("opacity: given without depth; pass depth too, or neither "
                             "(analytic geometry)")
        if prior != "shapes":
            raise ValueError(f"prior: {prior!r} applies to geometry from depth (oracle, "
                             f"nerf); without depth the known shapes are intersected exactly")
    elif prior not in method.priors:
        raise ValueError(f"prior: method {method.name!r} implements {', '.join(method.priors)}"
                         f" only (it takes its geometry from its own tricks)")
    for name in PRIOR_INPUTS:
        given = maps.get(name) is not None
        if prior == "none" and maps.get("depth") is not None and not given:
            raise ValueError(f"{name}: prior 'none' needs the source's {name} (it takes "
                             f"nothing about shape from the scene file)")
        if given and (prior != "none" or maps.get("depth") is None):
            raise ValueError(f"{name}: used only with depth and prior 'none' (got prior "
                             f"{prior!r}{'' if maps.get('depth') is not None else ', no depth'})")
    return ANALYTIC if maps.get("depth") is None else PRIORS[prior]


def relight(scene: Scene, rays_o, rays_d, *, depth=None, opacity=None, normal=None,
            labels=None, visibility=None, method: str = "exact", prior: str = "shapes",
            supersample: int = 1) -> dict[str, Any]:
    """Shade rays of ``scene`` with ``method``; returns the components (module docstring).

    ``depth`` (and optionally ``opacity``) supply geometry (oracle or NeRF); without them the
    geometry is the exact intersection with the known shapes. With depth, ``prior`` says
    what the method takes from the scene file's shapes (DESIGN.md "Methods"): ``shapes``
    (snap onto them), ``centre`` (the depth point, the sphere's centre for its normal, the
    sphere for the shadow ray) or ``none``, which needs ``normal`` (..., 3), ``labels`` (...)
    object ids and ``visibility`` (...) in [0, 1] from the source. Raises ValueError, naming
    the argument, for a wrong scene (``approx`` and ``stylized`` take one sphere only; on
    other scenes ``exact`` takes analytic geometry or prior ``none``), method, prior, shape,
    supersample, a missing or superfluous prior input, or non-finite/out-of-range values.
    """
    if not isinstance(scene, Scene):
        raise ValueError(f"scene: expected a core.scene.Scene (see relight.load_scene), "
                         f"got {type(scene).__name__}")
    m = methods.get(method)
    k = _check_k(supersample)
    given = {"depth": depth, "opacity": opacity, "normal": normal, "labels": labels,
             "visibility": visibility}
    mode = _mode(m, prior, given)
    m.check_scene(scene, prior, depth is not None)
    o, d, maps, lead, kind = _prepare(rays_o, rays_d, given, k, n_labels(scene))
    h, w = d.shape[0] // k, d.shape[1] // k
    out = allocate(h, w, d.dtype)
    m.run(scene, o, d, maps, mode, k, out)
    if k == 1 and len(lead) != 2:
        out = {c: a.reshape((*lead, *a.shape[2:])) for c, a in out.items()}
    return {c: kind.wrap(a) for c, a in out.items()}


__all__ = ["COMPONENTS", "OUTPUTS", "PRIOR_INPUTS", "Kind", "allocate", "relight"]
