"""Speed of the Ewald far-field mobility M∞ and of the factorisation of R∞.

pytest-benchmark; not collected by ``make test`` (run ``make bench``).
Configuration: the paper's density, square lattice at φ_a = 0.74 (spacing
(π/φ_a)^½ = 2.0606 a, N = 25 gives the paper's h = 10.30 a), perturbed by
±0.2 a, Lees–Edwards strain 0.3, z_cell = 100 h (paper §2), tol = 1e-10.

* build: :func:`sdrepro.hydro.far_field.mobility` (real-space sum,
  k_z-presummed reciprocal sum, self terms), targets N = 25 ≤ 10 ms and
  N = 100 ≤ 100 ms on the 2-core development machine;
* Cholesky: ``scipy.linalg.cho_factor`` of R∞ = (M∞)⁻¹, 6N × 6N (the cost of
  factorising R depends only on its size);
* resistance: :func:`sdrepro.hydro.far_field.resistance` (build, Cholesky of
  M∞, inverse);
* kinematic resistance: :func:`sdrepro.hydro.far_field.kinematic_resistance` (build,
  Cholesky of M∞ in the stresslet-first order, inverse of its kinematic 3N × 3N factor
  block, one solve), the rebuild the engine makes from ``engine.FACTORED_FAR_MIN_N`` on;
  beside ``resistance`` at the same N it is the saving of not forming the 6N × 6N inverse;
* resistance at the standard level's disordered far field (tol 1e-6, rebuilt every
  0.01 strain: ``sdrepro.runs.STANDARD_DISORDERED_FAR_FIELD``), N = 25: the rebuild that
  figure 3's disordered runs repeat 15,000 times each.
"""

import math

import numpy as np
import pytest
import scipy.linalg

from sdrepro.hydro import far_field

PHI_A = 0.74
NS = [25, 100, 400]


def _config(n):
    side = int(round(math.sqrt(n)))
    spacing = math.sqrt(math.pi / PHI_A)
    g = (np.arange(side) + 0.5) * spacing
    pos = np.array([[x, y] for x in g for y in g])
    pos += np.random.default_rng(n).uniform(-0.2, 0.2, pos.shape)
    return pos, (side * spacing, side * spacing)


def _rounds(n):
    return 20 if n <= 25 else (5 if n <= 100 else 2)


@pytest.mark.parametrize("n", NS)
def test_bench_build_mobility(benchmark, n):
    pos, cell = _config(n)
    far_field.mobility(pos, cell, 0.3)  # warm-up (numba compile / cache load)
    M = benchmark.pedantic(far_field.mobility, args=(pos, cell, 0.3), rounds=_rounds(n),
                           iterations=1, warmup_rounds=0)
    assert M.shape == (6 * n, 6 * n)


@pytest.mark.parametrize("n", NS)
def test_bench_cholesky_of_resistance(benchmark, n):
    pos, cell = _config(n)
    R = far_field.resistance(pos, cell, 0.3)
    benchmark.pedantic(scipy.linalg.cho_factor, args=(R,), kwargs={"lower": True},
                       rounds=_rounds(n), iterations=1, warmup_rounds=1)


@pytest.mark.parametrize("n", NS)
def test_bench_resistance(benchmark, n):
    pos, cell = _config(n)
    far_field.resistance(pos, cell, 0.3)
    R = benchmark.pedantic(far_field.resistance, args=(pos, cell, 0.3), rounds=_rounds(n),
                           iterations=1, warmup_rounds=0)
    assert R.shape == (6 * n, 6 * n)


@pytest.mark.parametrize("n", NS)
def test_bench_kinematic_resistance(benchmark, n):
    pos, cell = _config(n)
    far_field.kinematic_resistance(pos, cell, 0.3)
    K = benchmark.pedantic(far_field.kinematic_resistance, args=(pos, cell, 0.3), rounds=_rounds(n),
                           iterations=1, warmup_rounds=0)
    assert K.rvv.shape == (3 * n, 3 * n) and K.n_full == 0


@pytest.mark.parametrize("n", [25])
def test_bench_resistance_standard_disordered(benchmark, n):
    from sdrepro.runs import STANDARD_DISORDERED_FAR_FIELD

    tol = STANDARD_DISORDERED_FAR_FIELD["tol"]
    pos, cell = _config(n)
    far_field.resistance(pos, cell, 0.3, tol=tol)
    R = benchmark.pedantic(far_field.resistance, args=(pos, cell, 0.3), kwargs={"tol": tol},
                           rounds=200, iterations=1, warmup_rounds=0)
    assert R.shape == (6 * n, 6 * n)
