# Two commands do everything on a fresh machine: `make report` and `make test`.
# Every command runs as `python -m ...` from the repository root, so the checkout's own code
# is what runs (no sys.path edits, no PYTHONPATH needed).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
# Two stamps: what a run needs (report, full, bench), and on top of it what the tests, the
# linter and the screenshot need (pytest, ruff, playwright, Debian's chromium).
STAMP := $(VENV)/.installed-run
DEV_STAMP := $(VENV)/.installed-dev

.PHONY: setup report full screenshot test check lint bench results clean

setup: $(DEV_STAMP)

$(STAMP): pyproject.toml scripts/setup.sh
	PYTHON=$(PYTHON) sh scripts/setup.sh run
	touch $(STAMP)

$(DEV_STAMP): $(STAMP)
	sh scripts/setup.sh dev
	touch $(DEV_STAMP)

report: $(STAMP)
	$(PY) -m validation --preset quick --out out/quick

full: $(STAMP)
	$(PY) -m validation --preset full --out out/full

# docs/report.png from the quick report (made first if missing).
screenshot: $(DEV_STAMP)
	[ -f out/quick/report.html ] || $(MAKE) report
	$(PY) scripts/screenshot.py --html out/quick/report.html --out docs/report.png

# The tests on TEST_WORKERS processes (pytest-xdist), whole files to one process so a module's
# fixture (a trained NeRF) is built once, handed out in tests/conftest.py's order (the longest
# first); 1 runs them in this process.
TEST_WORKERS ?= 2
XDIST = $(if $(filter 1,$(TEST_WORKERS)),,-n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder)
test: $(DEV_STAMP)
	$(PY) -m ruff check .
	$(PY) -m pytest -q $(XDIST)

# The fast tests (`-m "not slow"`: no NeRF training, no Mitsuba render above 64 px, no
# pipeline run, no browser) for the edit-and-test loop: under a minute with numba's kernels
# cached (a kernel whose sources changed compiles once, then is cached again).
check: $(DEV_STAMP)
	$(PY) -m pytest -q -m "not slow" $(XDIST) --durations=10

lint: $(DEV_STAMP)
	$(PY) -m ruff check .

bench: $(STAMP)
	$(PY) -m benchmarks.reference
	$(PY) -m benchmarks.relight
	$(PY) -m benchmarks.nerf
	$(PY) -m benchmarks.visibility

# The results pages docs/results/*.md, each written by what measures it and stamped (date,
# commit, machine, load, the command), and README.md's headline table, from a fresh quick
# matrix. A few minutes; not part of `make test`.
results: $(STAMP)
	$(MAKE) report
	$(PY) -m scripts.readme_table --metrics out/quick/metrics.csv --readme README.md --page docs/results/matrix.md
	$(PY) -m benchmarks.matrix out/quick --cells 12 --markdown docs/results/matrix_cost.md
	$(PY) -m benchmarks.relight --markdown docs/results/relight.md
	$(PY) -m benchmarks.shapes --markdown docs/results/shapes.md
	$(PY) -m benchmarks.reference --accuracy --markdown docs/results/reference.md
	$(PY) -m benchmarks.score --markdown docs/results/score.md
	$(PY) -m benchmarks.benchmark_nerf --markdown docs/results/benchmark.md
	$(PY) -m benchmarks.nerf_seeds --markdown docs/results/nerf_seeds.md
	$(PY) -m benchmarks.compile --markdown docs/results/compile.md

clean:
	rm -rf $(VENV) out .cache
