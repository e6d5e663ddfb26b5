# Two commands do everything on a fresh machine: `make report` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup report full test lint bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml scripts/setup.sh
	PYTHON=$(PYTHON) sh scripts/setup.sh
	touch $(STAMP)

report: $(STAMP)
	$(PY) validation/run_matrix.py --preset quick --out out/quick

full: $(STAMP)
	$(PY) validation/run_matrix.py --preset full --out out/full

test: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) benchmarks/reference.py
	$(PY) benchmarks/relight.py
	$(PY) benchmarks/nerf.py

clean:
	rm -rf $(VENV) out .cache
