# predrl: every target creates .venv and installs the package on first use.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
QUICK  ?=

.PHONY: test bench lint clean install

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) -m predrl.bench

lint: $(STAMP)
	$(VENV)/bin/ruff check predrl analysis tests

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache outputs multirun results/bench
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
