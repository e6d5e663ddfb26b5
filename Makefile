# Two commands do everything on a fresh machine: `make report` and `make test`.
# Every command runs as `python -m ...` from the repository root, so the checkout's own code
# is what runs (no sys.path edits, no PYTHONPATH needed).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup report full screenshot test lint bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml scripts/setup.sh
	PYTHON=$(PYTHON) sh scripts/setup.sh
	touch $(STAMP)

report: $(STAMP)
	$(PY) -m validation --preset quick --out out/quick

full: $(STAMP)
	$(PY) -m validation --preset full --out out/full

# docs/report.png from the quick report (made first if missing).
screenshot: $(STAMP)
	[ -f out/quick/report.html ] || $(MAKE) report
	$(PY) scripts/screenshot.py --html out/quick/report.html --out docs/report.png

test: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m pytest -q

lint: $(STAMP)
	$(PY) -m ruff check .

bench: $(STAMP)
	$(PY) -m benchmarks.reference
	$(PY) -m benchmarks.relight
	$(PY) -m benchmarks.nerf
	$(PY) -m benchmarks.visibility

clean:
	rm -rf $(VENV) out .cache
