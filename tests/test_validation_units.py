"""Unit tests of the harness's pieces: the matrix config, the metrics, the store, the cache.

Expected values are closed forms: a constant error e in display space has MSE e^2 and PSNR
-20 log10(e) (data_range 1); identical images have SSIM 1; the sRGB encoding of 0.5 is
1.055 * 0.5^(1/2.4) - 0.055 = 0.735357 (IEC 61966-2-1).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from core.scene import load_scene
from validation.cases import light_cases, other_cases
from validation.config import (
    ConfigError,
    config_from_dict,
    load_config,
    load_preset,
    preset_names,
)
from validation.metrics import display, measure, pooled_psnr, region_masks
from validation.store import Cache, JsonStore, load_npz, save_npz, verify

ROOT = Path(__file__).resolve().parent.parent


# -- config ---------------------------------------------------------------------------------
def test_presets_load_and_full_meets_its_size():
    assert set(preset_names()) >= {"quick", "full"}
    quick, full = load_preset("quick"), load_preset("full")
    assert quick.methods == ("exact", "approx", "stylized")
    assert quick.geometries == ("analytic", "oracle", "nerf", "nerf+depth")
    assert quick.training.steps and full.training.steps  # a fixed step count
    assert quick.speed.truth_spp >= 256 and full.speed.truth_spp >= 256
    assert full.resolution == 800 and len(full.colours) == 4 and full.views == 8
    positions = {lt.position for lt in full.lights}
    assert len(positions) >= 8 and {(0.0, 0.0, 5.0), (0.0, 2.5, 1.5)} <= positions
    base = load_scene(full.scene_path())
    lights, invalid = light_cases(full, base)
    n_valid = len(lights) + len(list(other_cases(full, base)))
    assert n_valid >= 500  # at least 500 valid swept configurations (651 now)
    assert full.sweeps.nerf_budgets_s and not quick.sweeps.nerf_budgets_s


@pytest.mark.parametrize(("data", "message"), [
    ({"matrix": {"colour": 1}}, r"^matrix.colour: unknown key; expected one of scene, "),
    ({"matrx": {}}, r"^matrx: unknown section; expected one of matrix, lights"),
    ({"matrix": {"resolution": "100"}}, r"^matrix.resolution: expected an integer, got '100'"),
    ({"matrix": {"resolution": 4}}, r"^matrix.resolution: expected an integer in \[8, 4096\]"),
    ({"matrix": {"methods": ["exact", "magic"]}},
     r"^matrix.methods\[1\]: unknown value 'magic'; expected one of exact, approx, stylized"),
    ({"lights": [{"name": "a", "position": [0.0, 1.0]}]},
     r"^lights\[0\].position: expected a list of 3 numbers"),
    ({"lights": [{"name": "a", "position": [0.0, float("nan"), 1.0]}]},
     r"^lights\[0\].position\[1\]: expected a finite number, got nan"),
    ({"colours": [{"name": "a", "albedo": [0.5, -0.1, 0.5]}]},
     r"^colours\[0\].albedo\[1\]: expected a number >= 0, got -0.1"),
    ({"colours": [{"name": "a", "albedo": [0.5, 0.5, 0.5], "gloss": 1}]},
     r"^colours\[0\].gloss: unknown key"),
    ({"speed": {"spp": [1, 3]}}, r"^speed.spp\[1\]: expected a perfect square"),
    ({"sweeps": {"distance": {"logspace": [1, 2, 3]}}},
     r"^sweeps.distance: expected a list of numbers or a table with one key"),
    ({"sweeps": {"distance": [0.5]}}, r"^sweeps.distance\[0\]: expected a number >= 1"),
    ({"training": {"budget_s": 0.5}}, r"^training.budget_s: expected 0 \(no time limit"),
    ({"matrix": {"priors": ["snap"]}}, r"^matrix.priors\[0\]: unknown value 'snap'"),
    ({"matrix": {"geometries": ["nerf+dept"]}}, r"^matrix.geometries\[0\]: unknown value"),
    ({"training": {"nerf": {"ress": 3}}}, r"^training.nerf.ress: unknown key"),
    ({"training": {"nerf": {"res": 3}}}, r"^training.nerf.res: expected an integer >= 16"),
    ({"training": {"steps": 0}}, r"^training.steps: expected an integer >= 1"),
    ({"speed": {"truth_spp": 64}}, r"^speed.truth_spp: expected an integer in \[256, 4096\]"),
])
def test_bad_config_is_refused_naming_the_field(data, message):
    with pytest.raises(ConfigError, match=message):
        config_from_dict(data)


def test_number_list_forms():
    cfg = config_from_dict({"sweeps": {"distance": {"geomspace": [1.0, 100.0, 3]},
                                       "elevation_deg": {"linspace": [90.0, 0.0, 4]}}})
    assert cfg.sweeps.distance == pytest.approx((1.0, 10.0, 100.0))
    assert cfg.sweeps.elevation_deg == pytest.approx((90.0, 60.0, 30.0, 0.0))


def test_config_file_errors(tmp_path):
    with pytest.raises(ConfigError, match=r"^config: file not found: "):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[matrix\nresolution = 3")
    with pytest.raises(ConfigError, match=r"^config: malformed TOML in "):
        load_config(bad)
    with pytest.raises(ConfigError, match=r"^preset: unknown preset 'huge'; expected one of"):
        load_preset("huge")


# -- metrics --------------------------------------------------------------------------------
def test_srgb_display_value():
    assert display(np.array([0.5]), "composite")[0] == pytest.approx(0.735357, abs=1e-6)
    assert display(np.array([0.5]), "shadow")[0] == 0.5  # shadow is compared as it is


def test_psnr_ssim_closed_forms_per_region():
    h, w = 16, 20
    mask = np.zeros((h, w))  # sphere and plane 8 columns apart: SSIM's 7x7 window
    mask[:, :6] = 1          # around a sphere pixel never reaches the plane's error
    mask[:, 14:] = 2
    truth = {"shadow": np.full((h, w), 0.5)}
    test = {"shadow": truth["shadow"].copy()}
    test["shadow"][mask == 2] += 0.1  # error only on the plane
    got = {m.region: m for m in measure(truth, test, mask, ("shadow",))}
    assert got["sphere"].psnr == math.inf and got["sphere"].ssim == pytest.approx(1.0)
    assert got["plane"].psnr == pytest.approx(20.0)  # -20 log10(0.1)
    n_plane, n_all = (mask == 2).sum(), mask.size
    assert got["all"].psnr == pytest.approx(-10 * math.log10(0.01 * n_plane / n_all))
    assert got["plane"].max_abs_err == pytest.approx(0.1)
    assert got["all"].nonfinite == 0


def test_nonfinite_pixels_are_counted_per_region():
    mask = np.ones((8, 8))
    mask[:, 4:] = 2
    truth = {"composite": np.full((8, 8, 3), 0.2)}
    test = {"composite": truth["composite"].copy()}
    test["composite"][0, 0, 1] = np.nan
    test["composite"][1, 5, :] = np.inf
    got = {m.region: m for m in measure(truth, test, mask, ("composite",))}
    assert (got["all"].nonfinite, got["sphere"].nonfinite, got["plane"].nonfinite) == (2, 1, 1)
    assert math.isfinite(got["all"].psnr)


def test_region_masks_and_pooling():
    r = region_masks(np.array([[0, 1], [2, 2]]))
    assert r["all"].sum() == 4 and r["sphere"].sum() == 1 and r["plane"].sum() == 2
    assert pooled_psnr([0.0, 0.02]) == pytest.approx(20.0)  # mean MSE 0.01
    assert pooled_psnr([0.0, 0.0]) == math.inf
    with pytest.raises(ValueError, match=r"^mask: expected shape \(h, w\)"):
        region_masks(np.zeros((2, 2, 3)))


# -- store and cache ------------------------------------------------------------------------
def test_store_round_trip_and_run_key(tmp_path):
    s = JsonStore(tmp_path, "key1")
    s.save("cell", {"psnr": math.inf, "x": [1.0, math.nan]})
    back = s.load("cell")
    assert back["psnr"] == math.inf and math.isnan(back["x"][1])
    assert JsonStore(tmp_path, "key2").load("cell") is None
    (tmp_path / "broken.json").write_text('{"run_key": "key1", "da')
    assert s.load("broken") is None
    save_npz(tmp_path / "g.npz", "key1", depth=np.arange(4.0))
    assert load_npz(tmp_path / "g.npz", "key1")["depth"].tolist() == [0, 1, 2, 3]
    assert load_npz(tmp_path / "g.npz", "key2") is None


def test_cache_builds_once_verifies_and_rebuilds_corruption(tmp_path):
    calls = []

    def build(folder):
        calls.append(folder)
        (folder / "a.bin").write_bytes(b"payload")

    c = Cache(tmp_path)
    e1 = c.get_or_build("kind", {"x": 1}, build)
    e2 = c.get_or_build("kind", {"x": 1}, build)
    assert e1 == e2 and len(calls) == 1 and verify(e1)
    (e1 / "a.bin").write_bytes(b"payloaX")
    assert not verify(e1)
    c.get_or_build("kind", {"x": 1}, build)
    assert len(calls) == 2 and verify(e1)
    (e1 / "extra").write_text("x")  # an unexpected file also fails verification
    assert not verify(e1)


def test_failed_build_leaves_no_entry(tmp_path):
    def build(folder):
        (folder / "half").write_bytes(b"x")
        raise RuntimeError("killed")

    c = Cache(tmp_path)
    with pytest.raises(RuntimeError):
        c.get_or_build("kind", {"x": 2}, build)
    assert not c.path("kind", {"x": 2}).exists()
    assert list((tmp_path / "kind").iterdir()) == []


def test_warmup_child_reports_why_it_failed():
    from validation.backend import RealBackend
    from validation.executors import start_warm_up, wait_warm_up

    children = start_warm_up(RealBackend(progress=False), ("magic",))
    assert len(children) == 2  # relight's kernels; the metrics' and the NeRF's
    why = wait_warm_up(children)
    assert why is not None and why.startswith("ValueError: method: unknown method")
    # both refuse the method before they compile anything
    assert all(c.proc.exitcode == 1 for c in children)


def test_warm_up_parts_are_checked():
    from validation.backend import compile_kernels

    with pytest.raises(ValueError, match="parts: unknown"):
        compile_kernels(["exact"], parts=("relight", "metric"))


def test_largest_resolution_covers_the_sweeps_only_when_they_run():
    from dataclasses import replace

    from validation.config import MatrixConfig, Sweeps

    cfg = MatrixConfig(resolution=100, sweeps=Sweeps(resolution=48, resolutions=(32.0, 300.0)))
    assert cfg.largest_resolution() == 300
    assert replace(cfg, sweeps=replace(cfg.sweeps, enabled=False)).largest_resolution() == 100


def test_metric_warm_up_compiles_threaded_kernels_only_for_big_images(monkeypatch):
    """Below the threads' threshold only the serial variants are compiled: the sizes
    `measure` is called at follow the run's largest image."""
    import validation.metrics
    from validation.metrics import compile_kernels as compile_metric_kernels

    sizes = []
    monkeypatch.setattr(validation.metrics, "measure",
                        lambda truth, *a, **k: sizes.append(truth["shadow"].shape[0]))
    compile_metric_kernels(100)
    assert sizes == [16]
    sizes.clear()
    compile_metric_kernels(150)  # 22,500 pixels, but an RGB image's digest is 67,500 words
    assert sizes == [16, 256]
    sizes.clear()
    compile_metric_kernels(256)
    assert sizes == [16, 256]
    sizes.clear()
    compile_metric_kernels()
    assert sizes == [16, 256]


