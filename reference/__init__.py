"""Mitsuba 3 ground truth for the sphere-on-a-plane scene (see ``docs/DESIGN.md``).

Modules, one idea each:

- `reference.mitsuba_scene`: the one place a `core.scene.Scene` / `core.cameras.Camera`
  becomes a Mitsuba scene / sensor (and the `traverse` keys of what changes cheaply).
- `reference.phong`: the ``normalised_phong`` BSDF plugin (Lambertian + normalised Phong).
- `reference.integrator`: the ``components`` integrator: albedo, diffuse, specular, shadow,
  depth, normal, mask from one intersection, one light sample and one shadow ray.
- `reference.renderer`: `ReferenceRenderer` (``render``, ``set_scene``, ``render_direct``).
- `reference.dataset`, `reference.writers`, `reference.cli`: files on disk and
  ``python -m reference render|dataset``.

Importing this package does not import Mitsuba; the modules above (but `reference.dataset`,
`reference.writers` and `reference.cli`) do.
"""
