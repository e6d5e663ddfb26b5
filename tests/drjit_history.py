"""Dr.Jit's kernel history for the tests that check Mitsuba compiles nothing new
(tests/test_reference_kernels.py, tests/test_shapes_reference_kernels.py); the fixture is
also offered to every test by tests/conftest.py."""

from __future__ import annotations

import pytest

from core.mitsuba_env import import_drjit


def new_kernels(dr) -> list[dict]:
    """JIT kernels launched since the last call that were not in the in-memory cache."""
    return [k for k in dr.kernel_history() if k["type"] == dr.KernelType.JIT
            and (not k["cache_hit"] or k["cache_disk"])]


@pytest.fixture
def kernel_history():
    dr = import_drjit()
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    dr.kernel_history()  # clear
    yield dr
    dr.kernel_history()
    dr.set_flag(dr.JitFlag.KernelHistory, False)