def _build_slowly(root: str, log: str, lock: bool = True) -> str:
    import os
    import time

    def build(folder):
        with open(log, "a") as f:
            f.write(f"{os.getpid()}\n")
        time.sleep(0.5)
        (folder / "a.bin").write_bytes(b"payload")
    c = Cache(root)
    if lock:
        return str(c.get_or_build("kind", {"x": 3}, build))
    try:  # no lock: racing builders may also trip over each other's renames
        return str(c._build("kind", {"x": 3}, c.path("kind", {"x": 3}), build))
    except OSError as e:
        return f"failed: {e}"


@pytest.mark.slow
def test_concurrent_builds_of_one_key_build_once(tmp_path):
    """Four processes ask for one entry at once: one builds it, the others wait for it."""
    import multiprocessing as mp

    log = tmp_path / "builds.log"
    with mp.get_context("spawn").Pool(4) as pool:
        entries = pool.starmap(_build_slowly, [(str(tmp_path / "c"), str(log))] * 4)
    assert len(set(entries)) == 1 and verify(Path(entries[0]))
    assert len(log.read_text().split()) == 1
    # the twin: the same four without the key's lock each build their own
    log2 = tmp_path / "unlocked.log"
    with mp.get_context("spawn").Pool(4) as pool:
        pool.starmap(_build_slowly, [(str(tmp_path / "c2"), str(log2), False)] * 4)
    assert len(log2.read_text().split()) > 1


