"""Import Mitsuba / Dr.Jit with a usable libLLVM.

Mitsuba's ``llvm_ad_rgb`` variant needs libLLVM 19 on this machine (15 and 16 abort with
``LLVM ERROR: Cannot select ... fminimum``; 14 is refused), and Dr.Jit otherwise picks
whichever libLLVM sorts last. So ``DRJIT_LIBLLVM_PATH`` is pointed at a libLLVM 19 before
Dr.Jit is first imported. The CUDA variant is used when a GPU driver is present.
"""

from __future__ import annotations

import glob
import os
import re
import subprocess
import sys

LLVM_HINT = ("Mitsuba's llvm_ad_rgb variant needs libLLVM 19: install Debian's libllvm19 "
             "(apt-get install -y libllvm19, as root) or set DRJIT_LIBLLVM_PATH to a "
             "libLLVM 19 shared library")


class LLVMNotFound(RuntimeError):
    pass


def find_libllvm19() -> str | None:
    """Path of a libLLVM 19 shared library, or None."""
    candidates = []
    try:
        out = subprocess.run(["ldconfig", "-p"], capture_output=True, text=True,
                             check=False).stdout
        candidates += re.findall(r"=>\s*(\S*libLLVM[-.]?\S*19\S*)", out)
    except OSError:
        pass
    for pat in ("/usr/lib/*/libLLVM*19*.so*", "/usr/lib/llvm-19/lib/libLLVM*.so*",
                "/usr/lib/libLLVM*19*.so*"):
        candidates += sorted(glob.glob(pat))
    for c in candidates:
        if os.path.exists(c) and re.search(r"libLLVM(-19|\.so\.19)", os.path.basename(c)):
            return c
    return None


def configure_llvm() -> None:
    """Set DRJIT_LIBLLVM_PATH to libLLVM 19 unless the user set it. Raises LLVMNotFound."""
    if "drjit" in sys.modules:
        return
    path = os.environ.get("DRJIT_LIBLLVM_PATH")
    if path and os.path.exists(path):
        return
    found = find_libllvm19()
    if found is None:
        raise LLVMNotFound(LLVM_HINT)
    os.environ["DRJIT_LIBLLVM_PATH"] = found


def cuda_available() -> bool:
    return any(os.path.exists(p) for p in ("/dev/nvidia0", "/proc/driver/nvidia/version"))


def import_drjit():
    """Import drjit with libLLVM 19 configured."""
    configure_llvm()
    import drjit as dr

    return dr


def import_mitsuba(variant: str | None = None):
    """Import mitsuba with a JIT variant set: ``cuda_ad_rgb`` on a GPU, else ``llvm_ad_rgb``.

    ``MI_VARIANT`` in the environment overrides the choice.
    """
    variant = variant or os.environ.get("MI_VARIANT")
    configure_llvm()
    import mitsuba as mi

    if variant is None:
        variant = "cuda_ad_rgb" if cuda_available() else "llvm_ad_rgb"
        try:
            mi.set_variant(variant)
        except Exception:
            variant = "llvm_ad_rgb"
    if mi.variant() != variant:
        mi.set_variant(variant)
    return mi
