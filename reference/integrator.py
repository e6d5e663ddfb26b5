"""One-pass Mitsuba integrator for every ground-truth component (``type = "components"``).

Per camera ray, with Mitsuba's own machinery only:

* one ``scene.ray_intersect`` (Mitsuba's ray tracer) for the hit, its normal and shape;
* one ``scene.sample_emitter_direction`` (the point light: direction, and ``I / d^2``);
* one ``scene.ray_test`` towards the light (the shadow ray, visibility V);
* the hit's BSDF ``eval`` twice, with a diffuse-only and a glossy-only `BSDFContext`.

This is exactly the arithmetic of Mitsuba's ``direct`` integrator with
``emitter_samples = 1, bsdf_samples = 0`` for a delta light (``f * cos * I / d^2 * V``), split
into lobes; ``tests/test_reference_integrator.py`` checks it against ``direct`` itself.

The main output is ``diffuse + specular`` (what ``direct`` returns). AOVs (`aov_layout`)::

    albedo   (3)  bsdf.eval_diffuse_reflectance (rho), 0 where nothing is hit
    diffuse  (3)  rho / pi * E
    specular (3)  k_s (N + 2) / (2 pi) max(0, r.v)^N * E
    shadow   (1)  1 where the ray hits and is lit (V = 1 and n.l > 0), else 0
    depth    (1)  ``si.t`` (from the ray origin, which Mitsuba's camera puts on the near
                  plane: the caller adds ``near_clip / cos``), 0 where nothing is hit
    normal   (3)  the shading normal (``si.sh_frame.n``: a sphere's or the plane's own
                  normal, a mesh's interpolated vertex normal), 0 where nothing is hit
    mask     (1)  0 none, else the id registered for the shape hit (`set_objects`: 1 the
                  first sphere, 2 the plane, 3, ... the others); with only `set_sphere`,
                  1 that sphere and 2 anything else

Property ``outputs``: ``"all"`` (default), ``"shading"`` (albedo to shadow) or ``"geometry"``
(depth, normal, mask: no light sample, no shadow ray). Supersampled with a box filter the
AOVs are box averages of the sub-samples, so ``shadow`` becomes the fraction of lit
sub-samples; geometry should be read at one sample per pixel.
"""

from __future__ import annotations

from core.mitsuba_env import import_drjit, import_mitsuba

mi = import_mitsuba()
dr = import_drjit()

PLUGIN_NAME = "components"

SHADING_AOVS = {"albedo": 3, "diffuse": 3, "specular": 3, "shadow": 1}
GEOMETRY_AOVS = {"depth": 1, "normal": 3, "mask": 1}
OUTPUTS = {"all": {**SHADING_AOVS, **GEOMETRY_AOVS}, "shading": SHADING_AOVS,
           "geometry": GEOMETRY_AOVS}


def aov_layout(outputs: str = "all") -> dict[str, slice]:
    """Channel slices of the developed film: the main RGB (``direct``) first, then the AOVs.

    >>> aov_layout("geometry")
    {'direct': slice(0, 3, None), 'depth': slice(3, 4, None), 'normal': slice(4, 7, None), \
'mask': slice(7, 8, None)}
    """
    if outputs not in OUTPUTS:
        raise ValueError(f"{PLUGIN_NAME}.outputs: expected one of {', '.join(OUTPUTS)}, "
                         f"got {outputs!r}")
    layout, start = {"direct": slice(0, 3)}, 3
    for name, n in OUTPUTS[outputs].items():
        layout[name] = slice(start, start + n)
        start += n
    return layout


def _channel_names(outputs: str) -> list[str]:
    names = []
    for name, n in OUTPUTS[outputs].items():
        names += [name] if n == 1 else [f"{name}.{c}" for c in ("R", "G", "B")[:n]]
    return names


