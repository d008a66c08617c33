"""Benchmarks of sdrepro.hydro.two_sphere (pytest-benchmark).

Run: ``.venv/bin/python -m pytest benchmarks/bench_two_sphere.py --benchmark-only``.
The per-call cost of :func:`scalars_into` is measured inside a numba loop
(as the engine calls it), over gaps spanning all of its representations
(near-contact expansion, Chebyshev panels, far-field series); the
``us_per_call`` extra-info field is the mean time divided by the number of
calls. Numba is compiled (warm-up round) before timing.
"""

import numpy as np
import pytest
from numba import njit

from sdrepro.hydro.two_sphere import FORM_CODES, scalar_table, scalars_into

N_CALLS = 20_000


@njit(cache=True)
def _call_loop(r, form_code, out):
    acc = 0.0
    for i in range(r.shape[0]):
        scalars_into(r[i], form_code, out)
        acc += out[0]
    return acc


def _radii(n, seed=0):
    rng = np.random.default_rng(seed)
    return 2.0 + 10.0 ** rng.uniform(-6.0, 1.0, size=n)  # xi from 1e-6 to 10


@pytest.mark.parametrize("form", ["exact", "lubrication"])
def test_bench_scalars_into(benchmark, form):
    r = _radii(N_CALLS)
    out = np.empty(22)
    code = FORM_CODES[form]
    benchmark.pedantic(_call_loop, args=(r, code, out), warmup_rounds=1, rounds=20)
    benchmark.extra_info["us_per_call"] = benchmark.stats.stats.mean / N_CALLS * 1e6


@pytest.mark.parametrize("form", ["exact", "lubrication"])
def test_bench_scalar_table_1000(benchmark, form):
    r = _radii(1000, seed=1)
    benchmark.pedantic(scalar_table, args=(r, form), warmup_rounds=1, rounds=50)
