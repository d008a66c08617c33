"""Two-sphere scalar functions lifted to in-plane monolayer pair blocks.

One scalar kernel (:func:`pair_block_nb`), written once, turns the eleven
scalar functions of a pair into a 6 × 6 block of the monolayer even sector;
every lift (the public :func:`pair_resistance_blocks`, the dense adder
:func:`add_pair_blocks_nb`, and the pair-list backends of the system builder
:mod:`sdrepro.hydro.system`) calls it. It serves resistance scalars (K&K normalisation, converted with
:data:`KK_TO_SD`) and far-field mobility scalars already in SD units
(docs/theory.md §4.2, pass :data:`SD_UNIT_FACTORS`).

Conventions:

* Per-particle order, rows: ``(F_x, F_y, T_z, S1, S2, S3)``; columns:
  ``(U_x − U∞_x, U_y − U∞_y, Ω_z − Ω∞_z, −E1, −E2, −E3)``; orthonormal
  traceless basis ``e1 = (xx − yy)/√2, e2 = (xy + yx)/√2,
  e3 = (xx + yy − 2zz)/√6`` (docs/theory.md §1.6). For a mobility the roles of
  rows and columns swap; the algebra is identical.
* Scalar order ``SCALAR11 = (XA, YA, YB, XC, YC, XG, YG, YH, XM, YM, ZM)``.
  X^C multiplies the rotation about the line of centres, which has no in-plane
  component: it is accepted and ignored (docs/theory.md §3).
* ``d`` is the unit vector from particle 1 (receiver α) to particle 2 (β).
  Equal-sphere rule (docs/theory.md §1.3): block ``R11`` uses the "11" functions
  with ``d``; ``R22`` the "11" functions with ``−d``; ``R12`` the "12"
  functions with ``d``; ``R21 = R12ᵀ``.
* Explicit 2D formulas of docs/theory.md §3 (A, B, C, G, H, M); the blocks
  ``F ← Ω``, ``F ← E``, ``T ← E`` follow from the symmetry of R:
  ``R^{αβ}[F, Ω] = (R^{βα}[T, U])ᵀ`` where ``R^{βα}`` uses ``d_{βα} = −d``.
  Y^B, X^G, Y^G enter odd in ``d`` (sign flip in the off-diagonal mirror);
  A, C, H, M are even.
* SD units: forces by ``6πηa``·velocity, torques and stresslets by
  ``6πηa³``·rate; a single sphere is ``diag(1, 1, 4/3, 10/9, 10/9, 10/9)``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "SCALAR11",
    "KK_TO_SD",
    "SD_UNIT_FACTORS",
    "pair_block_nb",
    "kinematic_entries_nb",
    "add_pair_blocks_nb",
    "pair_resistance_blocks",
]

#: Order of the eleven scalars of one block (the 11 or the 12 functions).
SCALAR11 = ("XA", "YA", "YB", "XC", "YC", "XG", "YG", "YH", "XM", "YM", "ZM")

#: K&K → SD multipliers per block letter (A, B, C, G, H, M), docs/theory.md §1.5.
KK_TO_SD = np.array([1.0, 2.0 / 3.0, 4.0 / 3.0, 2.0 / 3.0, 4.0 / 3.0, 10.0 / 9.0])

#: Multipliers for scalars that are already in SD units (e.g. docs/theory.md §4.2).
SD_UNIT_FACTORS = np.ones(6)

# The isolated sphere's scalars (ISOLATED_SCALARS11) live in sdrepro.hydro.pair_correction.

_SQ2 = math.sqrt(2.0)
_SQ3 = math.sqrt(3.0)
_SQ6 = math.sqrt(6.0)


@njit(cache=True, inline="always")
def _kinematic_core(s, factors, c, sn):
    """The entries of :func:`pair_block_nb` the kinematic rows read, and what its other
    entries reuse (the one definition of both; see :func:`kinematic_entries_nb`)."""
    xa = s[0] * factors[0]
    ya = s[1] * factors[0]
    yb = s[2] * factors[1]
    yc = s[4] * factors[2]
    xg = s[5] * factors[3]
    yg = s[6] * factors[3]
    yh = s[7] * factors[4]
    c2 = c * c - sn * sn
    s2 = 2.0 * c * sn
    # F <- U (A)
    a00 = xa * c * c + ya * sn * sn
    a11 = xa * sn * sn + ya * c * c
    a01 = (xa - ya) * c * sn
    # T_z <- U (B)
    b0 = yb * sn
    b1 = -yb * c
    # S2 <- U (G)
    q = xg - 2.0 * yg
    g20 = q * (s2 / _SQ2) * c + _SQ2 * yg * sn
    g21 = q * (s2 / _SQ2) * sn + _SQ2 * yg * c
    # S2 <- Omega_z (H)
    h2 = _SQ2 * yh * c2
    return (a00, a11, a01, b0, b1, yc, g20, g21, h2), (c2, s2, xg, yg, yh, q)


@njit(cache=True, inline="always")
def kinematic_entries_nb(s, factors, dx, dy):
    """The entries of one :func:`pair_block_nb` block that the kinematic rows read, the very
    same floating-point values (one definition, ``_kinematic_core``).

    Args and the block: as :func:`pair_block_nb` (``out`` the block it writes). Returns
    ``(a00, a11, a01, b0, b1, yc, g20, g21, h2)`` with, in that block,
    ``out[0, 0] = a00``, ``out[1, 1] = a11``, ``out[0, 1] = out[1, 0] = a01`` (A),
    ``out[2, 0] = b0``, ``out[2, 1] = b1``, ``out[0, 2] = sign·b0``, ``out[1, 2] = sign·b1`` (B),
    ``out[2, 2] = yc`` (C), ``out[4, 0] = g20``, ``out[4, 1] = g21``, ``out[0, 4] = sign·g20``,
    ``out[1, 4] = sign·g21`` (G, the S2 row and F <- E2 column), ``out[4, 2] = out[2, 4] = h2`` (H);
    ``sign`` = −1 for the off-diagonal block, +1 else. These are the (U_x, U_y, Ω_z) rows and
    columns (R_VV) and the E2 row and column (R_VE·E, E = (0, 1/√2, 0)).
    """
    kin, _ = _kinematic_core(s, factors, dx, dy)
    return kin


@njit(cache=True)
def pair_block_nb(s, factors, dx, dy, off_diagonal, out):
    """Write one 6 × 6 monolayer block from eleven scalars (the single kernel).

    Args:
        s: ``(11,)`` scalars in :data:`SCALAR11` order.
        factors: ``(6,)`` multipliers for letters A, B, C, G, H, M
            (:data:`KK_TO_SD` for K&K resistance scalars, ones for SD scalars).
        dx, dy: unit vector ``d`` from the receiving particle to its partner.
        off_diagonal: ``True`` for the αβ (12) block, ``False`` for a
            contribution to the αα (11) block; it decides the sign of the
            mirrored odd blocks (F ← Ω, F ← E).
        out: ``(6, 6)`` array, overwritten.

    The entries the kinematic rows read come from ``_kinematic_core`` (also
    :func:`kinematic_entries_nb`'s), the rest are written here.
    """
    (a00, a11, a01, b0, b1, yc, g20, g21, h2), (c2, s2, xg, yg, yh, q) = _kinematic_core(s, factors, dx, dy)
    xm = s[8] * factors[5]
    ym = s[9] * factors[5]
    zm = s[10] * factors[5]
    c = dx
    sn = dy
    sign = -1.0 if off_diagonal else 1.0
    # F <- U (A)
    out[0, 0] = a00
    out[1, 1] = a11
    out[0, 1] = a01
    out[1, 0] = out[0, 1]
    # T_z <- U (B) and its mirror F <- Omega_z
    out[2, 0] = b0
    out[2, 1] = b1
    out[0, 2] = sign * b0
    out[1, 2] = sign * b1
    # T_z <- Omega_z (C)
    out[2, 2] = yc
    # S <- U (G) and its mirror F <- E
    g10 = q * (c2 / _SQ2) * c + _SQ2 * yg * c
    g11 = q * (c2 / _SQ2) * sn - _SQ2 * yg * sn
    g30 = xg * c / _SQ6
    g31 = xg * sn / _SQ6
    out[3, 0] = g10
    out[3, 1] = g11
    out[4, 0] = g20
    out[4, 1] = g21
    out[5, 0] = g30
    out[5, 1] = g31
    out[0, 3] = sign * g10
    out[1, 3] = sign * g11
    out[0, 4] = sign * g20
    out[1, 4] = sign * g21
    out[0, 5] = sign * g30
    out[1, 5] = sign * g31
    # S <- Omega_z (H), even in d, and its mirror T_z <- E
    h1 = -_SQ2 * yh * s2
    h2 = _SQ2 * yh * c2
    out[3, 2] = h1
    out[4, 2] = h2
    out[5, 2] = 0.0
    out[2, 3] = h1
    out[2, 4] = h2
    out[2, 5] = 0.0
    # S <- E (M), symmetric
    m11 = 0.75 * xm * c2 * c2 + ym * s2 * s2 + 0.25 * zm * c2 * c2
    m22 = 0.75 * xm * s2 * s2 + ym * c2 * c2 + 0.25 * zm * s2 * s2
    m12 = c2 * s2 * (0.75 * xm - ym + 0.25 * zm)
    m33 = 0.25 * xm + 0.75 * zm
    m13 = (_SQ3 / 4.0) * c2 * (xm - zm)
    m23 = (_SQ3 / 4.0) * s2 * (xm - zm)
    out[3, 3] = m11
    out[4, 4] = m22
    out[5, 5] = m33
    out[3, 4] = m12
    out[4, 3] = m12
    out[3, 5] = m13
    out[5, 3] = m13
    out[4, 5] = m23
    out[5, 4] = m23


@njit(cache=True)
def add_pair_blocks_nb(M, i, j, s11, s12, d, factors):
    """Add one pair's four 6 × 6 blocks into a dense ``(6N, 6N)`` matrix.

    ``M[6i:6i+6, 6i:6i+6] += R11``, ``M[6j:, 6j:] += R22``,
    ``M[6i:, 6j:] += R12``, ``M[6j:, 6i:] += R12ᵀ`` (equal-sphere rule,
    docs/theory.md §1.3).

    For mobility use (e.g. the real-space Ewald part) pass SD-unit scalars and
    ``factors = ones(6)``; pass ``s11 = zeros(11)`` when only the cross blocks
    are wanted.

    Args:
        M: ``(6N, 6N)`` float64 matrix, updated in place.
        i, j: particle indices, ``i != j``.
        s11, s12: ``(11,)`` scalars of the 11 and 12 functions.
        d: ``(2,)`` unit vector from particle ``i`` to particle ``j``.
        factors: ``(6,)`` letter multipliers (A, B, C, G, H, M).
    """
    blk = np.empty((6, 6))
    oi = 6 * i
    oj = 6 * j
    pair_block_nb(s11, factors, d[0], d[1], False, blk)
    for a in range(6):
        for b in range(6):
            M[oi + a, oi + b] += blk[a, b]
    pair_block_nb(s11, factors, -d[0], -d[1], False, blk)
    for a in range(6):
        for b in range(6):
            M[oj + a, oj + b] += blk[a, b]
    pair_block_nb(s12, factors, d[0], d[1], True, blk)
    for a in range(6):
        for b in range(6):
            M[oi + a, oj + b] += blk[a, b]
            M[oj + b, oi + a] += blk[a, b]


def _check_scalars(values: object, name: str) -> np.ndarray:
    arr = np.asarray(values, dtype=np.float64)
    if arr.shape != (11,):
        raise ValueError(
            f"{name} must have shape (11,) ordered {SCALAR11}; got shape {arr.shape}."
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf.")
    return arr


def pair_resistance_blocks(
    scalars11: np.ndarray,
    scalars12: np.ndarray,
    d: np.ndarray,
    factors: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The four 6 × 6 monolayer blocks of a sphere pair.

    Args:
        scalars11: ``(11,)`` "11" functions in :data:`SCALAR11` order, K&K
            normalisation (docs/theory.md §1.5).
        scalars12: ``(11,)`` "12" functions, same order and normalisation.
        d: ``(2,)`` unit vector from particle 1 to particle 2 (normalised here;
            must be non-zero).
        factors: ``(6,)`` letter multipliers; default :data:`KK_TO_SD`.

    Returns:
        ``(R11, R12, R21, R22)``, each ``(6, 6)`` in SD units, rows
        ``(F_x, F_y, T_z, S1, S2, S3)``, columns
        ``(U_x − U∞, U_y − U∞, Ω_z − Ω∞, −E1, −E2, −E3)``. ``R21 = R12ᵀ``.
    """
    s11 = _check_scalars(scalars11, "scalars11")
    s12 = _check_scalars(scalars12, "scalars12")
    dv = np.asarray(d, dtype=np.float64)
    if dv.shape != (2,) or not np.all(np.isfinite(dv)):
        raise ValueError(f"d must be a finite (2,) in-plane vector; got {np.asarray(d)!r}.")
    norm = math.hypot(dv[0], dv[1])
    if norm == 0.0:
        raise ValueError("d must be non-zero (unit vector from particle 1 to particle 2).")
    dv = dv / norm
    fac = KK_TO_SD if factors is None else np.asarray(factors, dtype=np.float64)
    if fac.shape != (6,):
        raise ValueError(f"factors must have shape (6,) for letters A,B,C,G,H,M; got {fac.shape}.")
    M = np.zeros((12, 12))
    add_pair_blocks_nb(M, 0, 1, s11, s12, dv, fac)
    return M[:6, :6].copy(), M[:6, 6:].copy(), M[6:, :6].copy(), M[6:, 6:].copy()
