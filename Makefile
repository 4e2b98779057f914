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

.PHONY: demo test test-all test-slow bench results clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,dask]'
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/select-approximants $(ENGINE) --fmax 50

# `make test`: everything but the tests marked slow (> ~5 s each), hypothesis profile `ci`.
# `make test-all`: every test and doctest, hypothesis profile `nightly` (10x the examples).
# `make test-slow`: only the slow tests (profile ci, or $HYPOTHESIS_PROFILE): CI runs `make test`
# then this one, so every test runs once.
PYTEST := MPLBACKEND=Agg $(PY) -m pytest -q -n 2 --dist worksteal

test: $(STAMP)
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
