"""A radiance field for the sphere-on-a-plane scene that trains in minutes on a CPU.

    >>> stats = nerf.train("data/", "nerf.pt", budget_s=180.0, seed=0)
    >>> field = nerf.load_checkpoint("nerf.pt")
    >>> maps = nerf.render_camera(field, camera, k=1)   # rgb, depth, opacity, normal, labels
    >>> grid = nerf.density_grid(field)   # nerf.visibility.DensityGrid: sigma, lo, voxel

Dense density + feature grids (coarse to fine), a tiny view-dependent colour head and
occupancy-based empty-space skipping, trained in torch (on the CPU through the fused numba
kernels of `nerf.fused`). ``render_camera(field, camera,
k)`` returns maps at sub-sample resolution (h*k, w*k): the same as rendering
``camera.scaled(k)``; with the default normals it marches in one numba kernel
(`nerf.geometry_march`, colour and labels included).
"""

from nerf.checkpoint import CheckpointError, load_checkpoint
from nerf.config import ConfigError, NerfConfig
from nerf.data import DatasetError, load_dataset
from nerf.render import render_camera
from nerf.train import train


def density_grid(field, **kwargs):
    """`nerf.visibility.density_grid`: the field's density on its grid points as a
    `nerf.visibility.DensityGrid` (imported on first use: it brings numba)."""
    from nerf.visibility import density_grid as grid

    return grid(field, **kwargs)

__all__ = ["CheckpointError", "ConfigError", "DatasetError", "NerfConfig", "density_grid",
           "load_checkpoint", "load_dataset", "render_camera", "train"]