class ComponentIntegrator(mi.SamplingIntegrator):
    """Ambient (albedo), diffuse, specular, shadow and geometry in one pass."""

    def __init__(self, props: mi.Properties) -> None:
        mi.SamplingIntegrator.__init__(self, props)
        self.outputs = str(props["outputs"]) if "outputs" in props else "all"
        aov_layout(self.outputs)  # validates
        self.sphere_id = None  # set by `set_sphere`; the mask's 1
        self.object_ids: list[tuple[object, float]] = []  # set by `set_objects`

    def set_sphere(self, shape) -> None:
        """Remember which shape of the scene is the sphere (for ``mask``)."""
        self.sphere_id = dr.reinterpret_array(mi.UInt32, mi.ShapePtr(shape))
        dr.make_opaque(self.sphere_id)

    def set_objects(self, shapes: dict[int, object]) -> None:
        """Object id -> Mitsuba shape, for ``mask`` (ids in `core.scene.Scene.objects`)."""
        self.object_ids = []
        for oid, shape in sorted(shapes.items()):
            ptr = dr.reinterpret_array(mi.UInt32, mi.ShapePtr(shape))
            dr.make_opaque(ptr)
            self.object_ids.append((ptr, float(oid)))

    def aov_names(self) -> list[str]:
        return _channel_names(self.outputs)

    def sample(self, scene, sampler, ray, medium=None, active=True):
        si = scene.ray_intersect(mi.Ray3f(ray), active)
        hit = active & si.is_valid()
        zero = mi.Color3f(0.0)
        aovs, direct = [], zero
        if self.outputs in ("all", "shading"):
            direct, shading = self._shading(scene, sampler, si, hit)
            aovs += shading
        if self.outputs in ("all", "geometry"):
            aovs += self._geometry(si, hit)
        return mi.Spectrum(direct), hit, aovs

    def _shading(self, scene, sampler, si, hit):
        bsdf = si.bsdf()
        # The light: Mitsuba samples it (direction, distance, weight I / d^2).
        ds, em_weight = scene.sample_emitter_direction(si, sampler.next_2d(hit), False, hit)
        visible = hit & ~scene.ray_test(si.spawn_ray_to(ds.p), hit)
        wo = si.to_local(ds.d)

        ctx_d = mi.BSDFContext(mi.TransportMode.Radiance, +mi.BSDFFlags.DiffuseReflection)
        ctx_g = mi.BSDFContext(mi.TransportMode.Radiance, +mi.BSDFFlags.GlossyReflection)
        zero = mi.Color3f(0.0)
        diffuse = dr.select(visible, bsdf.eval(ctx_d, si, wo, visible) * em_weight, zero)
        specular = dr.select(visible, bsdf.eval(ctx_g, si, wo, visible) * em_weight, zero)
        albedo = dr.select(hit, bsdf.eval_diffuse_reflectance(si, hit), zero)
        lit = visible & (dr.dot(si.sh_frame.n, ds.d) > 0.0)
        aovs = [albedo.x, albedo.y, albedo.z, diffuse.x, diffuse.y, diffuse.z,
                specular.x, specular.y, specular.z, dr.select(lit, mi.Float(1.0), 0.0)]
        return diffuse + specular, aovs

    def _geometry(self, si, hit):
        n = dr.select(hit, si.sh_frame.n, mi.Vector3f(0.0))
        if self.object_ids:
            shape = dr.reinterpret_array(mi.UInt32, si.shape)
            mask = mi.Float(0.0)
            for ptr, oid in self.object_ids:
                mask = dr.select(shape == ptr, mi.Float(oid), mask)
            mask = dr.select(hit, mask, 0.0)
        elif self.sphere_id is None:
            mask = dr.select(hit, mi.Float(2.0), 0.0)
        else:
            is_sphere = dr.reinterpret_array(mi.UInt32, si.shape) == self.sphere_id
            mask = dr.select(hit, dr.select(is_sphere, mi.Float(1.0), 2.0), 0.0)
        return [dr.select(hit, si.t, 0.0), n.x, n.y, n.z, mask]

    def to_string(self) -> str:
        return f"ComponentIntegrator[outputs={self.outputs}]"


mi.register_integrator(PLUGIN_NAME, lambda props: ComponentIntegrator(props))
