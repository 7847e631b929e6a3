# make demo: the whole job on a bundled example; make test: the test suite; make docs: the site;
# make lint: ruff and mypy. They create (or reuse) .venv and install the package with what it needs.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# the `lint` extra (ruff, mypy) on top of the test environment
LINT_STAMP := $(VENV)/.installed-lint
# the required dependencies only (no extra): the core tests also run there
CORE_VENV := .venv-core
CORE_STAMP := $(CORE_VENV)/.installed
# the documentation tools (the docs extra) on top of .venv
DOCS_STAMP := $(VENV)/.docs-installed
export PIP_DISABLE_PIP_VERSION_CHECK = 1

.PHONY: demo test test-core lint lint-imports bench clean blender docs

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q -e '.[test,fast,studio,diffusion,gemini,openai,ray]'
	touch $(STAMP)

$(CORE_STAMP): pyproject.toml
	test -x $(CORE_VENV)/bin/python || $(PY) -m venv $(CORE_VENV)
	$(CORE_VENV)/bin/python -m pip install -q -e . pytest
	touch $(CORE_STAMP)

demo: $(STAMP)
	$(BIN)/crosslift demo -o out/demo

test: $(STAMP) lint-imports
	$(BIN)/python -m pytest

$(LINT_STAMP): $(STAMP) pyproject.toml
	$(BIN)/python -m pip install -q -e '.[lint]'
	touch $(LINT_STAMP)

# ruff ([tool.ruff]) on the code, mypy ([tool.mypy]: core, field, quad, io); .pre-commit-config.yaml runs the same
lint: $(LINT_STAMP)
	$(BIN)/ruff check src tests benchmarks blender
	$(BIN)/mypy

# the layer contract of the package (pyproject.toml [tool.importlinter])
lint-imports: $(STAMP)
	$(BIN)/lint-imports

# the numerical core's tests with the required dependencies alone (no GPL solver, no matplotlib)
# (the slow tests ran with every dependency in `make test`; here the permissive solver's factorizations
# make a few of them take many minutes)
test-core: $(CORE_STAMP)
	$(CORE_VENV)/bin/python -m pytest -m "not slow" tests/core tests/io tests/mesh tests/views tests/field tests/quad tests/evaluate

bench: $(STAMP)
	$(BIN)/python -m pip install -q -e '.[bench]'
	$(BIN)/python benchmarks/field_solve.py

# the Blender extension (dist/crosslift-VERSION.zip); blender/build.py says what it bundles
blender: $(STAMP)
	$(BIN)/python blender/build.py --out dist

$(DOCS_STAMP): $(STAMP) pyproject.toml
	$(BIN)/python -m pip install -q -e '.[docs]'
	touch $(DOCS_STAMP)

# the documentation site into site/, strict: a broken link or a crosslift.* reference that no
# longer resolves (docs/hooks/references.py) fails the build
docs: $(DOCS_STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict -d site

clean:
	rm -rf out .pytest_cache site
