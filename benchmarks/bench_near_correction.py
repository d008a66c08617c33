"""Benchmarks of the engine's per-pair near-field correction R2B − R2B∞ (pytest-benchmark).

Run: ``make bench`` (or ``.venv/bin/python -m pytest benchmarks/bench_near_correction.py
--benchmark-only``). Two ways to the 16 kinematic scalars of one pair, each timed inside
a numba loop as the engine calls them, over gaps log-uniform in [1e-3, 2) a (the range
the pairs of a dense monolayer within the 4 a cutoff cover):

* ``fused``: ``near_correction.near_correction_into`` (singular part + one polynomial);
* ``two_sum``: the exact tables' kernel (``two_sphere.exact_kernel``) minus the R2B∞
  Chebyshev interpolant (``two_body_far.r2b_inf_cheb_into``), the path it replaced.

``ns_per_pair`` (extra info) is the mean time over the number of pairs.
"""

import numpy as np
import pytest
from numba import njit

from sdrepro.hydro.near_correction import SINGULAR, near_correction_into, powers
from sdrepro.hydro.pair_correction import kinematic_tables
from sdrepro.hydro.two_body_far import r2b_inf_cheb_into
from sdrepro.hydro.two_sphere import exact_kernel

N_PAIRS = 50_000


@njit(cache=True)
def _fused_loop(xi, powers, g, out):
    acc = 0.0
    for k in range(xi.shape[0]):
        near_correction_into(xi[k], powers, g, out)
        acc += out[0]
    return acc


@njit(cache=True)
def _two_sum_loop(xi, g, near, panels, far, edges, coef, out):
    inf = np.empty(out.shape[0])
    acc = 0.0
    for k in range(xi.shape[0]):
        exact_kernel(xi[k], g, near, panels, far, out)
        r2b_inf_cheb_into(2.0 + xi[k], edges, coef, inf)
        acc += out[0] - inf[0]
    return acc


def _gaps(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.exp(rng.uniform(np.log(1e-3), np.log(1.999), n))


@pytest.mark.parametrize("path", ["fused", "two_sum"])
def test_bench_near_correction_per_pair(benchmark, path):
    xi = _gaps(N_PAIRS)
    out = np.empty(16)
    if path == "fused":
        args, fn = (xi, powers(), SINGULAR, out), _fused_loop
    else:
        g, near, panels, far, edges, coef, _ = kinematic_tables()
        args, fn = (xi, g, near, panels, far, edges, coef, out), _two_sum_loop
    benchmark.pedantic(fn, args=args, warmup_rounds=1, rounds=20)
    benchmark.extra_info["ns_per_pair"] = benchmark.stats.stats.mean / N_PAIRS * 1e9
