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
    kinematic_correction_nb,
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


def _kinematic_rows_by_6x6_blocks(rvv, rhs, i, j, dr, t11, t12):
    """The kinematic rows as the 6 x 6 contract blocks give them (``system.pair_block_k_nb``,
    the builder of releases before the kinematic-only kernel), in Python: per pair the blocks
    (i, i), (j, j), (i, j) and the transpose (j, i), R_VV += blk[:3, :3], rhs += blk[:3, 4]/sqrt 2."""
    s = 1.0 / np.sqrt(2.0)
    blk = np.empty((6, 6))
    for m in range(len(i)):
        r = np.sqrt(dr[m, 0] ** 2 + dr[m, 1] ** 2)
        dx, dy = dr[m, 0] / r, dr[m, 1] / r
        for k in range(3):
            system.pair_block_k_nb(k, t11[m], t12[m], KK_TO_SD, dx, dy, blk)
            a0 = j[m] if k == 1 else i[m]
            b0 = i[m] if k == 0 else j[m]
            for p in range(3):
                rhs[3 * a0 + p] += s * blk[p, 4]
                for q in range(3):
                    rvv[3 * a0 + p, 3 * b0 + q] += blk[p, q]
            if k == 2:
                for p in range(3):
                    rhs[3 * j[m] + p] += s * blk[4, p]
                    for q in range(3):
                        rvv[3 * j[m] + p, 3 * i[m] + q] += blk[q, p]


def _sheared_contact_config(seed):
    """Random pairs in a sheared cell (strain 0.37): tangent, near-contact (gaps 1e-12 .. 1e-3 a,
    one below the gap floor) and pairs across the y boundary, besides ordinary ones (to 5 a)."""
    box = LeesEdwardsBox(11.0, 10.0)
    strain = 0.37
    rng = np.random.default_rng(seed)
    x = rng.uniform(0.0, [11.0, 10.0], (24, 2))
    for k, gap in enumerate([0.0, 1e-12, 1e-9, 1e-6, 1e-3, 0.5 * MIN_GAP]):  # pairs (2k, 2k + 1)
        th = rng.uniform(0, 2 * np.pi)
        x[2 * k + 1] = x[2 * k] + (2.0 + gap) * np.array([np.cos(th), np.sin(th)])
    x[12] = [3.0, 0.2]  # across the bottom/top boundary: the image of 13 sits just below 12
    x[13] = [3.0 + 0.37 * 11.0 + 0.4, 10.0 - 1.6]
    x = box.wrap(x, strain)
    i, j, dr = pairs_within(x, box, strain, 5.0)  # gaps past 2 a too: the two-sum scalars
    r = np.sqrt(dr[:, 0] ** 2 + dr[:, 1] ** 2)  # as the builders take it (not hypot: the last bit)
    y = x[:, 1]
    across = np.abs(y[j] - y[i]) > 5.0  # the minimum image crosses the y boundary
    return len(x), i, j, dr, r, across


@pytest.mark.parametrize("seed", [3, 4, 5])
def test_kinematic_kernel_is_bitwise_the_6x6_block_path(seed):
    """The kinematic-only kernel (``pair_blocks.kinematic_entries_nb`` through
    ``add_pairs_kinematic_nb`` / ``add_pairs_kinematic_exact_nb``) adds into R_VV and rhs
    bitwise what the 6 x 6 blocks of ``pair_block_nb`` add, on random scalars and on the
    exact pair scalars of tangent, near-contact, floored and boundary-crossing pairs."""
    n, i, j, dr, r, across = _sheared_contact_config(seed)
    assert np.any(across) and np.min(r) < 2.0 + MIN_GAP and np.max(r) > 4.0 and len(i) > 40
    rng = np.random.default_rng(seed)
    rvv0 = rng.normal(size=(3 * n, 3 * n))  # a background to add onto (the far field's place)
    rhs0 = rng.normal(size=3 * n)
    # random scalars of every size (the M letters too: they must not enter)
    t11 = rng.normal(size=(len(i), 11)) * 10.0 ** rng.uniform(-3, 6, (len(i), 1))
    t12 = rng.normal(size=(len(i), 11)) * 10.0 ** rng.uniform(-3, 6, (len(i), 1))
    ref_v, ref_r = rvv0.copy(), rhs0.copy()
    _kinematic_rows_by_6x6_blocks(ref_v, ref_r, i, j, dr, t11, t12)
    for order in ("C", "F"):
        got_v, got_r = rvv0.copy(order=order), rhs0.copy()
        system.add_pairs_kinematic_nb(got_v, got_r, i, j, dr, t11, t12, KK_TO_SD)
        assert np.array_equal(got_v, ref_v) and np.array_equal(got_r, ref_r)
    # the exact per-pair scalars (the engine's stepping system), gaps floored at MIN_GAP
    tabs = kinematic_tables()
    e11, e12 = np.zeros((len(i), 11)), np.zeros((len(i), 11))
    floored = 0
    for m in range(len(i)):
        floored += kinematic_correction_nb(r[m], MIN_GAP, *tabs, np.empty(KINEMATIC_SCALARS),
                                           np.empty(KINEMATIC_SCALARS), np.empty(22), e11[m], e12[m])
    assert floored >= 2  # the tangent pair and the one below the floor
    ref_v, ref_r = rvv0.copy(), rhs0.copy()
    _kinematic_rows_by_6x6_blocks(ref_v, ref_r, i, j, dr, e11, e12)
    assert np.max(np.abs(ref_v - rvv0)) > 1e5  # the near-contact pairs are there
    got_v, got_r = np.asfortranarray(rvv0), rhs0.copy()
    assert system.add_pairs_kinematic_exact_nb(got_v, got_r, i, j, dr, MIN_GAP, *tabs, KK_TO_SD) == floored
    assert np.array_equal(got_v, ref_v) and np.array_equal(got_r, ref_r)


def test_kinematic_entries_are_the_6x6_blocks_entries():
    """Every entry ``pair_blocks.kinematic_entries_nb`` returns is bitwise its entry of
    ``pair_block_nb``'s block (both blocks, both signs), over random scalars and directions."""
    from sdrepro.hydro.pair_blocks import kinematic_entries_nb, pair_block_nb

    rng = np.random.default_rng(7)
    blk = np.empty((6, 6))
    for _ in range(200):
        s = rng.normal(size=11) * 10.0 ** rng.uniform(-3, 6)
        th = rng.uniform(0, 2 * np.pi)
        dx, dy = np.cos(th), np.sin(th)
        a00, a11, a01, b0, b1, yc, g20, g21, h2 = kinematic_entries_nb(s, KK_TO_SD, dx, dy)
        for off, sign in ((False, 1.0), (True, -1.0)):
            pair_block_nb(s, KK_TO_SD, dx, dy, off, blk)
            want = {(0, 0): a00, (1, 1): a11, (0, 1): a01, (1, 0): a01, (2, 0): b0, (2, 1): b1,
                    (0, 2): sign * b0, (1, 2): sign * b1, (2, 2): yc, (4, 0): g20, (4, 1): g21,
                    (0, 4): sign * g20, (1, 4): sign * g21, (4, 2): h2, (2, 4): h2}
            for (p, q), v in want.items():
                assert blk[p, q] == v, (p, q, off)
