# spacecoop: the two commands of the README.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: test test-long reproduce docs lint typecheck bench clean

$(BIN)/python:
	$(PY) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks docs/_gen docs/tutorials
	$(BIN)/ruff format --check src tests benchmarks docs/_gen docs/tutorials

typecheck: $(STAMP)
	$(BIN)/mypy

# two pytest-xdist workers (the CI machine has 2 cores); tests/conftest.py says how the
# modules are grouped and ordered and fills the numba cache first
TEST_WORKERS ?= 2
test: lint typecheck
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadgroup --no-loadscope-reorder

# the documentation site into site/ (open site/index.html), strict: a warning fails the
# build; the reference pages are generated and the tutorials run (docs/_gen/hooks.py).
# make test builds it too (tests/test_docs.py).
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

# the 300-s runs behind docs/long_horizon.md's figures (@pytest.mark.long, skipped by
# make test): four runs, 274 s in one process on the 2-core machine (docs/testing.md)
test-long: $(STAMP)
	SPACECOOP_LONG_TESTS=1 $(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadgroup -m long

# group "beyond" also runs the example law of examples/laws/ (a law file of the user's own)
reproduce: $(STAMP)
	$(BIN)/spacecoop reproduce --out results/paper --force --beyond examples/laws/cases

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[bench]'
	$(BIN)/python benchmarks/bench_dynamics.py
	$(BIN)/python benchmarks/bench_plant.py
	$(BIN)/python benchmarks/bench_study.py

clean:
	rm -rf $(VENV) build site *.egg-info
