#!/bin/sh
# Create .venv, install the project, and make sure the system packages exist: a libLLVM 19 for
# Dr.Jit, and Debian's chromium for the browser test of the report (playwright drives it; it
# downloads no browser of its own).
set -eu
PYTHON=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
# torch first and pinned: its CPU wheel is on disk; anything looser downloads a CUDA build.
.venv/bin/python -m pip install -q torch==2.13.0
.venv/bin/python -m pip install -q -e '.[dev]'

# apt_install PACKAGE WHY: install a Debian package as root (one apt-get update if needed).
apt_install() {
    if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
        echo "setup: installing Debian's $1 ($2)"
        apt-get install -y -q "$1" >/dev/null || { apt-get update -q >/dev/null && apt-get install -y -q "$1" >/dev/null; }
    else
        echo "setup: $1 is missing ($2); run 'apt-get install -y $1' as root" >&2
        exit 1
    fi
}
ldconfig -p 2>/dev/null | grep -Eq 'libLLVM(-19|\.so\.19)' ||
    apt_install libllvm19 "Mitsuba's llvm_ad_rgb variant needs libLLVM 19"
[ -x /usr/bin/chromium ] || apt_install chromium "the browser test of the report"
echo "setup: ready (.venv)"
