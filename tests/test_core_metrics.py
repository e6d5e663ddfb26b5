"""`core.metrics`: the one PSNR and the one SSIM. PSNR equal to scikit-image's
`peak_signal_noise_ratio` to the bit (the expected values are scikit-image's own, computed
here on seeded arrays, and closed forms), the SSIM map to its `structural_similarity` to
1e-6, ``data_range`` required, and no other product module taking a log10 of its own."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest
from skimage.metrics import peak_signal_noise_ratio, structural_similarity

from core.imageio import srgb_encode
from core.metrics import TruthStats, psnr, psnr_from_mse, psnr_from_sse, ssim, ssim_map

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("core", "reference", "nerf", "relight", "validation")


def pair(seed: int, shape=(9, 11, 3), noise=0.03) -> tuple[np.ndarray, np.ndarray]:
    """(truth, test): display values of a seeded linear image and a noisy copy."""
    rng = np.random.default_rng(seed)
    t = rng.random(shape)
    return srgb_encode(t), srgb_encode(t + noise * rng.standard_normal(shape))


@pytest.mark.parametrize("seed", range(6))
def test_psnr_is_scikit_images_to_the_bit(seed):
    t, x = pair(seed, noise=10.0 ** -(1 + seed))
    want = peak_signal_noise_ratio(t, x, data_range=1.0)
    assert psnr(t, x, data_range=1.0) == pytest.approx(want, rel=1e-14)
    assert psnr(t, x, data_range=2.5) == pytest.approx(
        peak_signal_noise_ratio(t, x, data_range=2.5), rel=1e-14)


def test_psnr_over_a_mask_is_scikit_images_over_its_pixels():
    t, x = pair(7)
    m = np.zeros(t.shape[:2], bool)
    m[2:6, 3:] = True
    assert psnr(t, x, data_range=1.0, mask=m) == pytest.approx(
        peak_signal_noise_ratio(t[m], x[m], data_range=1.0), rel=1e-14)
    assert math.isnan(psnr(t, x, data_range=1.0, mask=np.zeros_like(m)))


def test_closed_forms():
    t = np.zeros((8, 8, 3))
    assert psnr(t, t + 0.1, data_range=1.0) == pytest.approx(20.0)  # mse 0.01
    assert psnr(t, t + 0.1, data_range=2.0) == pytest.approx(20.0 + 20.0 * math.log10(2.0))
    assert psnr(t, t.copy(), data_range=1.0) == math.inf
    assert psnr_from_mse(0.0, data_range=1.0) == math.inf
    assert math.isnan(psnr_from_mse(math.nan, data_range=1.0))
    assert psnr_from_mse(1e-4, data_range=1.0) == pytest.approx(40.0)
    assert math.isnan(psnr_from_sse(0.0, 0, data_range=1.0))


def test_psnr_from_mse_and_sse_agree_with_the_image_form():
    t, x = pair(3)
    mse = np.mean((t - x) ** 2, dtype=np.float64)
    assert psnr_from_mse(mse, data_range=1.0) == psnr(t, x, data_range=1.0)
    assert psnr_from_sse(mse, 1, data_range=1.0) == psnr(t, x, data_range=1.0)
    se, n = float(((t - x) ** 2).sum()), t.shape[0] * t.shape[1]
    # the capture check's form, 10 log10(3 n / se), to the bit
    assert psnr_from_sse(se, 3 * n, data_range=1.0) == 10.0 * math.log10(3.0 * n / se)
    assert psnr_from_sse(se, 3 * n, data_range=1.0) == pytest.approx(
        psnr(t, x, data_range=1.0), rel=1e-12)


def test_float32_images_are_measured_in_float64():
    t, x = pair(4)
    t32, x32 = t.astype(np.float32), x.astype(np.float32)
    assert psnr(t32, x32, data_range=1.0) == psnr(t32.astype(np.float64),
                                                  x32.astype(np.float64), data_range=1.0)


@pytest.mark.parametrize("bad", [None, 0, 0.0, -1.0, math.nan, math.inf, "1", True])
def test_data_range_is_required_and_positive(bad):
    t, x = pair(0)
    with pytest.raises(ValueError, match=r"^data_range: "):
        psnr(t, x, data_range=bad)
    with pytest.raises(ValueError, match=r"^data_range: "):
        psnr_from_mse(0.01, data_range=bad)
    with pytest.raises(ValueError, match=r"^data_range: "):
        psnr_from_sse(0.01, 1, data_range=bad)
    with pytest.raises(ValueError, match=r"^data_range: "):
        ssim(t, x, data_range=bad)
    with pytest.raises(ValueError, match=r"^data_range: "):
        ssim_map(t, x, data_range=bad)


def test_data_range_missing_names_it():
    t, x = pair(0)
    for call in (lambda: psnr(t, x), lambda: psnr_from_mse(0.01),
                 lambda: psnr_from_sse(0.01, 1), lambda: ssim(t, x), lambda: ssim_map(t, x)):
        with pytest.raises(TypeError, match=r"required keyword-only argument: 'data_range'"):
            call()


def test_data_range_is_keyword_only():
    t, x = pair(0)
    with pytest.raises(TypeError):
        psnr(t, x, 1.0)  # type: ignore[misc]
    with pytest.raises(TypeError):
        ssim(t, x, 1.0)  # type: ignore[misc]


def test_broken_twin_a_wrong_data_range_or_formula_is_told_apart():
    t, x = pair(1)
    right = psnr(t, x, data_range=1.0)
    assert psnr(t, x, data_range=255.0) != right
    assert psnr(t, x, data_range=255.0) - right == pytest.approx(20.0 * math.log10(255.0))
    # the linear values' PSNR (no sRGB encode) is not the display values'
    rng = np.random.default_rng(1)
    lin = rng.random((9, 11, 3))
    assert psnr(lin, lin + 0.03 * rng.standard_normal(lin.shape), data_range=1.0) != right


def test_bad_shapes_and_masks_are_refused():
    t, x = pair(0)
    with pytest.raises(ValueError, match=r"^test: shape"):
        psnr(t, x[:, :-1], data_range=1.0)
    with pytest.raises(ValueError, match=r"^mask: "):
        psnr(t, x, data_range=1.0, mask=np.ones(t.shape[:2], np.uint8))
    with pytest.raises(ValueError, match=r"^mask: "):
        psnr(t, x, data_range=1.0, mask=np.ones((3, 3), bool))
    with pytest.raises(ValueError, match=r"^sse: "):
        psnr_from_sse(-1.0, 3, data_range=1.0)


def test_callers_use_the_one_definition():
    from nerf.metrics import psnr_display
    from validation.metrics import pooled_psnr

    rng = np.random.default_rng(5)
    a, b = rng.random((9, 11, 3)), rng.random((9, 11, 3))
    assert psnr_display(b, a) == psnr(srgb_encode(a), srgb_encode(b), data_range=1.0)
    assert pooled_psnr([0.01, math.nan, 0.03]) == psnr_from_mse((0.01 + 0.03) / 2,
                                                                data_range=1.0)


def test_no_other_product_module_takes_a_log10():
    """Every PSNR goes through `core.metrics` (calls of ``log10`` anywhere else are a second
    definition)."""
    found = []
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            if p == ROOT / "core" / "metrics.py":
                continue
            for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
                if isinstance(node, ast.Call):
                    f = node.func
                    name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
                    if name == "log10":
                        found.append(f"{p.relative_to(ROOT)}:{node.lineno}")
    assert not found, found


# -- SSIM -----------------------------------------------------------------------------------
# (203, 157, 3): odd sides, the serial path; (270, 250, 3): >= PARALLEL_MIN pixels, the
# parallel path, its blocks of rows ending inside the image
@pytest.mark.parametrize("shape", [(64, 80, 3), (7, 9), (13, 8, 3), (31, 31), (203, 157, 3),
                                   (270, 250, 3)])
def test_fused_ssim_equals_scikit_image(shape):
    rng = np.random.default_rng(len(shape) * 100 + shape[0])
    a = np.clip(rng.uniform(0, 1, shape) * 0.5 + 0.25, 0, 1)
    b = np.clip(a + rng.normal(0, 0.05, shape), 0, 1)
    _, ref = structural_similarity(a, b, data_range=1.0, full=True,
                                   channel_axis=-1 if len(shape) == 3 else None)
    ref = ref.mean(axis=-1) if ref.ndim == 3 else ref
    got = ssim_map(TruthStats.of(a), b, data_range=1.0)
    assert np.abs(got - ref).max() <= 1e-6
    assert ssim(a, b, data_range=1.0) == pytest.approx(ref.mean(), abs=1e-9)
    # the twin: one value moved by 0.01 is seen far above the tolerance
    moved = b.copy()
    moved.flat[len(moved.flat) // 2] += 0.01  # one value moved: the map sees it
    assert np.abs(ssim_map(TruthStats.of(a), moved, data_range=1.0) - ref).max() > 1e-6


def test_ssim_takes_the_data_range_as_scikit_image_does():
    rng = np.random.default_rng(8)
    a = rng.uniform(120, 124, (40, 30, 3))  # low contrast: the constants C1, C2 weigh
    b = np.clip(a + rng.normal(0, 2, a.shape), 0, 255)
    _, ref = structural_similarity(a, b, data_range=255.0, full=True, channel_axis=-1)
    got = ssim_map(a, b, data_range=255.0)
    assert np.abs(got - ref.mean(axis=-1)).max() <= 1e-6
    # the twin: the range of display values on these values is another SSIM
    assert np.abs(ssim_map(a, b, data_range=1.0) - got).max() > 1e-3


def test_ssim_over_a_region_is_the_maps_mean_there():
    rng = np.random.default_rng(9)
    a = rng.uniform(0, 1, (30, 40, 3))
    b = np.clip(a + rng.normal(0, 0.05, a.shape), 0, 1)
    smap = ssim_map(a, b, data_range=1.0)
    m = rng.random((30, 40)) < 0.3
    assert ssim(a, b, data_range=1.0, mask=m) == float(np.mean(smap[m]))
    assert ssim(a, a.copy(), data_range=1.0, mask=m) == 1.0
    assert math.isnan(ssim(a, b, data_range=1.0, mask=np.zeros_like(m)))
    with pytest.raises(ValueError, match=r"^mask: "):
        ssim(a, b, data_range=1.0, mask=m.astype(np.uint8))
    # the twin: the region's mean is not the whole image's
    assert ssim(a, b, data_range=1.0, mask=m) != ssim(a, b, data_range=1.0)


@pytest.mark.parametrize("shape", [(800, 600, 3), (40, 40, 3), (40, 40)])
def test_ssim_of_an_image_equal_to_the_truth_is_exactly_one(shape):
    from core.ssim_kernel import PARALLEL_MIN

    rng = np.random.default_rng(shape[1])
    a = rng.uniform(0, 1, shape)
    st = TruthStats.of(a)
    assert (shape[0] * shape[1] >= PARALLEL_MIN) == (shape[0] == 800)  # both paths
    assert np.all(ssim_map(st, a.copy(), data_range=1.0) == 1.0)
    # the twin: the truth's means summed in another order (scipy's) are off by ulps, and
    # the map is no longer exactly 1 (though within 1e-12 of it)
    from scipy.ndimage import uniform_filter

    size = (7, 7, 1)[:a.ndim]
    other = TruthStats(st.x, uniform_filter(a, size, mode="reflect").reshape(st.ux.shape),
                       uniform_filter(a * a, size, mode="reflect").reshape(st.ux.shape))
    got = ssim_map(other, a.copy(), data_range=1.0)
    assert not np.all(got == 1.0) and np.abs(got - 1.0).max() < 1e-12


def test_ssim_blocks_of_rows_do_not_change_a_bit():
    """The kernels' result does not depend on how many output rows a work item takes
    (1 row per block: every block sums its own 7 rows; the last block short)."""
    from core.ssim_kernel import K1, K2, _box_ser, _ssim_par, _ssim_ser

    rng = np.random.default_rng(5)
    a = rng.uniform(0, 1, (45, 38, 3))
    b = np.clip(a + rng.normal(0, 0.05, a.shape), 0, 1)
    st = TruthStats.of(a)

    def run(f, y, rows):
        out = np.full(a.shape[:2], np.nan)
        f(st.x, st.ux, st.uxx, y, rows, K1 ** 2, K2 ** 2, out)
        return out

    whole = run(_ssim_ser, b, 45)
    box = _box_ser(a, 45)
    for rows in (1, 2, 6, 7, 8, 16, 44):
        assert np.array_equal(run(_ssim_ser, b, rows), whole)
        assert np.array_equal(run(_ssim_par, b, rows), whole)
        assert np.array_equal(_box_ser(a, rows), box)
    # the twin: another test image changes the bits
    assert not np.array_equal(run(_ssim_ser, np.clip(b + 1e-9, 0, 1), 7), whole)


ABOVE_CORE = {"nerf", "relight", "reference", "validation", "benchmarks", "scripts"}


def upward_imports(source: str) -> list[str]:
    """The modules of the packages above core that ``source`` imports."""
    found = []
    for node in ast.walk(ast.parse(source)):
        names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                 [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
        found += [n for n in names if n.split(".")[0] in ABOVE_CORE]
    return found


def test_core_imports_nothing_above_it():
    """core is the ground floor: the metrics' kernels live there so that nerf/, relight/ and
    validation/ share them, and no core module imports one of those packages."""
    found = [f"{p.name}: {n}" for p in sorted((ROOT / "core").rglob("*.py"))
             for n in upward_imports(p.read_text(encoding="utf-8"))]
    assert not found, found
    # the twin: an import from above, at the top or inside a function, is seen
    assert upward_imports("import numpy\nfrom validation.kernels import variants\n"
                          "def f():\n    import relight.api\n") == [
        "validation.kernels", "relight.api"]
