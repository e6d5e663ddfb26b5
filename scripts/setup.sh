#!/bin/sh
# Create .venv, install the project, and make sure a libLLVM 19 exists for Dr.Jit.
set -eu
PYTHON=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
# torch first and pinned: its CPU wheel is on disk; anything looser downloads a CUDA build.
.venv/bin/python -m pip install -q torch==2.13.0
.venv/bin/python -m pip install -q -e '.[dev]'
if ! ldconfig -p 2>/dev/null | grep -Eq 'libLLVM(-19|\.so\.19)'; then
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        echo "setup: installing Debian's libllvm19 (Mitsuba's llvm_ad_rgb variant needs libLLVM 19)"
        apt-get install -y -q libllvm19 >/dev/null || { apt-get update -q >/dev/null && apt-get install -y -q libllvm19 >/dev/null; }
    else
        echo "setup: no libLLVM 19 found; run 'apt-get install -y libllvm19' as root" >&2
        exit 1
    fi
fi
echo "setup: ready (.venv)"
