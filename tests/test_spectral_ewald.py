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


def test_sparse_real_space_is_the_dense_sum(n100):
    """The pair blocks within r_c (a cell list) applied to loads give the dense real-space sum
    plus the self terms applied to them; and a cell smaller than 2 r_c (every pair, several
    images each) too."""
    from sdrepro.hydro import ewald_sums
    from sdrepro.hydro.far_field import self_block

    for pos, h, op in (n100, (*_jittered_lattice(9, seed=7), None)):
        if op is None:
            op = SpectralEwaldMobility(pos, (h, h), strain=0.21, z_cell=10 * h)
            assert 2 * op.r_cut >= h  # the all-pairs branch
        else:
            assert 2 * op.r_cut < h and len(op.pairs[0]) < pos.shape[0] ** 2 / 4  # sparse
        n = pos.shape[0]
        dense = np.zeros((6 * n, 6 * n))
        c, p = ewald_sums.erfc_iterate_coefficients(op.lam)
        ewald_sums.real_space_sum(np.ascontiguousarray(pos), h, h, op.delta, op.zc, op.lam, op.r_cut, c, p,
                                  False, 0, dense)
        dense += np.kron(np.eye(n), self_block(op.lam))
        loads = np.random.default_rng(4).normal(size=6 * n)
        ref = dense @ loads
        np.testing.assert_allclose(op.apply_real(loads), ref, rtol=0, atol=1e-13 * np.abs(ref).max())


def test_integral_kz_presum_is_the_sum():
    """The k_z integral (Poisson summation, Gauss–Legendre in asinh) against the explicit
    k_z sum of the dense code, z_c = 25 h and 100 h, the smallest in-plane vectors of a
    1600-sphere cell (|k_par| = 2 pi / 82 a) up to the cutoff; the k_par = 0 vector keeps its sum."""
    from sdrepro.hydro import ewald_sums

    lam, kc = 1.0, 2.0 * (math.sqrt(math.log(1e10)) + 1.0)
    kpar = np.array([[0.0, 0.0], [2 * math.pi / 82.3, 0.0], [0.3, -0.2], [1.7, 2.2], [0.0, 0.95 * kc]])
    x, w = np.polynomial.legendre.leggauss(ewald_sums.KZ_INTEGRAL_NODES)
    for zc in (25 * 20.6, 100 * 20.6):
        weight = np.full(len(kpar), 1.0 / (20.6 * 20.6 * zc))
        ref_c, ref_s = np.zeros((2, len(kpar), 6, 6))
        got_c, got_s = np.zeros((2, len(kpar), 6, 6))
        ewald_sums.kz_presum_direct(kpar, weight, zc, lam, kc, ref_c, ref_s)
        ewald_sums.kz_presum_integral(kpar, weight, zc, lam, kc, x, w, got_c, got_s)
        # per entry against the largest multiplier (the Ewald tolerance is absolute per entry):
        # near the cutoff the sum's sharp end differs from the integral by ~1e-15 of that
        scale = max(np.abs(ref_c).max(), np.abs(ref_s).max())
        for q in range(1, len(kpar)):
            assert np.abs(ref_c[q]).max() > 0
            assert np.abs(got_c[q] - ref_c[q]).max() <= 1e-12 * scale, (zc, q)
            assert np.abs(got_s[q] - ref_s[q]).max() <= 1e-12 * scale, (zc, q)
        # and the smallest vectors, which carry most of the sum, to 1e-12 of their own size
        for q in (1, 2):
            own = max(np.abs(ref_c[q]).max(), np.abs(ref_s[q]).max())
            assert np.abs(got_c[q] - ref_c[q]).max() <= 1e-12 * own, (zc, q)
        np.testing.assert_array_equal(got_c[0], ref_c[0])  # k_par = 0: the same sum


def test_near_field_matrix_is_the_engines_pair_part():
    """The sparse R_nf is the pair part that ``engine.assemble_ewald_exact`` adds to (M∞)⁻¹
    (a jittered lattice with overlapping, floored pairs: entries up to ~1/MIN_GAP)."""
    from sdrepro.box import LeesEdwardsBox
    from sdrepro.engine import assemble_ewald_exact
    from sdrepro.hydro.spectral_ewald import near_field_matrix

    pos, h = _jittered_lattice(25, seed=8)
    box = LeesEdwardsBox(h, h)
    rnf = near_field_matrix(pos, box, 0.3, cutoff=4.0)
    dense, _ = assemble_ewald_exact(pos, box, 0.3, np.zeros((150, 150)), 4.0)
    assert rnf.nnz > 0
    # the same blocks; the sparse matrix sums a sphere's pairs in another order
    np.testing.assert_allclose(rnf.toarray(), dense, rtol=0, atol=1e-14 * np.abs(dense).max())


def test_saddle_point_solve_gives_the_dense_velocities():
    """GMRES on the saddle point (matrix-free M∞, sparse R_nf) against the dense solve of
    ((M∞)⁻¹ + R_nf)_VV V = R_VE ℰ + F_p, a random 36-sphere state at φ_a = 0.74 with forces."""
    from sdrepro.box import LeesEdwardsBox
    from sdrepro.engine import random_positions
    from sdrepro.hydro.far_field import resistance
    from sdrepro.hydro.spectral_ewald import near_field_matrix, solve_saddle_point
    from sdrepro.hydro.system import kinematic_system_nb

    n = 36
    h = math.sqrt(n * math.pi / 0.74)
    box = LeesEdwardsBox(h, h)
    pos = random_positions(n, box, np.random.default_rng(5))
    op = SpectralEwaldMobility(pos, (h, h), strain=0.0)
    rnf = near_field_matrix(pos, box, 0.0)
    forces = np.random.default_rng(1).normal(size=(n, 2))
    v, iterations = solve_saddle_point(op, rnf, forces, rtol=1e-11)
    R = resistance(pos, (h, h), 0.0, z_cell=100 * h, tol=1e-10) + rnf.toarray()
    fp = np.zeros((n, 3))
    fp[:, :2] = forces
    rvv, rhs = np.empty((3 * n, 3 * n), order="F"), np.empty(3 * n)
    kinematic_system_nb(R, fp, rvv, rhs)
    ref = np.linalg.solve(rvv, rhs).reshape(n, 3)
    assert 2 < iterations < 200
    np.testing.assert_allclose(v, ref, rtol=0, atol=1e-8 * np.abs(ref).max())
    with pytest.raises(RuntimeError, match="maxiter"):
        solve_saddle_point(op, rnf, forces, rtol=1e-11, maxiter=3)
