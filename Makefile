# Set-up and the main jobs. Every target creates (or reuses) .venv from a bare Python 3.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
EXTRAS := test,torch,marigold,ray,pandas
BENCH_STAMP := $(VENV)/.installed-bench
MUTATE_STAMP := $(VENV)/.installed-mutate

# The lowest and the highest Python versions that pyproject.toml declares (its classifiers).
PYTHON_OLDEST ?= 3.10
PYTHON_NEWEST ?= 3.13

.PHONY: venv test test-oldest test-newest lint demo bench mutate clean

venv: $(STAMP)

$(STAMP): pyproject.toml Makefile
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[$(EXTRAS)]'
	touch $@

test: venv
	$(BIN)/ruff format --check --no-cache src tests benchmarks examples scripts
	$(BIN)/ruff check --no-cache src tests benchmarks examples scripts
	$(BIN)/python -m pytest -q

# A fresh venv on that Python, the package without extras, the core tests (scripts/test_python.sh).
test-oldest:
	scripts/test_python.sh $(PYTHON_OLDEST) .venv-oldest $(SKIP_MISSING)

test-newest:
	scripts/test_python.sh $(PYTHON_NEWEST) .venv-newest $(SKIP_MISSING)

lint: venv
	$(BIN)/ruff format --check --no-cache src tests benchmarks examples scripts
	$(BIN)/ruff check --no-cache src tests benchmarks examples scripts

demo: venv
	$(BIN)/geosparse demo --out demo-output

$(BENCH_STAMP): $(STAMP)
	@ldconfig -p | grep -q libusb-1.0 || { command -v apt-get >/dev/null && apt-get install -y -qq libusb-1.0-0 libgomp1 >/dev/null; } || echo "open3d needs libusb-1.0-0 and libgomp1 (apt-get install libusb-1.0-0 libgomp1)"
	$(BIN)/python -m pip install --quiet -e '.[$(EXTRAS),bench]'
	touch $@

bench: $(BENCH_STAMP)
	$(BIN)/python benchmarks/bench_sampler.py

$(MUTATE_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[$(EXTRAS),mutate]'
	touch $@

# Mutation testing of the core numerics (docs/testing.md); CPU-heavy, not part of `make test`.
mutate: $(MUTATE_STAMP)
	$(BIN)/python scripts/mutate.py $(MUTATE_ARGS)

clean:
	rm -rf $(VENV) .venv-oldest .venv-newest demo-output bench-output