def test_identical_images_are_measured_once_and_agree(monkeypatch):
    import validation.metrics as vm

    calls = []
    real = vm._measure_one
    monkeypatch.setattr(vm, "_measure_one", lambda *a: calls.append(a[0]) or real(*a))
    monkeypatch.setattr(vm, "_MEASURED", vm.OrderedDict())
    mask = np.ones((12, 12))
    truth = {"composite": np.full((12, 12, 3), 0.3)}
    test = {"composite": truth["composite"] + 0.01}
    cache: dict = {}
    a = measure(truth, test, mask, ("composite",), cache)
    b = measure(truth, {"composite": test["composite"].copy()}, mask, ("composite",), cache)
    assert a == b and len(calls) == 1
    # another cell with the same truth bytes: measured before, not again
    c = measure({"composite": truth["composite"].copy()}, test, mask, ("composite",), {})
    assert c == a and len(calls) == 1
    # the twin: another truth, or other regions, is measured afresh
    other = {"composite": truth["composite"] + 0.02}
    assert measure(other, test, mask, ("composite",), {}) != a and len(calls) == 2
    mask2 = mask.copy()
    mask2[:, :6] = 2
    measure(truth, test, mask2, ("composite",), {})
    assert len(calls) == 3


@pytest.mark.parametrize("shape", [(300, 260, 3), (9, 11, 3), (300, 260), (8, 7)])
def test_prepass_equals_the_numpy_expressions(shape):
    """The fused pass is numpy's arithmetic on the display values `encode` gives (whose
    power `tests/test_metrics_kernels.py` holds within 2 ulp of the C library's)."""
    from core.imageio import srgb_encode
    from validation.metrics import display, finite
    from validation.prepass import encode, prepass

    rng = np.random.default_rng(shape[0])
    t = rng.uniform(-0.1, 1.2, shape)
    t[..., :2] = rng.uniform(0, 0.004, t[..., :2].shape)  # the linear part of sRGB
    raw = (t + rng.normal(0, 0.05, shape)).astype(np.float32)
    raw.flat[3], raw.flat[40], raw.flat[-5] = np.nan, np.inf, -np.inf
    for shadow in (False, True):
        t_d = t if shadow else srgb_encode(t)
        assert np.allclose(encode(t, shadow), t_d, rtol=0, atol=4e-16)
        t_d = encode(t, shadow)
        assert np.array_equal(display(t, "shadow" if shadow else "composite"), t_d)
        x_lin, _ = finite(raw)
        x_d = encode(x_lin, shadow)
        sq, err = (t_d - x_d) ** 2, np.abs(t - x_lin)
        bad = ~np.isfinite(raw.astype(np.float64))
        if len(shape) == 3:
            sq, err, bad = sq.mean(axis=-1), err.max(axis=-1), bad.any(axis=-1)
        got = prepass(raw, t, t_d, shadow)
        assert np.array_equal(got[0].reshape(shape), x_d)
        assert np.array_equal(got[1], sq) and np.array_equal(got[2], err)
        assert np.array_equal(got[3], bad)
        # the twin: one value one ulp away is told apart
        nudged = sq.copy()
        nudged.flat[5] = np.nextafter(nudged.flat[5], 2.0)
        assert not np.array_equal(got[1], nudged)


