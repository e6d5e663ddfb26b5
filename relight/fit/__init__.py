"""The scene recovered from a NeRF and its RGBA training images (``python -m relight fit``).

    >>> from relight.fit import fit_scene, provider
    >>> res = fit_scene("DATA", provider("nerf:model.pt"), intensity=(8, 8, 8))
    >>> open("fit.toml", "w").write(res.scene.to_toml())

Pipeline, one module each: `views` (RGBA PNG -> linear radiance over black, alpha),
`geometry` (where surface points come from: the NeRF's depth, normals and labels, or the
dataset's extras as a control), `samples` (fully covered pixels away from silhouettes),
`shapes` (robust sphere and plane fits, the plane's extent), `light` (coarse-to-fine search
of the light position), `model` (the DESIGN.md shading model in torch, at sub-samples),
`solve` (albedo, ambient, light, k_s and N by L-BFGS on a Huber loss; degenerate captures),
`scene` (`fit_scene`), `cli`, `synthetic` (an RGBA dataset of a known scene, for checks).
Errors are `FitError` (a ValueError) with one line naming the field.
"""

from relight.fit.errors import FitError
from relight.fit.geometry import DatasetExtras, NerfMaps, provider
from relight.fit.scene import DEFAULT_INTENSITY, FitResult, fit_scene

__all__ = ["DEFAULT_INTENSITY", "DatasetExtras", "FitError", "FitResult", "NerfMaps",
           "fit_scene", "provider"]
