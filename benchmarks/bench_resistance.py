"""Speed of the dense resistance assembly and of its Cholesky factorisation.

pytest-benchmark; not collected by ``make test`` (run ``make bench``).
Configuration: square lattice at φ_a = 0.74 (spacing (π/φ_a)^½ = 2.0606 a),
perturbed by ±0.01 a, sheared cell at strain 0.3, cutoff 4 a.

* assembly: ``far_field="none"``, ``lubrication="exact"`` (pair search,
  scalar table, lift into the dense 6N × 6N matrix);
* Cholesky: of the same-sized matrix in the ``"singular"`` mode — the
  pairwise-additive ``"exact"`` matrix is indefinite at this density (see
  ``sdrepro.hydro.resistance``), and the factorisation cost depends only on N.
"""

import math

import numpy as np
import pytest

from sdrepro.box import LeesEdwardsBox
from sdrepro.hydro.resistance import build_resistance, cholesky_factor

PHI_A = 0.74
NS = [25, 100, 1000]


def _config(n):
    side = int(round(math.sqrt(n)))
    spacing = math.sqrt(math.pi / PHI_A)
    g = (np.arange(side) + 0.5) * spacing
    pos = np.array([[x, y] for x in g for y in g])
    pos += np.random.default_rng(n).uniform(-0.01, 0.01, pos.shape)
    return pos, LeesEdwardsBox(side * spacing, side * spacing)


@pytest.mark.parametrize("n", NS)
def test_bench_assembly(benchmark, n):
    form = "exact"
    pos, box = _config(n)
    build_resistance(pos, box, 0.3, "none", form, 4.0)  # warm-up (numba compile)
    res = benchmark.pedantic(
        build_resistance, args=(pos, box, 0.3, "none", form, 4.0), rounds=5 if n < 1000 else 3,
        iterations=1, warmup_rounds=1,
    )
    assert res.i.size > 0


@pytest.mark.parametrize("n", NS)
def test_bench_assembly_singular(benchmark, n):
    pos, box = _config(n)
    build_resistance(pos, box, 0.3, "none", "singular", 4.0)
    benchmark.pedantic(
        build_resistance, args=(pos, box, 0.3, "none", "singular", 4.0), rounds=5, iterations=1,
        warmup_rounds=1,
    )


@pytest.mark.parametrize("n", NS)
def test_bench_cholesky(benchmark, n):
    pos, box = _config(n)
    res = build_resistance(pos, box, 0.3, "none", "singular", 4.0)
    benchmark.pedantic(cholesky_factor, args=(res.matrix, res), rounds=3 if n == 1000 else 10,
                       iterations=1, warmup_rounds=1)
