"""Analytic relighting of the sphere-on-a-plane scene (issue 3).

    >>> import relight
    >>> scene = relight.load_scene("scenes/default.toml")
    >>> rays_o, rays_d = camera.rays(3)
    >>> out = relight.relight(scene, rays_o, rays_d, method="exact", supersample=3)
    >>> out["composite"].shape   # (h, w, 3)
    >>> relight.methods.get("approx").domain_warnings(scene)   # [] inside its domain

Methods (`relight.methods`): ``exact``, ``approx``, ``stylized``. Geometry sources
(`relight.geometry`): ``analytic``, ``oracle:DIR``, ``nerf:CKPT``.
"""

from core.scene import load_scene
from relight import methods
from relight.api import COMPONENTS, OUTPUTS, relight

__all__ = ["COMPONENTS", "OUTPUTS", "load_scene", "methods", "relight"]
