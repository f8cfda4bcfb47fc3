# `make demo` runs the paper scenario as written, then with our improvements; `make test` runs the test suite; `make docs` makes the
# generated tables and figures of docs/ again (long: it runs every study, not part of make test).
# Each target bootstraps ./.venv with pip when it is missing.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= out/paper

.PHONY: demo test docs venv clean

venv: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/active-damping run paper --out $(OUT)
	$(BIN)/active-damping run paper_improved --out $(OUT)_improved

test: $(STAMP)
	$(BIN)/python -m pytest -q

docs: $(STAMP)
	$(BIN)/python benchmarks/make_docs.py

clean:
	rm -rf $(VENV) out .pytest_cache
