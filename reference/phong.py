"""A normalised Phong BSDF for Mitsuba 3 (a Python plugin, ``type = "normalised_phong"``).

The lobe of the contract (``docs/DESIGN.md``, "The shading model")::

    f(wi, wo) = rho / pi  +  k_s (N + 2) / (2 pi) * max(0, r . wi)^N

with ``wi`` towards the camera, ``wo`` towards the light and ``r = reflect(wo)`` the mirror
direction of the light about the normal (``r = 2 (n.l) n - l``). ``eval`` returns
``f * cos(theta_o)``, as Mitsuba's BSDFs do, and is zero below the surface on either side.

Two components, so an integrator can ask for one lobe with a `mitsuba.BSDFContext`:
component 0 is ``DiffuseReflection`` (rho / pi), component 1 ``GlossyReflection`` (the Phong
lobe). ``eval_diffuse_reflectance`` returns rho (what Mitsuba's ``albedo`` AOV reads).

Parameters (all exposed to `mitsuba.traverse` and kept opaque, so changing them with
``params.update()`` never recompiles a kernel): ``reflectance`` (rho, RGB in [0, 1]),
``specular`` (k_s >= 0), ``shininess`` (N >= 1).
"""

from __future__ import annotations

import math

from core.mitsuba_env import import_drjit, import_mitsuba

mi = import_mitsuba()
dr = import_drjit()

PLUGIN_NAME = "normalised_phong"


def _colour(props, name: str, default: tuple[float, float, float]) -> tuple[float, ...]:
    if name not in props:
        return tuple(default)
    v = props[name]
    vals = [float(v)] * 3 if isinstance(v, (int, float)) else [float(x) for x in v]
    if len(vals) != 3 or not all(math.isfinite(x) and x >= 0.0 for x in vals):
        raise ValueError(f"{PLUGIN_NAME}.{name}: expected 3 finite values >= 0, got {vals}")
    return tuple(vals)


def _number(props, name: str, default: float, lo: float) -> float:
    v = float(props[name]) if name in props else default
    if not math.isfinite(v) or v < lo:
        raise ValueError(f"{PLUGIN_NAME}.{name}: expected a finite number >= {lo:g}, got {v}")
    return v


class NormalisedPhong(mi.BSDF):
    """Lambertian + normalised Phong lobe (see the module docstring)."""

    def __init__(self, props: mi.Properties) -> None:
        mi.BSDF.__init__(self, props)
        self.reflectance = mi.Color3f(*_colour(props, "reflectance", (0.5, 0.5, 0.5)))
        self.specular = mi.Float(_number(props, "specular", 0.0, 0.0))
        self.shininess = mi.Float(_number(props, "shininess", 1.0, 1.0))
        dr.make_opaque(self.reflectance, self.specular, self.shininess)
        diffuse = mi.BSDFFlags.DiffuseReflection | mi.BSDFFlags.FrontSide
        glossy = mi.BSDFFlags.GlossyReflection | mi.BSDFFlags.FrontSide
        self.m_components = [diffuse, glossy]
        self.m_flags = diffuse | glossy

    # -- lobes --------------------------------------------------------------------------------
    def _lobes(self, ctx, si, wo, active):
        """Diffuse and glossy parts of f * cos(theta_o), each masked by ``ctx``."""
        cos_i = mi.Frame3f.cos_theta(si.wi)
        cos_o = mi.Frame3f.cos_theta(wo)
        active = active & (cos_i > 0.0) & (cos_o > 0.0)
        zero = mi.Color3f(0.0)
        diffuse, glossy = zero, zero
        if ctx.is_enabled(mi.BSDFFlags.DiffuseReflection, 0):
            diffuse = self.reflectance * (dr.inv_pi * cos_o)
        if ctx.is_enabled(mi.BSDFFlags.GlossyReflection, 1):
            r_dot_v = dr.maximum(dr.dot(mi.reflect(wo), si.wi), 0.0)
            norm = self.specular * (self.shininess + 2.0) * (0.5 * dr.inv_pi)
            glossy = mi.Color3f(norm * dr.power(r_dot_v, self.shininess) * cos_o)
        return dr.select(active, diffuse, zero), dr.select(active, glossy, zero), active

    def eval(self, ctx, si, wo, active=True):
        diffuse, glossy, _ = self._lobes(ctx, si, wo, active)
        return diffuse + glossy

    def pdf(self, ctx, si, wo, active=True):
        cos_i = mi.Frame3f.cos_theta(si.wi)
        p = mi.warp.square_to_cosine_hemisphere_pdf(wo)
        return dr.select(active & (cos_i > 0.0), p, 0.0)

    def eval_pdf(self, ctx, si, wo, active=True):
        return self.eval(ctx, si, wo, active), self.pdf(ctx, si, wo, active)

    def sample(self, ctx, si, sample1, sample2, active=True):
        """Cosine-weighted hemisphere sampling; weight = f cos / pdf."""
        wo = mi.warp.square_to_cosine_hemisphere(sample2)
        bs = mi.BSDFSample3f()
        bs.wo = wo
        bs.pdf = mi.warp.square_to_cosine_hemisphere_pdf(wo)
        bs.eta = 1.0
        bs.sampled_type = mi.UInt32(+mi.BSDFFlags.DiffuseReflection)
        bs.sampled_component = mi.UInt32(0)
        value = self.eval(ctx, si, wo, active)
        ok = active & (bs.pdf > 0.0) & (mi.Frame3f.cos_theta(si.wi) > 0.0)
        return bs, dr.select(ok, value / dr.maximum(bs.pdf, 1e-12), mi.Color3f(0.0))

    def eval_diffuse_reflectance(self, si, active=True):
        return mi.Color3f(self.reflectance)

    # -- parameters ---------------------------------------------------------------------------
    def traverse(self, callback) -> None:
        callback.put("reflectance", self.reflectance, mi.ParamFlags.Differentiable)
        callback.put("specular", self.specular, mi.ParamFlags.Differentiable)
        callback.put("shininess", self.shininess, mi.ParamFlags.Differentiable)

    def parameters_changed(self, keys) -> None:
        # Opaque: the values live in memory, so the next render reuses the compiled kernel.
        dr.make_opaque(self.reflectance, self.specular, self.shininess)

    def to_string(self) -> str:
        return (f"NormalisedPhong[reflectance={self.reflectance}, specular={self.specular}, "
                f"shininess={self.shininess}]")


mi.register_bsdf(PLUGIN_NAME, lambda props: NormalisedPhong(props))
