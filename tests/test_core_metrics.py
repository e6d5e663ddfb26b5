"""`core.metrics`: the one PSNR. Equal to scikit-image's `peak_signal_noise_ratio` to the bit
(the expected values are scikit-image's own, computed here on seeded arrays, and closed
forms), ``data_range`` required, and no other product module taking a log10 of its own."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
import pytest
from skimage.metrics import peak_signal_noise_ratio

from core.imageio import srgb_encode
from core.metrics import psnr, psnr_from_mse, psnr_from_sse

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


def test_data_range_missing_names_it():
    t, x = pair(0)
    with pytest.raises(ValueError, match=r"^data_range: required"):
        psnr(t, x)
    with pytest.raises(ValueError, match=r"^data_range: required"):
        psnr_from_mse(0.01)


def test_data_range_is_keyword_only():
    t, x = pair(0)
    with pytest.raises(TypeError):
        psnr(t, x, 1.0)  # type: ignore[misc]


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
