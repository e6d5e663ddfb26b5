"""Where a run's numbers came from: package versions and the machine."""

from __future__ import annotations

import os
import platform
import sys
from importlib import metadata
from typing import Any

PACKAGES = ("mitsuba", "drjit", "torch", "numpy", "scikit-image", "numba", "matplotlib",
            "dask", "distributed")


def versions() -> dict[str, str]:
    out = {}
    for p in PACKAGES:
        try:
            out[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            out[p] = "not installed"
    out["python"] = platform.python_version()
    return out


def machine() -> dict[str, Any]:
    from core.mitsuba_env import cuda_available

    mi = sys.modules.get("mitsuba")
    variant = mi.variant() if mi is not None and hasattr(mi, "variant") else None
    try:
        load = [round(x, 2) for x in os.getloadavg()]
    except OSError:
        load = None
    return {"platform": platform.platform(), "processor": platform.processor(),
            "cpus": os.cpu_count(), "gpu": cuda_available(),
            "mitsuba_variant": variant or "not loaded", "load_average": load}
