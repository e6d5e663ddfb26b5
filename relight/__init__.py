"""Analytic relighting of the sphere-on-a-plane scene, and of any scene with ``exact``.

    >>> import relight
    >>> scene = relight.load_scene("scenes/default.toml")
    >>> rays_o, rays_d = camera.rays(3)                       # (h*3, w*3, 3)
    >>> out = relight.relight(scene, rays_o, rays_d, method="exact", supersample=3)
    >>> out["composite"].shape                                # (h, w, 3)
    >>> relight.methods.get("approx").domain_warnings(scene)  # [] inside its domain
    >>> relight.relight(scene, o, d, depth=depth, prior="centre")  # depth point, known centre
    >>> relight.relight(scene, o, d, depth=depth, prior="none", normal=n, labels=ids,
    ...                 visibility=transmittance)                # nothing from the shapes

Several spheres or meshes: ``exact`` runs its any-scene sample (BVH ray casting; also
`relight.shapes.exact.render_exact`) on analytic geometry, and prior ``none`` only on depth;
``approx``, ``stylized`` and priors ``shapes``/``centre`` refuse them (ValueError).

API: `relight.relight` (contract in `relight.api`), `relight.load_scene`, `relight.methods`
(registry: ``get``, ``names``, ``register``), `relight.geometry.parse_geometry` (``analytic``,
``oracle:DIR``, ``nerf:CKPT``) and the command ``python -m relight`` (`relight.cli`).

Modules: `params` (the scene packed), `intersect` (every ray test), `shapes` (the mesh BVH),
`shading` (Lambert + normalised Phong), `tricks` (the 2022 report's), `methods` (the one
pixel loop, each method's ``sample``), `geometry`, `arrays`, `jit` (numba options, caching).
Each method is one fused, compute-bound numba kernel (evidence: ``python -m benchmarks.relight``).
"""

from core.scene import load_scene
from relight import methods
from relight.api import COMPONENTS, OUTPUTS, relight

__all__ = ["COMPONENTS", "OUTPUTS", "load_scene", "methods", "relight"]
