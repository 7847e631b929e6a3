# make demo: the whole job on a bundled example; make test: the test suite.
# Both create (or reuse) .venv and install the package with what it needs.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
export PIP_DISABLE_PIP_VERSION_CHECK = 1

.PHONY: demo test bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q -e '.[test,diffusion,gemini,openai,ray]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/crosslift demo -o out/demo

test: $(STAMP)
	$(BIN)/python -m pytest

bench: $(STAMP)
	$(BIN)/python -m pip install -q -e '.[bench]'
	$(BIN)/python benchmarks/field_solve.py

clean:
	rm -rf out .pytest_cache