# -- cases: views and geometry errors -------------------------------------------------------
def test_reference_geometry_is_reused_within_a_view_only():
    """The truth's geometry pass, rendered once per view: the same bits as a full render
    for another light and colour; another view, or a moved sphere, renders it anew."""
    from dataclasses import replace

    from core.cameras import hemisphere_views
    from core.scene import Light, load_scene
    from validation.backend import RealBackend
    from validation.cases import matrix_cameras

    b = RealBackend(progress=False)
    cams = matrix_cameras(config_from_dict({"matrix": {"views": 2, "resolution": 24}}),
                          hemisphere_views(100, seed=0))
    base = load_scene(ROOT / "scenes" / "default.toml")
    ref = b.reference(base)
    b.reference_render(ref, base, cams[0], 3)
    moved_light = replace(base, light=Light(position=(1.0, -2.0, 3.0)))
    for scene, cam in ((moved_light, cams[0]), (base, cams[1]),
                       (replace(base, sphere=replace(base.sphere, radius=0.4)), cams[1])):
        got = b.reference_render(ref, scene, cam, 3)
        ref.set_scene(scene)
        want = ref.render(cam, k=3)
        assert list(got) == list(want)
        assert all(np.array_equal(got[n], want[n]) for n in want)
    # the twin: a cached pass from the other view is not this view's
    assert not np.array_equal(b.reference_render(ref, base, cams[0], 3)["depth"],
                              want["depth"])


