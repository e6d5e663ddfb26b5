"""numpy <-> torch at the library's edge, without copies where the memory allows.

Inputs may be numpy arrays, torch tensors (any device) or nested sequences. They are viewed
as numpy for the kernels (a CPU tensor shares its memory) and results go back as the same
kind, on the input's device. Importing this module does not import torch.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Kind:
    """Where the inputs came from: ``torch`` (with its device) or ``numpy``."""

    torch: bool = False
    device: Any = None

    def wrap(self, a: np.ndarray):
        if not self.torch:
            return a
        import torch

        t = torch.from_numpy(a)
        return t if self.device is None or self.device.type == "cpu" else t.to(self.device)


def is_torch(x: Any) -> bool:
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(x, torch.Tensor)


def to_numpy(x: Any, name: str) -> tuple[np.ndarray, Kind]:
    """View ``x`` as a numpy array; a CPU tensor shares memory, another device is copied."""
    if is_torch(x):
        import torch  # already imported by whoever made the tensor

        t = x.detach()
        dev = t.device
        if dev.type != "cpu":
            t = t.cpu()
        if t.dtype not in (torch.float32, torch.float64):
            t = t.float()
        return t.numpy(), Kind(torch=True, device=dev)
    try:
        a = np.asarray(x)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: expected a numeric array, got {type(x).__name__} ({e})") \
            from None
    if a.dtype.kind not in "fiub":
        raise ValueError(f"{name}: expected a numeric array, got dtype {a.dtype}")
    return a, Kind()


def readonly(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (no copy). Numba types a read-only array apart from a
    writable one and compiles a kernel variant for each; the kernels' inputs go in as
    read-only views, so whether a caller's array was writable compiles nothing new."""
    v = a.view()
    v.flags.writeable = False
    return v
