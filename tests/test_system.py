"""Tests of sdrepro.hydro.system: the backends of the one contract are equal to each other,
and the one Cholesky raises the one error type with its diagnosis."""

import numpy as np
import pytest
import scipy.sparse as sp

from sdrepro.box import LeesEdwardsBox
from sdrepro.hydro import system
from sdrepro.hydro.pair_blocks import KK_TO_SD
from sdrepro.hydro.pair_correction import (
    ISOLATED_DIAGONAL,
    KINEMATIC_SCALARS,
    far_field_correction_table,
    kinematic_tables,
    pair_correction_table,
)
from sdrepro.hydro.two_sphere import MIN_GAP
from sdrepro.neighbors import pairs_within


def _config(n=14, seed=5):
    box = LeesEdwardsBox(10.0, 10.0)
    rng = np.random.default_rng(seed)
    g = (np.arange(4) + 0.5) * 2.5
    x = np.column_stack([np.tile(g, 4), np.repeat(g, 4)])[:n] + rng.uniform(-0.2, 0.2, (n, 2))
    x[1] = x[0] + np.array([2.0 + 1e-4, 0.0])  # one near-contact pair
    i, j, dr = pairs_within(x, box, 0.43, 4.0)
    return x, box, i, j, dr


def _tables(dr, far_field="none", form="exact"):
    r = np.hypot(dr[:, 0], dr[:, 1])
    table, _ = pair_correction_table(r, far_field, form, 4.0)
    return np.ascontiguousarray(table[:, 0::2]), np.ascontiguousarray(table[:, 1::2])


def test_dense_kinematic_and_sparse_backends_agree():
    x, box, i, j, dr = _config()
    n = len(x)
    assert len(i) > 20
    t11, t12 = _tables(dr)
    fp = np.zeros((n, 3))
    fp[:, :2] = np.random.default_rng(1).normal(size=(n, 2))
    # dense R, then its kinematic rows
    R = np.diag(np.tile(ISOLATED_DIAGONAL, n))
    system.add_pairs_dense_nb(R, i, j, dr, t11, t12, KK_TO_SD)
    np.testing.assert_array_equal(R, R.T)
    rvv_d, rhs_d = np.empty((3 * n, 3 * n)), np.empty(3 * n)
    system.kinematic_system_nb(R, fp, rvv_d, rhs_d)
    # kinematic backend over the same background: the same additions in the same order
    R0 = np.diag(np.tile(ISOLATED_DIAGONAL, n))
    rvv_k, rhs_k = np.empty((3 * n, 3 * n)), np.empty(3 * n)
    system.kinematic_system_nb(R0, fp, rvv_k, rhs_k)
    system.add_pairs_kinematic_nb(rvv_k, rhs_k, i, j, dr, t11, t12, KK_TO_SD)
    np.testing.assert_array_equal(rvv_k, rvv_d)
    np.testing.assert_allclose(rhs_k, rhs_d, rtol=1e-14, atol=1e-14)
    # sparse triplets over R_iso
    nnz = 3 * n + 36 * len(i)
    rows, cols = np.empty(nnz, np.int64), np.empty(nnz, np.int64)
    vals, rhs_s = np.empty(nnz), np.empty(3 * n)
    assert system.pair_triplets_nb(n, i, j, dr, t11, t12, KK_TO_SD, fp, rows, cols, vals, rhs_s) == nnz
    A = sp.csc_matrix((vals, (rows, cols)), shape=(3 * n, 3 * n)).toarray()
    np.testing.assert_allclose(A, rvv_d, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(rhs_s, rhs_d, rtol=1e-14, atol=1e-14)
    # stresslet rows: dense R against the sparse backend
    v = np.linalg.solve(rvv_d, rhs_d)
    s_d, s_s = np.empty((n, 3)), np.empty((n, 3))
    system.stresslets_nb(R, v, s_d)
    system.sparse_stresslets_nb(n, i, j, dr, t11, t12, KK_TO_SD, v, s_s)
    # sums of terms of size max|R| max|v| (the near-contact pair) cancel: round-off relative to those
    np.testing.assert_allclose(s_s, s_d, rtol=0, atol=1e-14 * np.max(np.abs(R)) * np.max(np.abs(v)))


def test_kinematic_exact_backend_equals_the_table_backend():
    """Scalars made per pair (fused/two-sum) against the tables of far_field_correction_table."""
    x, box, i, j, dr = _config(seed=9)
    n = len(x)
    r = np.hypot(dr[:, 0], dr[:, 1])
    table = far_field_correction_table(r, "exact")
    table[:, KINEMATIC_SCALARS:] = 0.0  # the M letters enter no kinematic entry
    t11, t12 = np.ascontiguousarray(table[:, 0::2]), np.ascontiguousarray(table[:, 1::2])
    rvv_t, rhs_t = np.zeros((3 * n, 3 * n)), np.zeros(3 * n)
    system.add_pairs_kinematic_nb(rvv_t, rhs_t, i, j, dr, t11, t12, KK_TO_SD)
    rvv_e, rhs_e = np.zeros((3 * n, 3 * n)), np.zeros(3 * n)
    system.add_pairs_kinematic_exact_nb(rvv_e, rhs_e, i, j, dr, MIN_GAP, *kinematic_tables(), KK_TO_SD)
    scale = np.max(np.abs(rvv_t))
    assert scale > 100.0  # the near-contact pair is there
    np.testing.assert_allclose(rvv_e, rvv_t, rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(rhs_e, rhs_t, rtol=0, atol=1e-13 * scale)


def test_one_error_type_under_every_old_name():
    from sdrepro import engine
    from sdrepro.hydro import resistance

    assert engine.ResistanceError is system.ResistanceError is resistance.NotPositiveDefiniteError
    assert issubclass(system.ResistanceError, RuntimeError) and issubclass(system.ResistanceError, ValueError)


def test_cholesky_diagnoses_an_indefinite_matrix():
    x, box, i, j, dr = _config()
    n = len(x)
    A = np.eye(3 * n)
    A[3 * 5 + 1, 3 * 5 + 1] = -2.0

    def diagnosis(reason, pivot):
        return system.diagnose(A, reason, positions=x, box=box, strain=0.43, pivot=pivot)

    with pytest.raises(system.ResistanceError,
                       match=r"not SPD \(LAPACK dpotrf info = 17\); Cholesky failed at pivot 17 "
                             r"\(particle 5 .*smallest eigenvalue -2.000e\+00.*minimum gap 1.000e-04 a "
                             r"between particles 0 and 1; likely causes.*at strain 0.43"):
        system.cholesky(A, diagnosis=diagnosis)
    assert system.cholesky(A, check=False) is None
    with pytest.raises(system.ResistanceError, match="not SPD"):
        system.cholesky(np.full((2, 2), np.nan))
    c = system.cholesky(np.diag([4.0, 9.0]))
    np.testing.assert_allclose(system.solve_cholesky(c, np.array([4.0, 9.0])), [1.0, 1.0])
    with pytest.raises(system.ResistanceError, match="non-finite"):
        system.solve_cholesky(c, np.array([np.nan, 1.0]))
    assert system.solve_cholesky(c, np.array([np.nan, 1.0]), check=False) is None
