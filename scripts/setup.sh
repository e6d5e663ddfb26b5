#!/bin/sh
# sh scripts/setup.sh [run|dev]: create .venv and make sure the system packages exist.
#   run (default): what the pipeline needs (make report, full, bench): the dependencies of
#       pyproject.toml in one pip call, and Debian's libLLVM 19 for Dr.Jit. The checkout
#       itself is not installed: every command runs as `python -m ...` from its root.
#   dev: run's, then the project itself (editable, for its console scripts) with the dev
#       extras (pytest, ruff, playwright), and Debian's chromium for the browser test of the
#       report and `make screenshot` (playwright drives it; it downloads no browser of its own).
set -eu
PYTHON=${PYTHON:-python3}
WHAT=${1:-run}
case "$WHAT" in run|dev) ;; *) echo "setup: expected run or dev, got '$WHAT'" >&2; exit 2 ;; esac
PIP=".venv/bin/python -m pip install -q --no-compile"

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

if [ "$WHAT" = run ]; then
    [ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
    # One resolve for everything; torch is pinned (torch==2.13.0 in pyproject.toml): its CPU
    # wheel is on disk, anything looser downloads a CUDA build. --no-compile: no bytecode for
    # the thousands of files no run imports (Python writes it for those it does, once).
    # shellcheck disable=SC2046
    $PIP $(.venv/bin/python -c "import tomllib; print(' '.join(tomllib.load(open(
        'pyproject.toml', 'rb'))['project']['dependencies']))")
    ldconfig -p 2>/dev/null | grep -Eq 'libLLVM(-19|\.so\.19)' ||
        apt_install libllvm19 "Mitsuba's llvm_ad_rgb variant needs libLLVM 19"
else
    $PIP -e '.[dev]'
    [ -x /usr/bin/chromium ] || apt_install chromium "the browser test of the report"
fi
echo "setup: ready (.venv, $WHAT)"
