"""Relighting any scene from analytic geometry: spheres, the plane and triangle meshes.

- `relight.shapes.exact.render_exact(scene, rays_o, rays_d, k)`: the ``exact`` method for
  every object of the scene (its any-scene sample in the one pixel loop,
  `relight.methods.exact`); `relight.shapes.exact.cast`: first hits only.
- `relight.shapes.bvh`: the triangle BVH and its ray casting. First hits and shadow rays
  against all objects are `relight.intersect`'s; the scene as arrays, `relight.params`.
"""

from __future__ import annotations

import relight.jit  # noqa: F401  (drops stale numba caches of relight/, this package included)
