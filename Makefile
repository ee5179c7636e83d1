# Set-up and the main jobs. Every target creates (or reuses) .venv from a bare Python 3.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
EXTRAS := test,torch,marigold,ray,pandas
BENCH_STAMP := $(VENV)/.installed-bench
MUTATE_STAMP := $(VENV)/.installed-mutate
# `make demo` needs only torch: it installs that much and leaves the test tools to `make test`.
DEMO_STAMP := $(VENV)/.installed-demo

# The lowest and the highest Python versions that pyproject.toml declares (its classifiers).
PYTHON_OLDEST ?= 3.10
PYTHON_NEWEST ?= 3.13

LINTED := src tests benchmarks examples scripts
# `make test` leaves out the tests marked slow (docs/testing.md); `make test-all` and CI run them too.
PYTEST := $(BIN)/python -m pytest -q
DOCTESTS := $(PYTEST) --doctest-modules src/geosparse

.PHONY: venv test test-slow test-all test-oldest test-newest lint typecheck check demo bench bench-check mutate clean

venv: $(STAMP)

$(STAMP): pyproject.toml Makefile
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[$(EXTRAS)]'
	touch $@

$(DEMO_STAMP): pyproject.toml Makefile
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	test -f $(STAMP) -a $(STAMP) -nt pyproject.toml -a $(STAMP) -nt Makefile || { \
		$(BIN)/python -m pip install --quiet --upgrade pip && \
		$(BIN)/python -m pip install --quiet -e '.[torch]'; }
	touch $@

test: lint
	$(PYTEST) -m "not slow"
	$(DOCTESTS)

test-slow: venv
	$(PYTEST) -m slow

test-all: lint
	$(PYTEST)
	$(DOCTESTS)

# A fresh venv on that Python, the package without extras, the core tests (scripts/test_python.sh).
test-oldest:
	scripts/test_python.sh $(PYTHON_OLDEST) .venv-oldest $(SKIP_MISSING)

test-newest:
	scripts/test_python.sh $(PYTHON_NEWEST) .venv-newest $(SKIP_MISSING)

lint: venv
	$(BIN)/ruff format --check --no-cache $(LINTED)
	$(BIN)/ruff check --no-cache $(LINTED)

# mypy's settings (what it checks, how strictly) are in pyproject.toml, [tool.mypy]
typecheck: venv
	$(BIN)/mypy

check: lint typecheck

demo: $(DEMO_STAMP)
	$(BIN)/geosparse demo --out demo-output

# Open3D (the benchmark's peer) needs two system libraries; this says which are missing and installs
# nothing outside .venv (docs/speed.md).
bench-check:
	@missing=""; for lib in libusb-1.0.so.0 libgomp.so.1; do \
	  ldconfig -p | grep -q "$$lib" || missing="$$missing $$lib"; done; \
	if [ -n "$$missing" ]; then \
	  echo "missing system libraries:$$missing (Open3D needs them: on Debian/Ubuntu apt-get install libusb-1.0-0 libgomp1)"; \
	  exit 1; fi

$(BENCH_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[$(EXTRAS),bench]'
	touch $@

bench: bench-check $(BENCH_STAMP)
	$(BIN)/python benchmarks/bench_sampler.py

$(MUTATE_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[$(EXTRAS),mutate]'
	touch $@

# Mutation testing of the core numerics (docs/testing.md); CPU-heavy, not part of `make test`.
mutate: $(MUTATE_STAMP)
	$(BIN)/python scripts/mutate.py $(MUTATE_ARGS)

clean:
	rm -rf $(VENV) .venv-oldest .venv-newest demo-output bench-output
