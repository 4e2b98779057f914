# Two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
ENGINE ?= engines/staged_combustion.yaml
# `make results ENGINES=engines/x.yaml SWEEPS= RESULTS=/tmp/r` restricts / redirects the results
ENGINES ?= $(wildcard engines/*.yaml)
SWEEPS  ?= $(wildcard engines/sweeps/*.yaml)
RESULTS ?= results

.PHONY: compile demo test test-all test-slow bench results clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,dask]'
	touch $(STAMP)

# Byte-compiled as pip compiles an installed package (an editable install is not): a shell with
# PYTHONDONTWRITEBYTECODE set (common in containers) would otherwise compile selector's modules
# on every run, about 0.1 s of each command's start.  Up-to-date files are skipped.
compile: $(STAMP)
	$(PY) -m compileall -q -j 0 selector

demo: compile
	$(VENV)/bin/select-approximants $(ENGINE) --fmax 50

# `make test`: everything but the tests marked slow (> ~5 s each), hypothesis profile `ci`.
# `make test-all`: every test and doctest, hypothesis profile `nightly` (10x the examples).
# `make test-slow`: only the slow tests (profile ci, or $HYPOTHESIS_PROFILE): CI runs `make test`
# then this one, so every test runs once.
PYTEST := MPLBACKEND=Agg $(PY) -m pytest -q -n 2 --dist worksteal

test: compile
	$(PYTEST) -m "not slow" tests --doctest-modules selector

test-all: $(STAMP)
	HYPOTHESIS_PROFILE=nightly $(PYTEST) tests --doctest-modules selector

test-slow: $(STAMP)
	HYPOTHESIS_PROFILE=$${HYPOTHESIS_PROFILE:-ci} $(PYTEST) -m slow tests

bench: $(STAMP)
	$(PY) -m pip install -q -e '.[test,dask,bench]'
	for b in benchmarks/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

results: $(STAMP)
	SOURCE_DATE_EPOCH=$$(git log -1 --format=%ct 2>/dev/null || date +%s) MPLBACKEND=Agg $(PY) scripts/make_results.py --out $(RESULTS) $(ENGINES) $(addprefix --sweep ,$(SWEEPS))

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
	find selector tests benchmarks scripts -name __pycache__ -prune -exec rm -rf {} +
