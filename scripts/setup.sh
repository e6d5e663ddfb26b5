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

# compile_bytecode [MODULE ...]: write the bytecode of the modules the project imports, and
# of the checkout's own. Where PYTHONDONTWRITEBYTECODE is set (it is on this project's
# machines) Python reads bytecode but never writes it, so without this every process (each
# test subprocess, each Dask worker) compiles every module it imports from source: importing
# torch, numba, scipy, scikit-image and the pipeline took 7.4 s against 2.5 s with the
# bytecode (load 2.7, 2026-12-17), and torch's first optimizer another 7.6 s (it imports
# torch._dynamo, and that sympy). The bytecode is written by importing what the project's
# processes import (the entry modules, the modules they import later, an optimizer of each
# kind, one numba function) in two Pythons that may write it, side by side, not by
# compiling every file of the venv: 16 s against 32.7 s for compileall's 9633 files
# (2026-12-21, quiet). A module imported later without bytecode is compiled in memory.
compile_bytecode() {
    importer='import importlib, sys
for m in sys.argv[1:]:
    importlib.import_module(m)
if "torch" in sys.modules:
    import torch
    w = [torch.zeros(1, requires_grad=True)]
    torch.optim.Adam(w)
    torch.optim.LBFGS(w)
else:  # what numba imports only when it compiles
    import numba, numpy
    numba.njit(lambda x: x.sum() + 1)(numpy.ones(2))'
    env -u PYTHONDONTWRITEBYTECODE .venv/bin/python -c "$importer" torch torch.optim \
        torch._dynamo nerf.train nerf.render relight relight.fit.scene "$@" &
    torch_side=$!
    env -u PYTHONDONTWRITEBYTECODE .venv/bin/python -c "$importer" core.mitsuba_env \
        reference.renderer reference.dataset validation.pipeline validation.executors \
        validation.outputs validation.sources matplotlib.pyplot distributed \
        dask.distributed skimage.metrics skimage.util scipy.optimize scipy.stats \
        scipy.integrate scipy.interpolate imageio.v2 imageio.v3 PIL.PngImagePlugin \
        PIL.JpegImagePlugin PIL.GifImagePlugin PIL.BmpImagePlugin ||
        echo "setup: some modules have no bytecode (they compile on import)" >&2
    wait "$torch_side" || echo "setup: some of torch's modules have no bytecode" >&2
    .venv/bin/python -m compileall -q -j 0 core nerf reference relight validation \
        benchmarks >/dev/null || echo "setup: some of the checkout's modules have no bytecode" >&2
}

if [ "$WHAT" = run ]; then
    [ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
    # One resolve for everything; torch is pinned (torch==2.13.0 in pyproject.toml): its CPU
    # wheel is on disk, anything looser downloads a CUDA build.
    # shellcheck disable=SC2046
    $PIP $(.venv/bin/python -c "import tomllib; print(' '.join(tomllib.load(open(
        'pyproject.toml', 'rb'))['project']['dependencies']))")
    ldconfig -p 2>/dev/null | grep -Eq 'libLLVM(-19|\.so\.19)' ||
        apt_install libllvm19 "Mitsuba's llvm_ad_rgb variant needs libLLVM 19"
    compile_bytecode
else
    $PIP -e '.[dev]'
    compile_bytecode pytest xdist playwright.sync_api
    [ -x /usr/bin/chromium ] || apt_install chromium "the browser test of the report"
fi
echo "setup: ready (.venv, $WHAT)"
