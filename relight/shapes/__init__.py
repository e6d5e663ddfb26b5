"""Relighting any scene from analytic geometry: spheres, the plane and triangle meshes.

- `relight.shapes.exact.render_exact(scene, rays_o, rays_d, k)`: the ``exact`` method for
  every object of the scene (closed-form spheres with mutual shadows, meshes by exact ray
  casting); one compiled kernel for every scene.
- `relight.shapes.bvh`: the triangle BVH and its ray casting; `relight.shapes.trace`: first
  hits and shadow rays against all objects; `relight.shapes.pack`: the scene as arrays.
"""

from __future__ import annotations

import relight.jit  # noqa: F401  (drops stale numba caches of relight/, this package included)
