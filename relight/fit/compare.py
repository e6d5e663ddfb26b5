"""How far a recovered scene is from the true one: parameter errors and relit PSNR.

`recovery_errors(fit, truth)`: absolute errors in world units for the shapes (centre: the
Euclidean distance; radius; plane height; extent) and the light position, the largest
per-channel absolute error of each albedo, and relative errors (largest over channels) of the
ambient, k_s and N. `relit_psnr(fit, truth, cameras, edit)`: composite PSNR (dB, display
values: sRGB-encoded, clipped, data range 1; `core.metrics.psnr`, inf where equal) per camera
of the edited fitted scene, relit in closed form from analytic geometry, against Mitsuba's
render of the edited true scene.
"""

from __future__ import annotations

import numpy as np

from core.imageio import srgb_encode
from core.metrics import psnr
from core.scene import Scene


def _rel(a, b) -> float:
    a, b = np.atleast_1d(np.asarray(a, float)), np.atleast_1d(np.asarray(b, float))
    return float(np.max(np.abs(a - b) / np.maximum(np.abs(b), 1e-12)))


def recovery_errors(fit: Scene, truth: Scene) -> dict[str, float]:
    """Named errors (module docstring)."""
    f, t = fit, truth
    out = {"centre": float(np.linalg.norm(np.subtract(f.sphere.center, t.sphere.center))),
           "radius": abs(f.sphere.radius - t.sphere.radius),
           "height": abs(f.plane.height - t.plane.height),
           "extent": abs(f.plane.extent - t.plane.extent)}
    for i, ch in enumerate("rgb"):
        out[f"albedo_sphere_{ch}"] = abs(f.sphere.albedo[i] - t.sphere.albedo[i])
    for i, ch in enumerate("rgb"):
        out[f"albedo_plane_{ch}"] = abs(f.plane.albedo[i] - t.plane.albedo[i])
    out["light"] = float(np.linalg.norm(np.subtract(f.light.position, t.light.position)))
    out["ambient_rel"] = _rel(f.ambient.radiance, t.ambient.radiance)
    out["specular_rel"] = _rel(f.sphere.specular, t.sphere.specular)
    out["shininess_rel"] = _rel(f.sphere.shininess, t.sphere.shininess)
    return out


def relit_psnr(fit: Scene, truth: Scene, cameras, edit: dict, k: int = 3,
               renderer=None) -> list[float]:
    """Per-camera composite PSNR (dB) of ``fit.replace(**edit)`` against the truth's."""
    import relight
    from reference.renderer import ReferenceRenderer

    t = truth.replace(**edit)
    r = renderer or ReferenceRenderer(t)
    r.set_scene(t)
    out = []
    for cam in cameras:
        ref = r.render(cam, k=k, components=("composite",))["composite"]
        o, d = cam.rays(k)
        got = relight.relight(fit.replace(**edit), o, d, supersample=k)["composite"]
        out.append(psnr(srgb_encode(ref), srgb_encode(got), data_range=1.0))
    return out
