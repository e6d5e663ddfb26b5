"""`validation.colour_basis`: a colour composed from two relights is the direct relight."""

from __future__ import annotations

import numpy as np
import pytest
from fake_pipeline import FakeBackend, _without_timing, fake_config

import relight
from core.cameras import Camera, look_at
from core.conditions import recolour
from core.scene import Scene
from relight import methods
from validation.colour_basis import Basis, basis_scenes, carries
from validation.pipeline import run

ALBEDOS = [(0.8, 0.7, 0.05), (0.1, 0.25, 0.8), (0.9, 0.9, 0.9)]


def _geometry(scene: Scene, o: np.ndarray, d: np.ndarray) -> dict[str, np.ndarray]:
    """The scene's own depth, normals and labels at the rays (ray-sphere, ray-plane), and
    a visibility that varies: prior ``none``'s inputs, made without a NeRF."""
    c, r = np.asarray(scene.sphere.center), scene.sphere.radius
    oc = o - c
    b = np.einsum("...i,...i", oc, d)
    disc = b * b - (np.einsum("...i,...i", oc, oc) - r * r)
    ts = np.where(disc > 0, -b - np.sqrt(np.maximum(disc, 0.0)), np.inf)
    tp = np.where(d[..., 2] < 0, (scene.plane.height - o[..., 2]) / d[..., 2], np.inf)
    sphere = ts < tp
    depth = np.where(sphere, ts, tp)
    hit = np.isfinite(depth)
    depth = np.where(hit, depth, 0.0)
    p = o + depth[..., None] * d
    normal = np.where(sphere[..., None], (p - c) / r, np.array([0.0, 0.0, 1.0]))
    labels = np.where(hit, np.where(sphere, 1, 2), 0).astype(np.uint8)
    vis = np.clip(0.5 + 0.5 * np.sin(7.0 * p[..., 0]), 0.0, 1.0)
    return {"depth": depth, "opacity": hit.astype(np.float64), "normal": normal,
            "labels": labels, "visibility": np.where(hit, vis, 1.0)}


CASES = [("exact", "shapes", False), ("exact", "shapes", True), ("exact", "centre", True),
         ("exact", "none", True), ("approx", "shapes", False), ("approx", "shapes", True)]


@pytest.mark.parametrize("method,prior,with_depth", CASES)
def test_composed_colours_are_the_direct_relight(method, prior, with_depth):
    scene = Scene().replace(light_position=(1.5, -1.0, 2.5))
    cam = Camera(look_at((3.0, -2.0, 2.2)), 24, 20)
    k = 2
    o, d = cam.rays(k)
    geo = _geometry(scene, o, d)
    kw = {} if not with_depth else (
        geo if prior == "none" else {"depth": geo["depth"], "opacity": geo["opacity"]})

    def shade(sc):
        return relight.relight(sc, o, d, method=method, prior=prior, supersample=k, **kw)

    assert methods.get(method).albedo_linear
    zero, one = basis_scenes(scene, None)
    basis = Basis.of(shade(zero), shade(one), 0.0)
    for albedo in ALBEDOS:
        want = shade(recolour(scene, None, albedo))
        got = basis.compose(albedo)
        assert set(got) == set(want)
        for c in ("specular", "shadow", "mask"):
            assert np.array_equal(got[c], want[c]), c
        for c in ("ambient", "diffuse", "composite"):
            np.testing.assert_allclose(got[c], want[c], rtol=1e-14, atol=1e-16, err_msg=c)
        assert (want["mask"] == 1).any() and (want["mask"] == 2).any()
        assert (want["diffuse"][..., 0] > 0).any()


