PYTHON ?= python3
# Test workers for `make test` (pytest-xdist's -n): one per CPU by default; `make test TEST_WORKERS=1` for one.
TEST_WORKERS ?= logical
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: demo test test-slow bench bench-full clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/anyorder demo

test: $(STAMP)
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadgroup

test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow

# A few minutes, one progress line per instance on stderr; bench-full runs the whole grid (hours).
bench: $(STAMP)
	$(BIN)/python benchmarks/coverage_engines.py --quick --verbose --cap 60 --recursive-cap 20

bench-full: $(STAMP)
	$(BIN)/python benchmarks/coverage_engines.py --verbose

clean:
	rm -rf $(VENV) build src/*.egg-info