def test_converted_maps_in_use_outlive_each_lights_visibility():
    """The backend's float64 copies of a view's maps: the ones every case uses stay while each
    light brings new visibility maps (the least recently used go first); a map not used for
    ``CONVERTED_MAX`` conversions is converted again, and a new array is never served an old
    array's copy."""
    from validation.backend import CONVERTED_MAX, RealBackend

    b = RealBackend(progress=False)
    f64 = np.dtype(np.float64)
    maps = [np.full((4, 5), i, np.float32) for i in range(9)]  # a view's, two sources
    first = [b._as(m, f64) for m in maps]
    ones = b._ones((4, 5), f64)
    for light in range(3 * CONVERTED_MAX):
        for _src in range(2):  # each source's visibility of this light, then every case
            vis = np.full((4, 5), 100 + light, np.float32)
            assert np.array_equal(b._as(vis, f64), vis)
        assert all(b._as(m, f64) is c for m, c in zip(maps, first, strict=True))
        assert b._ones((4, 5), f64) is ones
    # twin: a map left unused while CONVERTED_MAX others come is converted anew
    lone = np.zeros((4, 5), np.float32)
    copy = b._as(lone, f64)
    for i in range(CONVERTED_MAX):
        b._as(np.full((4, 5), -i, np.float32), f64)
    assert b._as(lone, f64) is not copy and np.array_equal(b._as(lone, f64), lone)


def test_matrix_views_keep_their_distance_from_training_views():
    from core.cameras import hemisphere_views
    from core.views import view_angles
    from validation.cases import matrix_cameras

    train = hemisphere_views(100, seed=0)
    cfg = config_from_dict({"matrix": {"views": 8, "resolution": 16}})
    cams = matrix_cameras(cfg, train)
    angles = view_angles(cams, train)
    assert len(cams) == 8 and min(angles) >= 5.0
    # the twin: the same stream unfiltered has views closer than 5 degrees
    near = matrix_cameras(config_from_dict({"matrix": {"views": 40, "resolution": 16,
                                                       "min_view_angle_deg": 0.0}}), train)
    assert min(view_angles(near, train)) < 5.0
    with pytest.raises(ValueError, match=r"^matrix.views: only \d+ of \d+ candidate views"):
        matrix_cameras(config_from_dict({"matrix": {"views": 8, "resolution": 16,
                                                    "min_view_angle_deg": 45.0}}), train)


def test_geometry_errors_closed_forms():
    from validation.evaluate import geometry_errors

    d = np.full((6, 6), 4.0)
    d[0] = 0.0  # background row
    up = np.zeros((6, 6, 3))
    up[..., 2] = 1.0
    t = np.radians(10.0)
    tilted = np.zeros((6, 6, 3))
    tilted[..., 0], tilted[..., 2] = np.sin(t), np.cos(t)
    e = geometry_errors(d, up, d * 1.05, np.ones((6, 6)), tilted)
    assert e["normal_deg"] == pytest.approx(10.0)
    assert e["depth_rel"] == pytest.approx(0.05) and e["depth_abs"] == pytest.approx(0.2)
    assert e["foreground"] == pytest.approx(30 / 36)
    same = geometry_errors(d, up, d, np.ones((6, 6)), up)
    assert same["normal_deg"] == pytest.approx(0.0, abs=1e-6) and same["depth_abs"] == 0.0


def test_variants_and_nerf_options():
    from validation.cases import variants

    cfg = config_from_dict({"matrix": {"priors": ["shapes", "centre", "none"]},
                            "training": {"steps": 500, "depth_weight": 0.2}})
    vs = variants(cfg)
    assert ("exact", "analytic", "shapes") in vs and ("exact", "analytic", "centre") not in vs
    assert ("exact", "oracle", "centre") in vs and ("exact", "oracle", "none") not in vs
    assert ("exact", "nerf", "none") in vs and ("approx", "nerf", "centre") not in vs
    assert cfg.training.nerf_options("nerf") == {"steps": 500, "depth_weight": 0.0}
    assert cfg.training.nerf_options("nerf+depth") == {"steps": 500, "depth_weight": 0.2}


@pytest.mark.parametrize(("argv", "message"), [
    (["--workers", "-1"], "--workers: expected an integer >= 0"),
    (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler: cannot reach a Dask scheduler"),
])
@pytest.mark.slow
def test_bad_executor_arguments_exit_2_and_write_nothing(tmp_path, capsys, argv, message):
    from core.cli import run
    from validation.run_matrix import PROG, main

    out = tmp_path / "out"
    cfg = tmp_path / "m.toml"
    cfg.write_text('[matrix]\nresolution = 16\ngeometries = ["analytic"]\n'
                   '[sweeps]\nenabled = false\n')
    assert run(main, ["--config", str(cfg), "--out", str(out), *argv], prog=PROG) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert not out.exists()