def test_the_report_look_is_not_linear_and_is_not_composed():
    """The twin: ``stylized`` puts the flat colour through the sRGB curve; composing its
    images from albedo 0 and 1 is visibly wrong, and the method says it is not linear."""
    scene = Scene()
    cam = Camera(look_at((3.0, -2.0, 2.2)), 24, 20)
    o, d = cam.rays(1)

    def shade(sc):
        return relight.relight(sc, o, d, method="stylized")

    assert not methods.get("stylized").albedo_linear
    zero, one = basis_scenes(scene, None)
    got = Basis.of(shade(zero), shade(one), 0.0).compose(ALBEDOS[0])
    want = shade(recolour(scene, None, ALBEDOS[0]))
    assert np.abs(got["diffuse"] - want["diffuse"]).max() > 0.05


def test_carries_names_the_scenes_that_take_the_colour():
    scene = recolour(Scene(), None, ALBEDOS[1])
    assert carries(scene, None, ALBEDOS[1]) and carries(scene, 1, ALBEDOS[1])
    assert not carries(scene, None, ALBEDOS[0])
    assert not carries(scene, 7, ALBEDOS[1])  # no such object


class Counting(FakeBackend):
    """The fake, counting its relight calls."""

    def __init__(self) -> None:
        super().__init__()
        self.relights = 0

    def relight(self, *a, **kw):
        self.relights += 1
        out = super().relight(*a, **kw)
        out.pop("depth")
        return out


class LinearFake(Counting):
    """The fake's images are linear in the sphere's albedo too: say so, so the matrix
    composes its colours."""

    def albedo_linear(self, method: str) -> bool:
        return method in ("exact", "approx")


def test_the_matrix_composes_its_colours_to_the_same_metrics(tmp_path):
    """Three colours a view and light: the composed run writes the direct run's metrics
    (to 1e-9 relative in PSNR, SSIM and error) with two relights, not three, of each linear
    case of a view and light."""
    cfg = fake_config(tmp_path, sweeps=False, colours=[
        {"name": f"c{i}", "albedo": list(a)} for i, a in enumerate(ALBEDOS)])
    direct, composed = Counting(), LinearFake()
    run(cfg, tmp_path / "direct", backend=direct, progress=False, log=lambda m: None)
    run(cfg, tmp_path / "composed", backend=composed, progress=False, log=lambda m: None)
    a, b = _without_timing(tmp_path / "direct"), _without_timing(tmp_path / "composed")
    assert len(a) == len(b) > 100
    for ra, rb in zip(a, b, strict=True):
        for key, va in ra.items():
            vb = rb[key]
            try:
                fa, fb = float(va), float(vb)
            except ValueError:
                assert va == vb, key
                continue
            assert fa == fb or abs(fa - fb) <= 1e-9 * max(1.0, abs(fa)), (key, va, vb)
    cells = len({(r["light"], r["colour"], r["view"]) for r in a})
    linear = len({(r["method"], r["geometry"], r["prior"]) for r in a
                  if r["method"] in ("exact", "approx")})
    assert linear > 0
    saved = cells * linear - cells // len(ALBEDOS) * 2 * linear
    assert composed.relights == direct.relights - saved


def test_the_compiled_compose_is_numpys_arithmetic_bit_for_bit():
    rng = np.random.default_rng(1)
    h, w = 37, 23
    zero = {c: rng.random((h, w, 3)) for c in ("ambient", "diffuse", "specular", "composite")}
    zero["shadow"], zero["mask"] = rng.random((h, w)), np.zeros((h, w), np.uint8)
    one = {c: v + rng.random(v.shape) for c, v in zero.items()}
    basis = Basis.of(zero, one, 0.0)
    a = np.array(ALBEDOS[0])
    got = basis.compose(ALBEDOS[0])
    amb = (one["ambient"] - zero["ambient"]) * a + zero["ambient"]
    dif = (one["diffuse"] - zero["diffuse"]) * a + zero["diffuse"]
    assert np.array_equal(got["ambient"], amb) and np.array_equal(got["diffuse"], dif)
    assert np.array_equal(got["composite"], (amb + dif) + zero["specular"])
    # the twin: the other order of the composite's sum is not always the same bits
    assert not np.array_equal(got["composite"], amb + (dif + zero["specular"]))
