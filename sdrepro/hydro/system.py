"""The one system builder: pair scalars lifted into the resistance, and its Cholesky.

Every resistance the package solves is a background plus a sum over pairs of
scalar tables (``sdrepro.hydro.pair_correction``), each pair placing four blocks
(the *contract*, equal-sphere rule, docs/theory.md section 1.3; ``pair_blocks``):

    (i, i) += B(s11, d),  (j, j) += B(s11, −d),  (i, j) += B(s12, d),  (j, i) += B(s12, d)ᵀ,

``d`` the unit vector from i to the minimum image of j, ``B`` =
``pair_blocks.pair_block_nb`` (:func:`pair_block_k_nb` gives block k of the
contract). Three backends write them:

* :func:`add_pairs_dense_nb`: the dense ``(6N, 6N)`` resistance R (per particle
  ``(U_x, U_y, Ω_z, E1, E2, E3)``);
* :func:`add_pairs_kinematic_nb` / :func:`add_pairs_kinematic_exact_nb`: only the
  kinematic block ``R_VV`` (3N × 3N) and ``rhs += R_VE·E`` (3N), the latter with the
  scalars made per pair (``pair_correction.kinematic_correction_nb``), without the 6N
  matrix or the tables; they make only the entries of B those rows read
  (``pair_blocks.kinematic_entries_nb``, the same values as B's), bitwise the 6 × 6 blocks' sums;
* :func:`pair_triplets_nb`: COO triplets of ``R_VV`` over ``R_iso`` and ``rhs`` for the
  sparse solve, with :func:`sparse_stresslets_nb` its stresslet rows.

They are tested equal to each other (``tests/test_system.py``). From a dense R,
:func:`kinematic_system_nb` takes ``R_VV`` and ``rhs = R_VE·E + F_p`` out and
:func:`stresslets_nb` the eq. (8) stresslets. E = (0, 1/√2, 0) per particle: the
imposed shear u = (y, 0, 0) in the basis (e1, e2, e3) (docs/theory.md sections 1.6, 5).

Factorisation: :func:`cholesky` (LAPACK dpotrf, SPD checked through the factor) and
:func:`solve_cholesky`; a failure raises :class:`ResistanceError` with the
diagnosis of :func:`diagnose` (the one error type of a non-SPD resistance).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.linalg.lapack import dpotrf, dpotrs

from sdrepro.hydro.pair_blocks import kinematic_entries_nb, pair_block_nb
from sdrepro.hydro.pair_correction import (
    ISOLATED_DIAGONAL,
    kinematic_correction_fused_nb,
    kinematic_correction_fused_pair_nb,
    kinematic_correction_nb,
)

__all__ = [
    "ResistanceError",
    "NotPositiveDefiniteError",
    "LIKELY_CAUSES",
    "diagnose",
    "cholesky",
    "solve_cholesky",
    "pair_block_k_nb",
    "add_pairs_dense_nb",
    "pair_triplets_full_nb",
    "add_pairs_kinematic_nb",
    "add_pairs_kinematic_exact_nb",
    "pair_triplets_nb",
    "sparse_stresslets_nb",
    "pair_stresslets_nb",
    "kinematic_system_nb",
    "stresslets_nb",
]


class ResistanceError(RuntimeError, ValueError):
    """A resistance (or its kinematic block R_VV) is not symmetric positive definite, or its
    solve gave non-finite values; the message holds the diagnosis (:func:`diagnose`).

    A ``RuntimeError`` (as ``engine.ResistanceError`` was) and a ``ValueError`` (as
    ``resistance.NotPositiveDefiniteError`` was), so handlers of either keep working.
    """


#: The name of earlier releases (``sdrepro.hydro.resistance``), kept for one release.
NotPositiveDefiniteError = ResistanceError

#: What usually makes a resistance indefinite, appended to every diagnosis.
LIKELY_CAUSES = ("likely causes: overlapping particles (turn on overlap_repulsion or reduce dt), "
                 "a far-field matrix refreshed too rarely (lower effects.far_field.t_inv), or a "
                 "lubrication cutoff beyond the cell")

#: A dense eigen-decomposition for the diagnosis costs seconds beyond this size.
_EIG_MAX = 1500


def diagnose(A, reason: str, *, what: str = "the kinematic resistance block R_VV", positions=None,
             box=None, strain=None, pairs=None, pivot: int = 0, block: int = 3) -> str:
    """The diagnosis of a matrix that failed its factorisation, as one message.

    Args:
        A: the (dense) matrix, or None when it is not at hand.
        reason: what failed ("LAPACK dpotrf info = 43", "3 non-positive pivots").
        what: how the message names the matrix.
        positions, box, strain: the configuration (the minimum gap over all pairs).
        pairs: a ``resistance.ResistanceMatrix`` (its pair list: the failing
            particle's closest partner, the smallest gap, the floored pairs).
        pivot: the failing 1-based pivot (dpotrf's info), 0 if unknown.
        block: unknowns per particle in ``A`` (3 for R_VV, 6 for R).
    """
    parts = [f"{what}{'' if A is None else f' ({A.shape[0]}x{A.shape[0]})'} is not SPD ({reason})"]
    particle = (pivot - 1) // block if pivot > 0 else None
    if particle is not None:
        parts.append(f"Cholesky failed at pivot {pivot} (particle {particle} in blocks of {block})")
    if A is not None:
        A = np.asarray(A)
        if not np.all(np.isfinite(A)):
            parts.append(f"{int(np.count_nonzero(~np.isfinite(A)))} entries are nan/inf")
        elif A.shape[0] <= _EIG_MAX:
            asym = float(np.max(np.abs(A - A.T)))
            w = np.linalg.eigvalsh(0.5 * (A + A.T))
            parts.append(f"smallest eigenvalue {w[0]:.3e}, largest {w[-1]:.3e}, max asymmetry {asym:.1e}")
    if pairs is not None and pairs.i.size:
        gaps = pairs.gaps
        mine = (pairs.i == particle) | (pairs.j == particle) if particle is not None else np.zeros(0, bool)
        if np.any(mine):
            k = np.flatnonzero(mine)[np.argmin(gaps[mine])]
            partner = int(pairs.j[k] if pairs.i[k] == particle else pairs.i[k])
            parts.append(f"particle {particle}'s closest partner is particle {partner} at gap {gaps[k]:.3e} a")
        k = int(np.argmin(gaps))
        parts.append(f"minimum gap {gaps[k]:.3e} a between particles {int(pairs.i[k])} and {int(pairs.j[k])}; "
                     f"{pairs.n_floored} pair(s) at the gap floor")
    elif positions is not None and len(positions) > 1:
        n = len(positions)
        i, j = np.triu_indices(n, 1)
        dr = box.minimum_image(positions[j] - positions[i], strain)
        gaps = np.hypot(dr[:, 0], dr[:, 1]) - 2.0
        k = int(np.argmin(gaps))
        parts.append(f"minimum gap {gaps[k]:.3e} a between particles {i[k]} and {j[k]}")
    parts.append(LIKELY_CAUSES)
    msg = "; ".join(parts)
    return msg + (f"; at strain {strain}" if strain is not None else "")


def cholesky(A, *, overwrite: bool = False, clean: bool = False, diagnosis=None, check: bool = True):
    """Lower Cholesky factor of the SPD matrix ``A`` (LAPACK dpotrf).

    SPD is checked through the factor: dpotrf's ``info`` and a finite last pivot.

    Args:
        A: ``(n, n)``; only its lower triangle is read. Fortran order with
            ``overwrite`` factorises in place.
        overwrite, clean: dpotrf's ``overwrite_a`` and ``clean`` (zero the upper triangle).
        diagnosis: ``(reason, pivot) -> message``, called on failure (default: a short
            message naming the reason).
        check: raise on failure; with ``check=False`` a failure returns None.

    Returns:
        The factor ``c`` (``A = c cᵀ`` in its lower triangle), or None (``check=False``).

    Raises:
        ResistanceError: not SPD (with the diagnosis).
    """
    c, info = dpotrf(A, lower=1, clean=int(clean), overwrite_a=int(overwrite))
    if info == 0 and np.isfinite(c[-1, -1]):
        return c
    if not check:
        return None
    reason = f"LAPACK dpotrf info = {info}" if info else "non-finite Cholesky factor"
    if diagnosis is None:
        raise ResistanceError(f"the matrix is not SPD ({reason})")
    raise ResistanceError(diagnosis(reason, int(info) if info > 0 else 0))


def solve_cholesky(c, b, *, what: str = "the kinematic solve", strain=None, check: bool = True):
    """``x`` with ``c cᵀ x = b`` (LAPACK dpotrs on the factor of :func:`cholesky`).

    Raises:
        ResistanceError: non-finite solution (nan/inf in the forces or the matrix);
        with ``check=False`` it returns None instead.
    """
    x, info = dpotrs(c, b, lower=1)
    if info == 0 and np.all(np.isfinite(x)):
        return x
    if not check:
        return None
    at = f" at strain {strain}" if strain is not None else ""
    raise ResistanceError(f"{what} gave non-finite values (dpotrs info = {info}){at}; "
                          "check the forces and the resistance for nan/inf")


# ---------------------------------------------------------------------------
# the contract and its backends
# ---------------------------------------------------------------------------


@njit(cache=True)
def pair_block_k_nb(k, t11, t12, factors, dx, dy, blk):
    """Block k of the contract into ``blk`` (6, 6): 0 → (i, i) = B(s11, d), 1 → (j, j) =
    B(s11, −d), 2 → (i, j) = B(s12, d), whose transpose is (j, i)."""
    if k == 0:
        pair_block_nb(t11, factors, dx, dy, False, blk)
    elif k == 1:
        pair_block_nb(t11, factors, -dx, -dy, False, blk)
    else:
        pair_block_nb(t12, factors, dx, dy, True, blk)


@njit(cache=True, inline="always")
def _unit(dr, m):
    r = math.sqrt(dr[m, 0] ** 2 + dr[m, 1] ** 2)
    return r, dr[m, 0] / r, dr[m, 1] / r


@njit(cache=True, inline="always")
def _block_origin(k, i, j):
    """Row and column of block k of pair (i, j) in the 6N × 6N matrix (:func:`pair_block_k_nb`'s
    numbering: 0 → (i, i), 1 → (j, j), 2 → (i, j); its transpose goes to (j, i))."""
    return 6 * (j if k == 1 else i), 6 * (i if k == 0 else j)


@njit(cache=True)
def add_pairs_dense_nb(M, ii, jj, dr, table11, table12, factors):
    """Dense backend: the pairs' blocks added into ``M`` (6N, 6N).

    Args:
        M: ``(6N, 6N)`` matrix, updated in place.
        ii, jj: ``(P,)`` particle indices of each pair.
        dr: ``(P, 2)`` separations ``x_j − x_i`` [a] (need not be unit).
        table11, table12: ``(P, 11)`` scalars of each pair.
        factors: ``(6,)`` letter multipliers (``pair_blocks.KK_TO_SD``).
    """
    blk = np.empty((6, 6))
    for m in range(ii.shape[0]):
        i = ii[m]
        j = jj[m]
        _, dx, dy = _unit(dr, m)
        for k in range(3):
            pair_block_k_nb(k, table11[m], table12[m], factors, dx, dy, blk)
            a0, b0 = _block_origin(k, i, j)
            for p in range(6):
                for q in range(6):
                    M[a0 + p, b0 + q] += blk[p, q]
            if k == 2:  # the transpose block (j, i)
                for p in range(6):
                    for q in range(6):
                        M[b0 + q, a0 + p] += blk[p, q]


@njit(cache=True)
def pair_triplets_full_nb(ii, jj, dr, table11, table12, factors, rows, cols, vals):
    """The pairs' 6N × 6N blocks of :func:`add_pairs_dense_nb` as triplets (144 a pair:
    (i, i), (j, j), (i, j) and its transpose (j, i)), for a sparse matrix
    (``rows``, ``cols``, ``vals`` of length 144 P; duplicates are summed by the caller's
    COO → CSR conversion)."""
    blk = np.empty((6, 6))
    t = 0
    for m in range(ii.shape[0]):
        i = ii[m]
        j = jj[m]
        _, dx, dy = _unit(dr, m)
        for k in range(3):
            pair_block_k_nb(k, table11[m], table12[m], factors, dx, dy, blk)
            a0, b0 = _block_origin(k, i, j)
            for p in range(6):
                for q in range(6):
                    rows[t] = a0 + p
                    cols[t] = b0 + q
                    vals[t] = blk[p, q]
                    t += 1
            if k == 2:
                for p in range(6):
                    for q in range(6):
                        rows[t] = b0 + q
                        cols[t] = a0 + p
                        vals[t] = blk[p, q]
                        t += 1


@njit(cache=True, inline="always")
def _add_vv(rvv, r0, c0, a00, a11, a01, b0, b1, yc, sign, transpose):
    """``rvv[r0:r0+3, c0:c0+3] += blk[:3, :3]`` of one contract block from its
    ``pair_blocks.kinematic_entries_nb`` (``sign`` = −1 off the diagonal), or ``+= blk[:3, :3]ᵀ``
    (``transpose``), as the 6 × 6 block would add it (column by column: ``rvv`` in Fortran order)."""
    sb0 = sign * b0
    sb1 = sign * b1
    rvv[r0, c0] += a00
    rvv[r0 + 1, c0] += a01
    rvv[r0, c0 + 1] += a01
    rvv[r0 + 1, c0 + 1] += a11
    rvv[r0 + 2, c0 + 2] += yc
    if transpose:
        rvv[r0 + 2, c0] += sb0
        rvv[r0 + 2, c0 + 1] += sb1
        rvv[r0, c0 + 2] += b0
        rvv[r0 + 1, c0 + 2] += b1
    else:
        rvv[r0 + 2, c0] += b0
        rvv[r0 + 2, c0 + 1] += b1
        rvv[r0, c0 + 2] += sb0
        rvv[r0 + 1, c0 + 2] += sb1


@njit(cache=True, inline="always")
def _add_kinematic(rvv, rhs, i, j, t11, t12, factors, dx, dy):
    """One pair's kinematic rows: R_VV blocks into ``rvv`` and R_VE·E into ``rhs``.

    Only the entries the kinematic rows read (``pair_blocks.kinematic_entries_nb``), the same
    values and the same additions in the same order as the contract's 6 × 6 blocks
    (:func:`pair_block_k_nb`) would make: ``rhs[3 i + p] += blk_ii[p, 4]/√2`` then
    ``blk_ij[p, 4]/√2``, ``rhs[3 j + p] += blk_jj[p, 4]/√2`` then ``blk_ij[4, p]/√2``, one addition
    per pair into each R_VV entry (bitwise the 6 × 6 path, tested)."""
    s = 1.0 / math.sqrt(2.0)
    i3 = 3 * i
    j3 = 3 * j
    # (i, i) = B(s11, d)
    a00, a11, a01, b0, b1, yc, g20, g21, h2 = kinematic_entries_nb(t11, factors, dx, dy)
    _add_vv(rvv, i3, i3, a00, a11, a01, b0, b1, yc, 1.0, False)
    rhs[i3] += s * g20
    rhs[i3 + 1] += s * g21
    rhs[i3 + 2] += s * h2
    # (j, j) = B(s11, -d)
    a00, a11, a01, b0, b1, yc, g20, g21, h2 = kinematic_entries_nb(t11, factors, -dx, -dy)
    _add_vv(rvv, j3, j3, a00, a11, a01, b0, b1, yc, 1.0, False)
    rhs[j3] += s * g20
    rhs[j3 + 1] += s * g21
    rhs[j3 + 2] += s * h2
    # (i, j) = B(s12, d), off the diagonal, and its transpose (j, i)
    a00, a11, a01, b0, b1, yc, g20, g21, h2 = kinematic_entries_nb(t12, factors, dx, dy)
    _add_vv(rvv, i3, j3, a00, a11, a01, b0, b1, yc, -1.0, False)
    _add_vv(rvv, j3, i3, a00, a11, a01, b0, b1, yc, -1.0, True)
    rhs[i3] += s * -g20  # blk_ij[0, 4] = -g20 (sign -1, exact)
    rhs[i3 + 1] += s * -g21
    rhs[i3 + 2] += s * h2
    rhs[j3] += s * g20
    rhs[j3 + 1] += s * g21
    rhs[j3 + 2] += s * h2


@njit(cache=True)
def add_pairs_kinematic_nb(rvv, rhs, ii, jj, dr, table11, table12, factors):
    """Kinematic backend: the pairs' R_VV blocks into ``rvv`` (3N, 3N) and R_VE·E into ``rhs``
    (3N), from scalar tables ``(P, 11)`` as :func:`add_pairs_dense_nb` takes them."""
    for m in range(ii.shape[0]):
        _, dx, dy = _unit(dr, m)
        _add_kinematic(rvv, rhs, ii[m], jj[m], table11[m], table12[m], factors, dx, dy)


@njit(cache=True)
def add_pairs_kinematic_exact_nb(rvv, rhs, ii, jj, dr, min_gap, g, near, panels, far, edges, coef,
                                 fused, factors):
    """Kinematic backend with the scalars of ``R2B_exact − R2B∞`` made per pair
    (``pair_correction.kinematic_correction_nb``; tables ``pair_correction.kinematic_tables()``),
    the engine's stepping system: no 6N x 6N matrix, no (P, 22) tables. Gaps floored at
    ``min_gap`` [a]; returns the number of floored pairs."""
    nk = g.shape[0]
    row = np.empty(nk)
    row_b = np.empty(nk)
    inf = np.empty(nk)
    inf_all = np.empty(22)
    t11 = np.zeros(11)  # the letters beyond the tables (M) stay 0: they enter no kinematic entry
    t12 = np.zeros(11)
    t11_b = np.zeros(11)
    t12_b = np.zeros(11)
    n_floored = 0
    npairs = ii.shape[0]
    m = 0
    while m < npairs:
        r, dx, dy = _unit(dr, m)
        if m + 1 < npairs:  # two pairs' scalars at once where both are in the fused table's range
            r_b, dx_b, dy_b = _unit(dr, m + 1)
            fa, fb = kinematic_correction_fused_pair_nb(r, r_b, min_gap, g, fused, row, row_b, t11, t12, t11_b,
                                                        t12_b)
            if fa >= 0:  # the pairs' additions in pair order, as one at a time
                _add_kinematic(rvv, rhs, ii[m], jj[m], t11, t12, factors, dx, dy)
                _add_kinematic(rvv, rhs, ii[m + 1], jj[m + 1], t11_b, t12_b, factors, dx_b, dy_b)
                n_floored += fa + fb
                m += 2
                continue
        floored = kinematic_correction_fused_nb(r, min_gap, g, fused, row, t11, t12)
        if floored < 0:  # the gap beyond the fused table (a cutoff > 4 a): the two-sum path
            floored = kinematic_correction_nb(r, min_gap, g, near, panels, far, edges, coef, fused, row,
                                              inf, inf_all, t11, t12)
        n_floored += floored
        _add_kinematic(rvv, rhs, ii[m], jj[m], t11, t12, factors, dx, dy)
        m += 1
    return n_floored


@njit(cache=True)
def pair_triplets_nb(n, ii, jj, dr, t11, t12, factors, fp, rows, cols, vals, rhs):
    """Sparse backend: COO triplets of R_VV and rhs = R_VE·E + F_p for R = R_iso + Σ pairs.

    ``rows``/``cols``/``vals`` hold 3N + 36 P entries (the isolated diagonal first, then
    per pair the blocks (i, i), (j, j), (i, j), (j, i)); returns the count written.
    """
    s = 1.0 / math.sqrt(2.0)
    blk = np.empty((6, 6))
    k = 0
    for a in range(n):
        for p in range(3):
            rows[k] = 3 * a + p
            cols[k] = 3 * a + p
            vals[k] = ISOLATED_DIAGONAL[p]
            k += 1
            rhs[3 * a + p] = fp[a, p]
    for m in range(ii.shape[0]):
        i = ii[m]
        j = jj[m]
        _, dx, dy = _unit(dr, m)
        for kb in range(3):
            pair_block_k_nb(kb, t11[m], t12[m], factors, dx, dy, blk)
            a0 = j if kb == 1 else i
            b0 = i if kb == 0 else j
            for p in range(3):
                rhs[3 * a0 + p] += s * blk[p, 4]
                for q in range(3):
                    rows[k] = 3 * a0 + p
                    cols[k] = 3 * b0 + q
                    vals[k] = blk[p, q]
                    k += 1
            if kb == 2:  # the transpose block (j, i)
                for p in range(3):
                    rhs[3 * j + p] += s * blk[4, p]
                    for q in range(3):
                        rows[k] = 3 * j + p
                        cols[k] = 3 * i + q
                        vals[k] = blk[q, p]
                        k += 1
    return k


@njit(cache=True)
def sparse_stresslets_nb(n, ii, jj, dr, t11, t12, factors, v, out):
    """S = −R_SV·V + R_SE·E (eq. 8) for R = R_iso + Σ pairs; ``v`` is (3N,), ``out`` (N, 3)."""
    s = 1.0 / math.sqrt(2.0)
    for a in range(n):
        out[a, 0] = 0.0
        out[a, 1] = ISOLATED_DIAGONAL[3] * s
        out[a, 2] = 0.0
    pair_stresslets_nb(ii, jj, dr, t11, t12, factors, v, out)


@njit(cache=True)
def pair_stresslets_nb(ii, jj, dr, t11, t12, factors, v, out):
    """Add the pairs' part of S = −R_SV·V + R_SE·E (eq. 8) into ``out`` (N, 3): the pair
    blocks of tables ``t11``, ``t12`` (any two-sphere terms: R2B for
    :func:`sparse_stresslets_nb`, R2B − R2B∞ for the engine's factored far field)."""
    s = 1.0 / math.sqrt(2.0)
    blk = np.empty((6, 6))
    for m in range(ii.shape[0]):
        i = ii[m]
        j = jj[m]
        _, dx, dy = _unit(dr, m)
        for kb in range(2):  # (i, i) and (j, j)
            pair_block_k_nb(kb, t11[m], t12[m], factors, dx, dy, blk)
            a = i if kb == 0 else j
            for p in range(3):
                acc = s * blk[3 + p, 4]
                for q in range(3):
                    acc -= blk[3 + p, q] * v[3 * a + q]
                out[a, p] += acc
        pair_block_k_nb(2, t11[m], t12[m], factors, dx, dy, blk)
        for p in range(3):
            acc_i = s * blk[3 + p, 4]
            acc_j = s * blk[4, 3 + p]
            for q in range(3):
                acc_i -= blk[3 + p, q] * v[3 * j + q]
                acc_j -= blk[q, 3 + p] * v[3 * i + q]
            out[i, p] += acc_i
            out[j, p] += acc_j


@njit(cache=True)
def kinematic_system_nb(R, fp, rvv, rhs):
    """R_VV (3N x 3N) and R_VE·E + F_p (3N) out of the 6N x 6N resistance R.

    Per particle the rows/columns of R are (U_x, U_y, Omega_z, E1, E2, E3); E = (0, 1/sqrt2, 0)
    for every particle, so R_VE·E is the sum of the E2 columns over 1/sqrt 2.
    """
    n = fp.shape[0]
    s = 1.0 / math.sqrt(2.0)
    for a in range(n):
        for p in range(3):
            row = 6 * a + p
            acc = 0.0
            for b in range(n):
                acc += R[row, 6 * b + 4]
                for q in range(3):
                    rvv[3 * a + p, 3 * b + q] = R[row, 6 * b + q]
            rhs[3 * a + p] = acc * s + fp[a, p]


@njit(cache=True)
def stresslets_nb(R, v, out):
    """S = −R_SV·V + R_SE·E (eq. 8) per particle, (N, 3) in the (e1, e2, e3) basis."""
    n = out.shape[0]
    s = 1.0 / math.sqrt(2.0)
    for a in range(n):
        for p in range(3):
            row = 6 * a + 3 + p
            acc = 0.0
            for b in range(n):
                acc += s * R[row, 6 * b + 4]
                for q in range(3):
                    acc -= R[row, 6 * b + q] * v[3 * b + q]
            out[a, p] = acc
