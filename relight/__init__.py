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

Scenes of several spheres or meshes: ``exact`` with analytic geometry runs
`relight.shapes.exact.render_exact` (BVH ray casting; the single-sphere kernel stays for one
sphere), with depth it takes prior ``none`` only (one material row per object id); ``approx``
and ``stylized`` (sphere-only tricks) and priors ``shapes``/``centre`` refuse them
(ValueError naming ``scene`` or ``prior``).

API: `relight.relight` (contract in `relight.api`), `relight.load_scene`
(= `core.scene.load_scene`), `relight.methods` (registry: ``get``, ``names``, ``register``),
`relight.geometry.parse_geometry` (``analytic``, ``oracle:DIR``, ``nerf:CKPT``; each source
gives ``maps(camera, k, prior)`` once per camera and ``visibility(camera, k, maps, light)``
per light) and the command ``python -m relight`` (`relight.cli`, ``--prior``).

Modules, one idea each: `params` (the scene packed for kernels, the material table by object
id, the geometry modes), `intersect` (ray-sphere, ray-plane, shadow segment), `shading` (the
contract's Lambert + normalised Phong), `tricks` (the 2022 report's view cone, terminator
plane, shadow ellipse), `methods.base` (the one pixel loop, bound to each method's sample
function), `methods.exact`, `methods.approx`, `methods.stylized` (one ``sample`` each),
`methods.store` (accumulate and store a pixel), `geometry` (the sources), `arrays`
(numpy/torch at the edge), `jit` (numba options, cache invalidation).

Speed. Each method is one fused numba kernel over pixels (``prange`` over rows, float32 when
the rays are float32): one read of the rays (and depth), one write of the 13 float32 + 1 byte
of outputs per pixel, no temporaries. At 800 x 800 that is 15.4 MB read + 33.9 MB written,
about 2.1-2.4 ms at this machine's single-thread copy bandwidth (`benchmarks/relight.py`
prints it); the kernels are compute bound instead (about 100 flops and 3 square roots or
divisions per ray, scalar: the branchy per-ray code does not vectorise, and a branch-free
variant that would was slower), 18.7 ms (``exact``) / 18.0 ms (``approx``) of one core per
800 x 800 image. Torch CPU tensors are viewed, not copied; CUDA tensors go through the CPU.
"""

from core.scene import load_scene
from relight import methods
from relight.api import COMPONENTS, OUTPUTS, relight

__all__ = ["COMPONENTS", "OUTPUTS", "load_scene", "methods", "relight"]
