# Every target creates the virtual environment itself when it is missing.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
OUT    ?= out/demo

.PHONY: demo test test-all bench docs lint clean

$(VENV)/.base: pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e .
	touch $@

$(VENV)/.dev: $(VENV)/.base
	$(PY) -m pip install --quiet -e '.[dev,dask]'
	touch $@

demo: $(VENV)/.base
	MPLBACKEND=Agg $(VENV)/bin/cooptrack demo --out $(OUT)

test: $(VENV)/.dev
	$(PY) -m ruff check estimation nmpc scenarios tests benchmarks
	MPLBACKEND=Agg $(PY) -m pytest -q -n auto --dist loadgroup

test-all: $(VENV)/.dev
	MPLBACKEND=Agg $(PY) -m pytest -q -n auto --dist loadgroup -m ""

bench: $(VENV)/.dev
	$(PY) benchmarks/run.py

docs: $(VENV)/.base
	$(PY) -m scenarios.describe docs/scenarios.md
	$(PY) -m scenarios.doctables docs

lint: $(VENV)/.dev
	$(PY) -m ruff check estimation nmpc scenarios tests benchmarks

clean:
	rm -rf $(VENV) out build *.egg-info
