# sdrepro make targets. Every target depends on `install`, so a fresh clone
# needs no other step: `make test`, `make stability`, `make figure3` just work.
PY      ?= python3
VENV    := .venv
VPY     := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
FIDELITY ?= standard

.PHONY: install test test-nojit test-all bench stability stability-map figure3 figure4 figure5 \
        figure14 figure6 figure7 figure8 figure9 figure15 report clean

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip
	$(VPY) -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

## Fast tests plus the quick reproduction cases (what CI runs).
test: install
	$(VPY) -m pytest -m "not slow" -q

## The same tests with numba's JIT disabled (pure-Python kernels).
test-nojit: install
	NUMBA_DISABLE_JIT=1 $(VPY) -m pytest -m "not slow and not reproduction" -q

## Everything, slow tests included.
test-all: install
	$(VPY) -m pytest -q

## Speed and memory benchmarks (pytest-benchmark), saved under .benchmarks/.
bench: install
	$(VPY) -m pytest benchmarks -q --benchmark-only --benchmark-autosave --benchmark-columns=min,median,mean,rounds

## Linear stability analysis of paper section 3.3 (figures 12, 13).
stability: install
	$(VPY) reproductions/stability.py

stability-map: install
	$(VPY) -m sdrepro stability map

figure3: install
	$(VPY) reproductions/figure3.py --fidelity $(FIDELITY)

clean:
	rm -rf results .pytest_cache .benchmarks
