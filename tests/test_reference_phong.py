"""The normalised Phong BSDF plugin (`reference.phong`) against its closed form.

Expected values: the lobe of ``docs/DESIGN.md``, f cos = (rho / pi + k_s (N + 2)/(2 pi)
max(0, r.v)^N) cos(theta_o) with r the mirror direction of the light direction, written out
in numpy here; and the normalisation of the lobe: at normal incidence
int (N + 2)/(2 pi) cos^N(theta) cos(theta) d omega = 1, so the glossy albedo is k_s.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from core.mitsuba_env import import_drjit, import_mitsuba

RHO, KS, N = (0.8, 0.7, 0.05), 0.4, 20.0


@pytest.fixture(scope="module")
def mi():
    m = import_mitsuba()
    import reference.phong  # noqa: F401  (registers the plugin)

    return m


def make_bsdf(mi, **kw):
    return mi.load_dict({"type": "normalised_phong", "reflectance": mi.ScalarColor3f(*RHO),
                         "specular": KS, "shininess": N, **kw})


def local_si(mi, wi):
    si = import_drjit().zeros(mi.SurfaceInteraction3f)
    si.wi = wi
    si.sh_frame = mi.Frame3f(mi.Vector3f(0, 0, 1))
    return si


def unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def directions():
    rng = np.random.default_rng(3)
    wi = unit(rng.normal(size=(64, 3)) * [1, 1, 0.5] + [0, 0, 0.6])
    wo = unit(rng.normal(size=(64, 3)) * [1, 1, 0.5] + [0, 0, 0.6])
    return wi, wo


def closed_form(wi, wo):
    """(n, 3) f cos: the diffuse and glossy parts, zero unless both are above the surface."""
    r = wo * [-1.0, -1.0, 1.0]  # reflect about n = z: r = 2 (n.l) n - l
    rv = np.maximum(np.sum(r * wi, axis=-1), 0.0)
    up = (wi[:, 2] > 0) & (wo[:, 2] > 0)
    cos_o = np.where(up, wo[:, 2], 0.0)
    diffuse = np.asarray(RHO) / np.pi * cos_o[:, None]
    glossy = (KS * (N + 2) / (2 * np.pi) * rv**N * cos_o)[:, None] * np.ones(3)
    return diffuse, glossy


def vec(mi, a):
    return mi.Vector3f(*(a[:, i].astype(np.float32) for i in range(3)))


def test_eval_matches_the_lobe_and_splits_by_component(mi):
    bsdf = make_bsdf(mi)
    wi, wo = directions()
    si = local_si(mi, vec(mi, wi))
    diffuse, glossy = closed_form(wi, wo)
    ctx = mi.BSDFContext()
    ctx_d = mi.BSDFContext(mi.TransportMode.Radiance, +mi.BSDFFlags.DiffuseReflection)
    ctx_g = mi.BSDFContext(mi.TransportMode.Radiance, +mi.BSDFFlags.GlossyReflection)
    for c, expected in ((ctx, diffuse + glossy), (ctx_d, diffuse), (ctx_g, glossy)):
        got = np.stack([np.array(x) for x in bsdf.eval(c, si, vec(mi, wo))], axis=-1)
        np.testing.assert_allclose(got, expected, rtol=2e-5, atol=1e-7)
    assert np.any(glossy > 0.1) and np.any((wi[:, 2] < 0) | (wo[:, 2] < 0))


def test_glossy_albedo_at_normal_incidence_is_ks(mi):
    bsdf = make_bsdf(mi)
    # midpoint quadrature of the hemisphere, d omega = sin(theta) dtheta dphi
    nt, nphi = 4000, 8
    theta = (np.arange(nt) + 0.5) * (0.5 * np.pi / nt)
    phi = (np.arange(nphi) + 0.5) * (2 * np.pi / nphi)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    wo = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], -1).reshape(-1, 3)
    w = (np.sin(t) * (0.5 * np.pi / nt) * (2 * np.pi / nphi)).ravel()
    si = local_si(mi, mi.Vector3f(0.0, 0.0, 1.0))
    ctx_g = mi.BSDFContext(mi.TransportMode.Radiance, +mi.BSDFFlags.GlossyReflection)
    f = np.array(bsdf.eval(ctx_g, si, vec(mi, wo)))[0]
    assert math.isclose(float(np.sum(f * w)), KS, rel_tol=1e-4)


def test_albedo_sample_and_parameters(mi):
    dr = import_drjit()
    bsdf = make_bsdf(mi)
    wi, _ = directions()
    si = local_si(mi, vec(mi, wi))
    np.testing.assert_allclose(np.array(bsdf.eval_diffuse_reflectance(si)).T[0], RHO, rtol=1e-6)
    # sample(): weight = eval / pdf of the direction it drew
    rng = np.random.default_rng(0)
    u = mi.Point2f(*(rng.random(64).astype(np.float32) for _ in range(2)))
    bs, weight = bsdf.sample(mi.BSDFContext(), si, mi.Float(0.5), u)
    value = bsdf.eval(mi.BSDFContext(), si, bs.wo)
    pdf = bsdf.pdf(mi.BSDFContext(), si, bs.wo)
    ok = np.array(pdf) > 0
    np.testing.assert_allclose(np.array(weight * pdf)[:, ok], np.array(value)[:, ok],
                               rtol=1e-4, atol=1e-7)
    params = mi.traverse(bsdf)
    assert set(params.keys()) >= {"reflectance", "specular", "shininess"}
    params["specular"] = dr.opaque(mi.Float, 0.0)
    params.update()
    ctx_g = mi.BSDFContext(mi.TransportMode.Radiance, +mi.BSDFFlags.GlossyReflection)
    assert np.all(np.array(bsdf.eval(ctx_g, si, si.wi)) == 0.0)


@pytest.mark.parametrize(("key", "value"), [("shininess", 0.5), ("specular", -1.0)])
def test_bad_parameter_names_it(mi, key, value):
    with pytest.raises(Exception, match=f"normalised_phong.{key}: expected a finite number"):
        make_bsdf(mi, **{key: value})
