"""The matrix-free spectral (NUFFT) Ewald far field against the dense Ewald mobility."""
from __future__ import annotations

import math

import numpy as np
import pytest

from sdrepro.hydro.far_field import mobility
from sdrepro.hydro.spectral_ewald import SpectralEwaldMobility


def _jittered_lattice(n: int, seed: int = 3):
    side = int(round(math.sqrt(n)))
    h = math.sqrt(n * math.pi / 0.74)          # phi_a = 0.74 (paper Table 1)
    g = np.arange(side) * h / side
    pos = np.array([(x, y) for x in g for y in g])
    return pos + np.random.default_rng(seed).uniform(-0.3, 0.3, pos.shape), h


@pytest.fixture(scope="module")
def n100():
    pos, h = _jittered_lattice(100)
    op = SpectralEwaldMobility(pos, (h, h), strain=0.37)
    return pos, h, op


def test_matches_the_dense_mobility_at_n100(n100):
    """docs/fast_far_field.md: the prototype's product equals M∞·L of far_field to 1e-6."""
    pos, h, op = n100
    M = mobility(pos, (h, h), strain=0.37)
    rng = np.random.default_rng(0)
    for _ in range(2):
        loads = rng.normal(size=6 * pos.shape[0])
        ref = M @ loads
        err = np.max(np.abs(op.apply(loads) - ref)) / np.max(np.abs(ref))
        assert err < 1e-6, err


def test_symmetric_operator(n100):
    """M∞ is symmetric: u·(M v) = v·(M u), from the NUFFT route alone."""
    pos, h, op = n100
    rng = np.random.default_rng(1)
    u, v = rng.normal(size=(2, 6 * pos.shape[0]))
    a, b = u @ op.apply(v), v @ op.apply(u)
    assert abs(a - b) <= 1e-9 * max(abs(a), 1.0)


def test_splitting_parameter_does_not_change_the_operator():
    """Independent of the dense code: two Ewald splits (λ = 1 and λ = 2) give one operator."""
    pos, h = _jittered_lattice(25, seed=5)
    a = SpectralEwaldMobility(pos, (h, h), strain=0.1, z_cell=10 * h, xi=1.0)
    b = SpectralEwaldMobility(pos, (h, h), strain=0.1, z_cell=10 * h, xi=2.0)
    loads = np.random.default_rng(2).normal(size=6 * 25)
    ua, ub = a.apply(loads), b.apply(loads)
    assert np.max(np.abs(ua - ub)) < 1e-8 * np.max(np.abs(ua))


def test_bad_input_named():
    with pytest.raises(ValueError, match="cell"):
        SpectralEwaldMobility(np.zeros((2, 2)) + [[0, 0], [1, 3]], (0.0, 5.0))
    op = SpectralEwaldMobility(np.array([[0.0, 0.0], [2.5, 2.5]]), (5.0, 5.0), z_cell=20.0)
    with pytest.raises(ValueError, match="loads"):
        op.apply(np.zeros(6))
