# sdrepro make targets. Every target depends on `install`, so a fresh clone
# needs no other step: `make test`, `make stability`, `make figure3` just work.
PY      ?= python3
VENV    := .venv
VPY     := $(VENV)/bin/python
STAMP   := $(VENV)/.installed
FIDELITY ?= standard
# Figure 14 sizes (see the figure14 target).
FIG14_SIZES ?= 25,36
FIG15_SIZES ?= 25,36
# One BLAS thread: the matrices are small (6N <= 600) and on a busy 2-core machine a
# threaded 150x150 Cholesky takes 1-2 ms instead of 70 us. Override on the command line.
OPENBLAS_NUM_THREADS ?= 1
OMP_NUM_THREADS ?= 1
export OPENBLAS_NUM_THREADS OMP_NUM_THREADS

.PHONY: quick install test test-nojit test-all bench stability stability-map figure3 figure4 figure5 \
        figure14 figure6 figure7 figure8 figure9 figure15 report clean clean-cache two-sphere-tables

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

## Speed and memory benchmarks (pytest-benchmark), saved under .benchmarks/. The files are
## benchmarks/bench_*.py, which pytest's default test_*.py pattern would not collect.
bench: install
	$(VPY) -m pytest benchmarks -q -o python_files='bench_*.py' --benchmark-only --benchmark-autosave \
	    --benchmark-columns=min,median,mean,rounds

## The main job: stability analysis + figure 3 at quick fidelity (~1 min on 2 cores), then the report.
quick: install
	$(VPY) reproductions/stability.py
	$(VPY) reproductions/parameters.py
	$(VPY) reproductions/figure3.py --fidelity quick; status=$$?; \
	    $(MAKE) --no-print-directory report; exit $$status

## Linear stability analysis of paper section 3.3 (figures 12, 13).
stability: install
	$(VPY) reproductions/stability.py
	$(VPY) reproductions/parameters.py

stability-map: install
	$(VPY) -m sdrepro stability map

figure3: install
	$(VPY) reproductions/figure3.py --fidelity $(FIDELITY)

figure4: install
	$(VPY) reproductions/figure4.py --fidelity $(FIDELITY)

figure5: install
	$(VPY) reproductions/figure5.py --fidelity $(FIDELITY)

## Figure 14: N = 25 (figure 3's runs) and 36 by default (~1 h at standard); the paper's full
## study adds N = 81 and 100: make figure14 FIG14_SIZES=25,36,81,100 (~6 h more on 2 cores).
figure14: install
	$(VPY) reproductions/figure14.py --fidelity $(FIDELITY) --sizes $(FIG14_SIZES)

figure6: install
	$(VPY) reproductions/figure6.py --fidelity $(FIDELITY)

figure7: install
	$(VPY) reproductions/figure7.py --fidelity $(FIDELITY)

figure8: install
	$(VPY) reproductions/figure8.py --fidelity $(FIDELITY)

figure9: install
	$(VPY) reproductions/figure9_10.py --fidelity $(FIDELITY)

## Figures 15-16 at 20 1/s: N = 25 and 36 by default (their starts come from figure 3 and
## figure 14); N = 81 and 100 (make figure15 FIG15_SIZES=25,36,81,100) need figure 14's
## N = 81 / 100 runs and cost ~10-20 s per strain unit each.
figure15: install
	$(VPY) reproductions/figure15_16.py --fidelity $(FIDELITY) --sizes $(FIG15_SIZES)

## Regenerate the Jeffrey-Onishi coefficient tables shipped in sdrepro/data/ (~10 min, 1.5 GB).
two-sphere-tables: install
	$(VPY) tools/generate_two_sphere_tables.py --M 600

## Gather every verdict table under results/ into results/REPORT.md.
report: install
	$(VPY) -c "from sdrepro.validation import collect_report, atomic_write_text; atomic_write_text('results/REPORT.md', collect_report('results')); print(open('results/REPORT.md').read())"

## Remove numba's on-disk cache (needed after editing a jitted kernel that others call).
clean-cache:
	find sdrepro -name '*.nbi' -delete -o -name '*.nbc' -delete

clean: clean-cache
	rm -rf results .pytest_cache .benchmarks

.PHONY: check-docs
## Every docs/theory.md citation in the tree names a section that exists (also part of make test).
check-docs: install
	$(VPY) tools/check_doc_citations.py --strict

## The parameter claims of section 2 / Table 1 (R0, tau, tau1, phi_a, gdot*/gdot, Pe) and N3
## (~1 s; also run by quick and stability).
.PHONY: parameters
parameters: install
	$(VPY) reproductions/parameters.py

## Benchmark tracking (issue 16 item 4). `make bench-compare` runs the benchmarks as `make bench`
## does (and saves them), compares each with the committed baseline $(BENCH_BASELINE) and fails
## when any benchmark's minimum over its rounds is more than BENCH_FAIL slower (the threshold and
## its justification from the measured run-to-run noise: benchmarks/baseline/MACHINE.md).
## `make bench-readme` renders the README's per-step table from the baseline (tools/bench_table.py);
## `make bench-baseline` makes the latest saved run (`make bench`) the new baseline.
BENCH_BASELINE ?= benchmarks/baseline/baseline.json
BENCH_FAIL ?= min:500%
.PHONY: bench-compare bench-readme bench-baseline
bench-compare: install
	$(VPY) -m pytest benchmarks -q -o python_files='bench_*.py' --benchmark-only --benchmark-autosave \
	    --benchmark-columns=min,median,mean,rounds \
	    --benchmark-compare=$(BENCH_BASELINE) --benchmark-compare-fail=$(BENCH_FAIL)

