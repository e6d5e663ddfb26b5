"""`core.vectors.norm3` gives np.linalg.norm's bits along a last axis of 3."""

import numpy as np
import pytest

from core.vectors import norm3


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_norm3_is_numpys_norm_bit_for_bit(dtype):
    rng = np.random.default_rng(0)
    a = (rng.standard_normal((64, 33, 3)) * rng.uniform(1e-3, 1e3, (64, 33, 1))).astype(dtype)
    want = np.linalg.norm(a, axis=-1)
    got = norm3(a)
    assert got.dtype == want.dtype
    assert np.array_equal(got, want)
    # the twin: the same lengths by another formula differ in the last bit (the test
    # sees one ulp)
    other = np.hypot(np.hypot(a[..., 0], a[..., 1]), a[..., 2])
    assert not np.array_equal(other, want)
    assert np.allclose(other, want, rtol=1e-6, atol=0)


def test_norm3_names_a_wrong_shape():
    with pytest.raises(ValueError, match=r"^a: expected shape \(\.\.\., 3\)"):
        norm3(np.zeros((4, 2)))