bench-readme: install
	$(VPY) tools/bench_table.py $(BENCH_BASELINE) --readme README.md

bench-baseline: install
	@f=$$(ls -t .benchmarks/*/*.json 2>/dev/null | head -1); \
	    test -n "$$f" || { echo "bench-baseline: no saved run under .benchmarks/: run make bench first"; exit 2; }; \
	    echo "bench-baseline: $$f -> $(BENCH_BASELINE)"; cp "$$f" $(BENCH_BASELINE)
	$(VPY) tools/bench_table.py $(BENCH_BASELINE) --machine benchmarks/baseline/MACHINE.md
	$(VPY) tools/bench_table.py $(BENCH_BASELINE) --readme README.md

.PHONY: floquet
## Floquet exponents of layered states with the full SD model (beyond the paper, issue 15):
## lattice N = 25, 36, 81, 100 and the layered-state FTLE (N = 25), claims X1-X3; results/floquet/.
floquet: install
	$(VPY) reproductions/floquet.py

.PHONY: scaling
## Full-SD cost against N = 25 ... 1600 (benchmarks/bench_scaling.py: step, far-field refresh, peak
## memory; 3.3 min on 2 cores beside other runs, 3.8 GB at N = 1600), then the fitted exponents and
## results/scaling/scaling.{json,png} (tools/scaling_report.py). A plain `make bench` stops at
## N = 400 (SDREPRO_SCALING_MAX_N, default 400).
SCALING_MAX_N ?= 1600
scaling: install
	SDREPRO_SCALING_MAX_N=$(SCALING_MAX_N) $(VPY) -m pytest benchmarks/bench_scaling.py -q -o python_files='bench_*.py' \
	    --benchmark-only --benchmark-autosave --benchmark-columns=min,rounds
	$(VPY) tools/scaling_report.py

## Ensembles (issue 14): figure 3's sequential protocol over ENSEMBLE_K histories (own random
## starts, seeds 1997 + 2k / 1998 + 2k) on a dask LocalCluster (ENSEMBLE_WORKERS, default one
## per core) or a running scheduler (ENSEMBLE_SCHEDULER=tcp://host:8786); histories under
## results/ensemble/figure3[-<fidelity>]/h<kk>/, the ensemble verdicts in its verdicts.json.
## ENSEMBLE_FLAGS=--refine-critical adds 11, 13, 14 1/s (V4 on a 1 1/s grid; folder
## figure3-refined). `make ensemble-onset`: figures 6, 7, 8, 9's claims over ONSET_K perturbation
## histories of the onset protocol (1e-10 a displacements of the ordered start).
ENSEMBLE_K ?= 8
ENSEMBLE_FIDELITY ?= standard
ENSEMBLE_WORKERS ?=
ENSEMBLE_SCHEDULER ?=
ENSEMBLE_FLAGS ?=
ONSET_K ?= 4
ENSEMBLE_OPTS = --fidelity $(ENSEMBLE_FIDELITY) $(if $(ENSEMBLE_WORKERS),--workers $(ENSEMBLE_WORKERS)) \
    $(if $(ENSEMBLE_SCHEDULER),--scheduler $(ENSEMBLE_SCHEDULER))
.PHONY: ensemble ensemble-onset
ensemble: install
	$(VPY) reproductions/figure3.py $(ENSEMBLE_OPTS) --histories $(ENSEMBLE_K) $(ENSEMBLE_FLAGS)

ensemble-onset: install
	status=0; for f in figure6 figure7 figure8 figure9_10; do \
	    $(VPY) reproductions/$$f.py $(ENSEMBLE_OPTS) --histories $(ONSET_K) --quiet || status=1; done; exit $$status

## The accuracy atlas (issue 17 items 1-2): error and cost of every numerical knob on eta-bar
## (ordered, disordered) and the lattice Floquet exponent, the N1/N2 verdicts and the standard
## the atlas picks -> results/accuracy/ (2.5 min on an idle 2-core machine, ~8 min under load;
## resumes when interrupted). ACCURACY_ARGS=--full adds the Delta y_D growth rate and the onset
## time at 20 1/s over histories (hours); ACCURACY_ARGS="--observables growth_rate --knobs t_inv"
## runs a part.
ACCURACY_ARGS ?=
.PHONY: accuracy
accuracy: install
	$(VPY) reproductions/accuracy.py $(ACCURACY_ARGS)

# issue 17 item 5: Delta y_D growth at 20 1/s for N = 400 (long: ~1 h layered on 2 cores, resumable)
large-n: install
	OPENBLAS_NUM_THREADS=2 $(VPY) reproductions/large_n.py $(LARGE_N_ARGS)
