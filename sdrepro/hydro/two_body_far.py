"""Two-body far-field resistance R2B∞ of two equal spheres in free space.

R2B∞ is the inverse of the free-space two-sphere far-field FTS grand mobility
(docs/theory.md §4.1–4.2: RPY-consistent, Faxén Laplacian terms included). It is
the part of the exact two-sphere resistance R2B that the many-body
``(M∞)⁻¹`` already contains, so Stokesian Dynamics adds only
``R2B − R2B∞`` pairwise (Durlofsky, Brady & Bossis 1987; docs/theory.md §5).

Conventions:

* Separation ``r`` in sphere radii ``a``; equal spheres (λ = 1).
* Returned scalars use the 22 names of
  ``sdrepro.hydro.two_sphere.SCALAR_NAMES`` in **Kim & Karrila normalisation**
  (docs/theory.md §1.5), extracted from the inverse with the rules of §1.3 for
  ``d = x̂``: ``X^A = A_xx, Y^A = A_yy, Y^B = B_yz, X^C = C_xx, Y^C = C_yy,
  X^G = (3/2) G_xxx, Y^G = G_xyy, Y^H = H_xyz, X^M = (3/2) M_xxxx,
  Y^M = 2 M_xyxy, Z^M = 2 M_yzyz``, then divided by the K&K → SD factors.
* The mobility scalars (docs/theory.md §4.2, SD units, ``d`` from receiver to
  source): pair ``x^a = 3/(2r) − 1/r³``, ``y^a = 3/(4r) + 1/(2r³)``,
  ``y^b = −3/(4r²)``, ``x^c = 3/(4r³)``, ``y^c = −3/(8r³)``,
  ``x^g = 9/(4r²) − 18/(5r⁴)``, ``y^g = 6/(5r⁴)``, ``y^h = −9/(8r³)``,
  ``x^m = −9/(2r³) + 54/(5r⁵)``, ``y^m = 9/(4r³) − 36/(5r⁵)``,
  ``z^m = 9/(5r⁵)``; self ``a = 1, c = 3/4, m = 9/10``.

Two independent evaluators are provided:

* :func:`r2b_inf_scalars` (public): the full 3D 22 × 22 mobility (all 11 + 11
  components per pair, so X^C is defined), built from Cartesian tensors and
  inverted with NumPy; vectorised over ``r``.
* :func:`r2b_inf_into` (``@njit``): the monolayer even sector (12 × 12, the
  θ = 0 layout of :func:`sdrepro.hydro.pair_blocks.pair_block_nb`, checked
  against it in the tests) plus the 2 × 2 axial-rotation system for X^C. By parity (docs/theory.md §3)
  the even-sector inverse equals the even part of the full inverse, so both
  agree to round-off; this is tested.

:func:`r2b_inf_cheb_table` / :func:`r2b_inf_cheb_into` (``@njit``) evaluate
the same 22 functions from a piecewise Chebyshev interpolant
(:data:`CHEB_COEFFS` on the panels :data:`CHEB_EDGES` of ``r``, degree
:data:`CHEB_DEGREE` − 1 per panel), fitted at import time to the direct
even-sector inverse at the Chebyshev points of the first kind. R2B∞ is analytic
for ``r ≥ 2`` (entries of the mobility are polynomials in ``1/r`` and its
inverse has no pole there), so the interpolant converges geometrically; the
measured error against the direct 3D route (tests) is below
:data:`CHEB_ACCURACY` absolute over ``[2, 16]``, all 22 scalars being of
order ≤ 2. Outside ``[CHEB_EDGES[0], CHEB_EDGES[-1]]`` they fall back to the
direct inverse. About 0.1 µs per pair against ~0.9 µs for the 12 × 12 inverse.
The SD pair correction ``R2B − R2B∞`` (:mod:`sdrepro.hydro.pair_correction`)
uses the interpolant; the direct routes stay as the reference.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sdrepro.hydro.pair_blocks import KK_TO_SD

__all__ = [
    "SCALAR_NAMES",
    "mobility_scalars_sd",
    "r2b_inf_scalars",
    "r2b_inf_into",
    "r2b_inf_table",
    "r2b_inf_cheb_into",
    "r2b_inf_cheb_table",
    "r2b_inf_cheb_subtract_nb",
    "r2b_inf_direct_table",
    "check_distances",
    "CHEB_EDGES",
    "CHEB_COEFFS",
    "CHEB_ACCURACY",
]

#: The 22 scalar names, same order as ``sdrepro.hydro.two_sphere.SCALAR_NAMES``.
SCALAR_NAMES = (
    "XA11", "XA12", "YA11", "YA12", "YB11", "YB12", "XC11", "XC12", "YC11", "YC12",
    "XG11", "XG12", "YG11", "YG12", "YH11", "YH12", "XM11", "XM12", "YM11", "YM12",
    "ZM11", "ZM12",
)  # fmt: skip

_LETTERS = ("XA", "YA", "YB", "XC", "YC", "XG", "YG", "YH", "XM", "YM", "ZM")
# K&K -> SD factor of each of the 11 letters (A, A, B, C, C, G, G, H, M, M, M)
_LETTER_FACTOR = np.array(
    [KK_TO_SD[k] for k in (0, 0, 1, 2, 2, 3, 3, 4, 5, 5, 5)], dtype=np.float64
)
_SQ2 = math.sqrt(2.0)
_SQ6 = math.sqrt(6.0)


@njit(cache=True)
def _mobility_pair_sd(r, out):
    """Pair far-field mobility scalars (SD units) in :data:`_LETTERS` order."""
    r2 = r * r
    r3 = r2 * r
    r4 = r2 * r2
    r5 = r4 * r
    out[0] = 1.5 / r - 1.0 / r3
    out[1] = 0.75 / r + 0.5 / r3
    out[2] = -0.75 / r2
    out[3] = 0.75 / r3
    out[4] = -0.375 / r3
    out[5] = 2.25 / r2 - 3.6 / r4
    out[6] = 1.2 / r4
    out[7] = -1.125 / r3
    out[8] = -4.5 / r3 + 10.8 / r5
    out[9] = 2.25 / r3 - 7.2 / r5
    out[10] = 1.8 / r5


def mobility_scalars_sd(r: float) -> dict[str, float]:
    """Far-field pair mobility scalars of docs/theory.md §4.2 (SD units).

    Args:
        r: centre distance [a], ``r > 0``.

    Returns:
        Mapping ``"xa", "ya", "yb", "xc", "yc", "xg", "yg", "yh", "xm", "ym",
        "zm"`` → value, for ``d`` pointing from the receiver to the source.
    """
    out = np.empty(11)
    _mobility_pair_sd(float(r), out)
    return {k.lower(): float(v) for k, v in zip(_LETTERS, out)}


# ----------------------------------------------------------------------------
# Full 3D construction (NumPy)
# ----------------------------------------------------------------------------
def _basis5() -> np.ndarray:
    """Orthonormal symmetric-traceless basis e1..e5 (docs/theory.md §1.6), (5, 3, 3)."""
    e = np.zeros((5, 3, 3))
    e[0, 0, 0], e[0, 1, 1] = 1 / _SQ2, -1 / _SQ2
    e[1, 0, 1] = e[1, 1, 0] = 1 / _SQ2
    e[2, 0, 0] = e[2, 1, 1] = 1 / _SQ6
    e[2, 2, 2] = -2 / _SQ6
    e[3, 0, 2] = e[3, 2, 0] = 1 / _SQ2
    e[4, 1, 2] = e[4, 2, 1] = 1 / _SQ2
    return e


_E5 = _basis5()
_EPS = np.zeros((3, 3, 3))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _EPS[_i, _j, _k] = 1.0
    _EPS[_i, _k, _j] = -1.0


def _tensors(s: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, ...]:
    """Cartesian A, B, C, G, H, M of docs/theory.md §1.3 for scalars ``s`` (11,)."""
    xa, ya, yb, xc, yc, xg, yg, yh, xm, ym, zm = s
    dl = np.eye(3)
    dd = np.outer(d, d)
    A = xa * dd + ya * (dl - dd)
    B = yb * np.einsum("ijk,k->ij", _EPS, d)
    C = xc * dd + yc * (dl - dd)
    G = xg * np.einsum("ij,k->ijk", dd - dl / 3.0, d) + yg * (
        np.einsum("i,jk->ijk", d, dl)
        + np.einsum("j,ik->ijk", d, dl)
        - 2 * np.einsum("ij,k->ijk", dd, d)
    )
    H = yh * (np.einsum("ikl,l,j->ijk", _EPS, d, d) + np.einsum("jkl,l,i->ijk", _EPS, d, d))
    d0 = 1.5 * np.einsum("ij,kl->ijkl", dd - dl / 3, dd - dl / 3)
    d1 = 0.5 * (
        np.einsum("i,jl,k->ijkl", d, dl, d)
        + np.einsum("j,il,k->ijkl", d, dl, d)
        + np.einsum("i,jk,l->ijkl", d, dl, d)
        + np.einsum("j,ik,l->ijkl", d, dl, d)
        - 4 * np.einsum("ij,kl->ijkl", dd, dd)
    )
    d2 = 0.5 * (
        np.einsum("ik,jl->ijkl", dl, dl)
        + np.einsum("jk,il->ijkl", dl, dl)
        - np.einsum("ij,kl->ijkl", dl, dl)
        + np.einsum("ij,kl->ijkl", dd, dl)
        + np.einsum("ij,kl->ijkl", dl, dd)
        - np.einsum("i,jl,k->ijkl", d, dl, d)
        - np.einsum("j,il,k->ijkl", d, dl, d)
        - np.einsum("i,jk,l->ijkl", d, dl, d)
        - np.einsum("j,ik,l->ijkl", d, dl, d)
        + np.einsum("ij,kl->ijkl", dd, dd)
    )
    M = xm * d0 + ym * d1 + zm * d2
    return A, B, C, G, H, M


def _block3d(s: np.ndarray, d: np.ndarray, mirror: tuple[np.ndarray, ...] | None) -> np.ndarray:
    """11 × 11 block, rows (F, T, S5), columns (U, Ω, E5).

    ``mirror`` holds the tensors of the transposed partner block (computed at
    ``−d``); ``None`` means a diagonal (self-transposed) block.
    """
    A, B, C, G, H, M = _tensors(s, d)
    Bm, Gm, Hm = (B, G, H) if mirror is None else (mirror[1], mirror[3], mirror[4])
    out = np.zeros((11, 11))
    out[0:3, 0:3] = A
    out[3:6, 0:3] = B
    out[3:6, 3:6] = C
    out[6:11, 0:3] = np.einsum("aij,ijk->ak", _E5, G)
    out[6:11, 3:6] = np.einsum("aij,ijk->ak", _E5, H)
    out[6:11, 6:11] = np.einsum("aij,ijkl,bkl->ab", _E5, M, _E5)
    out[0:3, 3:6] = Bm.T
    out[0:3, 6:11] = np.einsum("aij,ijk->ka", _E5, Gm)
    out[3:6, 6:11] = np.einsum("aij,ijk->ka", _E5, Hm)
    return out


def _mobility_22(r: float) -> np.ndarray:
    """Free-space two-sphere far-field grand mobility, 22 × 22, SD units, d = x̂."""
    pair = np.empty(11)
    _mobility_pair_sd(r, pair)
    self_s = np.array([1.0, 1.0, 0.0, 0.75, 0.75, 0.0, 0.0, 0.0, 0.9, 0.9, 0.9])
    d = np.array([1.0, 0.0, 0.0])
    M = np.zeros((22, 22))
    M[:11, :11] = _block3d(self_s, d, None)
    M[11:, 11:] = _block3d(self_s, -d, None)
    M[:11, 11:] = _block3d(pair, d, _tensors(pair, -d))
    M[11:, :11] = _block3d(pair, -d, _tensors(pair, d))
    return M


def _extract3d(block: np.ndarray) -> np.ndarray:
    """K&K scalars (11,) from an 11 × 11 resistance block with d = x̂ (§1.3 rules)."""
    G = np.einsum("aij,ak->ijk", _E5, block[6:11, 0:3])
    H = np.einsum("aij,ak->ijk", _E5, block[6:11, 3:6])
    M = np.einsum("aij,ab,bkl->ijkl", _E5, block[6:11, 6:11], _E5)
    sd = np.array(
        [
            block[0, 0],
            block[1, 1],
            block[4, 2],  # B_yz: T_y <- U_z
            block[3, 3],
            block[4, 4],
            1.5 * G[0, 0, 0],
            G[0, 1, 1],
            H[0, 1, 2],
            1.5 * M[0, 0, 0, 0],
            2.0 * M[0, 1, 0, 1],
            2.0 * M[1, 2, 1, 2],
        ]
    )
    return sd / _LETTER_FACTOR


def check_distances(r: object) -> tuple[np.ndarray, bool]:
    """``(r as a 1-D float array, whether r was a scalar)``; a clear error for a bad ``r``."""
    arr = np.asarray(r, dtype=np.float64)
    scalar = arr.ndim == 0
    arr = np.atleast_1d(arr)
    if arr.ndim != 1 or not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise ValueError(
            "r must be a positive finite centre distance [sphere radii] or a 1-D array of them; "
            f"got {r!r}."
        )
    return arr, scalar


def r2b_inf_scalars(r: float | np.ndarray) -> dict[str, float | np.ndarray]:
    """R2B∞ scalars: inverse of the free-space two-sphere far-field mobility.

    Full 3D 22 × 22 FTS construction (docs/theory.md §4.1–4.2), inverted, and the
    scalars extracted with the §1.3 rules; K&K normalisation (§1.5).

    Args:
        r: centre distance [a], scalar or 1-D array; any ``r > 0`` is
            evaluated (the far-field mobility stays positive definite for
            ``r ≥ 2``; the extraction is meant for ``r ≥ 2``).

    Returns:
        Mapping of the 22 names of :data:`SCALAR_NAMES` to floats (scalar
        ``r``) or arrays shaped like ``r``.
    """
    arr, scalar = check_distances(r)
    out = np.empty((arr.size, 22))
    for n, rv in enumerate(arr):
        R = np.linalg.inv(_mobility_22(float(rv)))
        R = 0.5 * (R + R.T)
        out[n, 0::2] = _extract3d(R[:11, :11])
        out[n, 1::2] = _extract3d(R[:11, 11:])
    if scalar:
        return {name: float(out[0, k]) for k, name in enumerate(SCALAR_NAMES)}
    return {name: out[:, k].copy() for k, name in enumerate(SCALAR_NAMES)}


# ----------------------------------------------------------------------------
# Jitted even-sector evaluator
# ----------------------------------------------------------------------------
@njit(cache=True)
def _extract2d(R, oi, oj, out, k0):
    """Write the 10 in-plane K&K scalars of block R[oi:oi+6, oj:oj+6] (d = x̂).

    Uses the explicit 2D forms of docs/theory.md §3 at θ = 0; writes every
    letter except X^C into ``out[k0 + 2*letter]``.
    """
    xa = R[oi + 0, oj + 0]
    ya = R[oi + 1, oj + 1]
    yb = -R[oi + 2, oj + 1]  # T_z <- U_y = -Y^B cos(0)
    yc = R[oi + 2, oj + 2]
    xg = _SQ6 * R[oi + 5, oj + 0]  # S3 <- U_x = X^G / sqrt6
    yg = R[oi + 4, oj + 1] / _SQ2  # S2 <- U_y = sqrt2 Y^G
    yh = R[oi + 4, oj + 2] / _SQ2  # S2 <- Omega_z = sqrt2 Y^H
    m11 = R[oi + 3, oj + 3]
    m33 = R[oi + 5, oj + 5]
    ym = R[oi + 4, oj + 4]
    xm = 0.5 * (3.0 * m11 - m33)
    zm = 0.5 * (3.0 * m33 - m11)
    out[k0 + 0] = xa
    out[k0 + 2] = ya
    out[k0 + 4] = yb * 1.5
    out[k0 + 8] = yc * 0.75
    out[k0 + 10] = xg * 1.5
    out[k0 + 12] = yg * 1.5
    out[k0 + 14] = yh * 0.75
    out[k0 + 16] = xm * 0.9
    out[k0 + 18] = ym * 0.9
    out[k0 + 20] = zm * 0.9


@njit(cache=True)
def _even_mobility_xhat(pair, M):
    """Even-sector two-sphere far-field mobility (12 × 12, SD units) for d = x̂.

    This is the layout that ``pair_blocks.pair_block_nb`` produces at θ = 0
    (self blocks ``diag(1, 1, 3/4, 9/10, 9/10, 9/10)``; the test suite checks
    the equality), written out here so that this cached kernel calls no jitted
    function of another module: numba's on-disk cache is not invalidated when
    such a callee changes.

    Args:
        pair: ``(11,)`` pair mobility scalars (SD), :data:`_LETTERS` order.
        M: ``(12, 12)`` output, overwritten.
    """
    xa, ya, yb, yc, xg, yg, yh, xm, ym, zm = (
        pair[0], pair[1], pair[2], pair[4], pair[5], pair[6], pair[7], pair[8], pair[9], pair[10]
    )
    M[:, :] = 0.0
    diag = (1.0, 1.0, 0.75, 0.9, 0.9, 0.9)
    for k in range(6):
        M[k, k] = diag[k]
        M[6 + k, 6 + k] = diag[k]
    P = np.zeros((6, 6))
    P[0, 0] = xa
    P[1, 1] = ya
    P[2, 1] = -yb  # Omega_z <- F_y
    P[1, 2] = yb  # mirrored (odd, off-diagonal)
    P[2, 2] = yc
    P[3, 0] = xg / _SQ2
    P[4, 1] = _SQ2 * yg
    P[5, 0] = xg / _SQ6
    P[0, 3] = -P[3, 0]
    P[1, 4] = -P[4, 1]
    P[0, 5] = -P[5, 0]
    P[4, 2] = _SQ2 * yh
    P[2, 4] = P[4, 2]
    P[3, 3] = 0.75 * xm + 0.25 * zm
    P[4, 4] = ym
    P[5, 5] = 0.25 * xm + 0.75 * zm
    P[3, 5] = (math.sqrt(3.0) / 4.0) * (xm - zm)
    P[5, 3] = P[3, 5]
    for a in range(6):
        for b in range(6):
            M[a, 6 + b] = P[a, b]
            M[6 + b, a] = P[a, b]


@njit(cache=True)
def _invert_spd_nb(A):
    """Inverse of a small symmetric positive-definite matrix (Gauss–Jordan, no pivoting)."""
    n = A.shape[0]
    W = A.copy()
    inv = np.eye(n)
    for k in range(n):
        p = W[k, k]
        for c in range(n):
            W[k, c] /= p
            inv[k, c] /= p
        for r in range(n):
            if r != k:
                f = W[r, k]
                if f != 0.0:
                    for c in range(n):
                        W[r, c] -= f * W[k, c]
                        inv[r, c] -= f * inv[k, c]
    return inv


@njit(cache=True)
def r2b_inf_into(r, out):
    """Jitted R2B∞ scalars (K&K normalisation) into ``out`` (22,), SCALAR_NAMES order.

    Even-sector 12 × 12 inverse (:func:`_even_mobility_xhat`) plus the 2 × 2
    axial-rotation inverse for X^C (self 3/4, pair x^c = 3/(4r³)).

    Args:
        r: centre distance [a], ``r > 0``.
        out: ``(22,)`` float64, overwritten.
    """
    pair = np.empty(11)
    _mobility_pair_sd(r, pair)
    M = np.empty((12, 12))
    _even_mobility_xhat(pair, M)
    R = _invert_spd_nb(M)
    _extract2d(R, 0, 0, out, 0)
    _extract2d(R, 0, 6, out, 1)
    a = 0.75
    b = pair[3]
    det = a * a - b * b
    out[6] = (a / det) * 0.75
    out[7] = (-b / det) * 0.75


@njit(cache=True)
def r2b_inf_table_nb(r, out):
    """Jitted R2B∞ table: ``out[n, :] = r2b_inf_into(r[n])`` for ``r`` (P,), ``out`` (P, 22)."""
    row = np.empty(22)
    for n in range(r.shape[0]):
        r2b_inf_into(r[n], row)
        out[n, :] = row


def r2b_inf_table(r: np.ndarray) -> np.ndarray:
    """R2B∞ scalars as a ``(len(r), 22)`` table (K&K, SCALAR_NAMES order), jitted path.

    Args:
        r: 1-D array of centre distances [a], all ``> 0``.
    """
    arr, _ = check_distances(r)
    out = np.empty((arr.size, 22))
    r2b_inf_table_nb(arr, out)
    return out


# ----------------------------------------------------------------------------
# Piecewise Chebyshev interpolant of R2B∞ (fast path)
# ----------------------------------------------------------------------------
#: Panel edges in r [a]: graded towards contact, where R2B∞ varies fastest.
CHEB_EDGES = np.array(
    [2.0, 2.1, 2.25, 2.5, 2.75, 3.0, 3.5, 4.0, 4.5, 5.0, 6.0, 7.0, 8.0, 10.0, 12.0, 16.0]
)
#: Chebyshev points (first kind) per panel = number of coefficients per panel.
CHEB_DEGREE = 12
#: Documented bound on the absolute error of the interpolant vs the direct inverse (tested).
CHEB_ACCURACY = 1.0e-12


def r2b_inf_direct_table(r: np.ndarray) -> np.ndarray:
    """Direct even-sector R2B∞ (K&K, (P, 22)) with NumPy's batched inverse.

    Same construction as :func:`r2b_inf_into`; NumPy's LAPACK inverse keeps the
    import-time fit cheap also when numba's JIT is disabled.
    """
    P = r.shape[0]
    M = np.empty((P, 12, 12))
    pair = np.empty(11)
    for n in range(P):
        _mobility_pair_sd(float(r[n]), pair)
        _even_mobility_xhat(pair, M[n])
    Rinv = np.linalg.inv(M)
    out = np.empty((P, 22))
    for n in range(P):
        R = 0.5 * (Rinv[n] + Rinv[n].T)
        _extract2d(R, 0, 0, out[n], 0)
        _extract2d(R, 0, 6, out[n], 1)
        a = 0.75
        b = 0.75 / float(r[n]) ** 3
        det = a * a - b * b
        out[n, 6] = (a / det) * 0.75
        out[n, 7] = (-b / det) * 0.75
    return out


def _fit_chebyshev(edges: np.ndarray, K: int) -> np.ndarray:
    """Chebyshev coefficients (n_panels, K, 22) interpolating R2B∞ at the first-kind points."""
    k = np.arange(K)
    theta = np.pi * (k + 0.5) / K
    t = np.cos(theta)
    a, b = edges[:-1], edges[1:]
    r = (0.5 * (a + b))[:, None] + (0.5 * (b - a))[:, None] * t[None, :]
    f = r2b_inf_direct_table(r.ravel()).reshape(len(a), K, 22)
    T = np.cos(np.outer(k, theta))  # T_j(t_m), (K, K)
    coef = (2.0 / K) * np.einsum("jm,pmc->pjc", T, f)
    coef[:, 0, :] *= 0.5
    return np.ascontiguousarray(coef)


#: Chebyshev coefficients, (len(CHEB_EDGES) − 1, CHEB_DEGREE, 22), K&K, SCALAR_NAMES order.
CHEB_COEFFS = _fit_chebyshev(CHEB_EDGES, CHEB_DEGREE)


@njit(cache=True)
def r2b_inf_cheb_into(r, edges, coef, out):
    """R2B∞ scalars (K&K, SCALAR_NAMES order) from the Chebyshev interpolant into ``out`` (22,).

    Args:
        r: centre distance [a], ``r > 0``; outside ``[edges[0], edges[-1]]`` the
            direct inverse :func:`r2b_inf_into` is used.
        edges: panel edges (:data:`CHEB_EDGES`).
        coef: coefficients (:data:`CHEB_COEFFS`).
        out: ``(22,)`` float64, overwritten.
    """
    npan = edges.shape[0] - 1
    if r < edges[0] or r > edges[npan]:
        r2b_inf_into(r, out)
        return
    lo = 0
    hi = npan
    while hi - lo > 1:  # edges[lo] <= r < edges[hi]
        mid = (lo + hi) // 2
        if r >= edges[mid]:
            lo = mid
        else:
            hi = mid
    a = edges[lo]
    b = edges[lo + 1]
    t = (2.0 * r - a - b) / (b - a)
    t2 = 2.0 * t
    K = coef.shape[1]
    nc = coef.shape[2]
    # Clenshaw recurrence for all columns at once: out <- b1 (b_k), b2 (b_{k+1})
    b2 = np.zeros(nc)
    for c in range(nc):
        out[c] = coef[lo, K - 1, c]
    for j in range(K - 2, 0, -1):
        for c in range(nc):
            b0 = t2 * out[c] - b2[c] + coef[lo, j, c]
            b2[c] = out[c]
            out[c] = b0
    for c in range(nc):
        out[c] = t * out[c] - b2[c] + coef[lo, 0, c]


@njit(cache=True)
def _cheb_table_nb(r, edges, coef, out):
    """``out[n, :]`` = R2B∞(r[n]) from the interpolant; Clenshaw vectorised over the 22 columns."""
    npan = edges.shape[0] - 1
    K = coef.shape[1]
    nc = coef.shape[2]
    b1 = np.empty(nc)
    b2 = np.empty(nc)
    row = np.empty(nc)
    for n in range(r.shape[0]):
        rv = r[n]
        if rv < edges[0] or rv > edges[npan]:
            r2b_inf_into(rv, row)
            for c in range(nc):
                out[n, c] = row[c]
            continue
        lo = 0
        hi = npan
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if rv >= edges[mid]:
                lo = mid
            else:
                hi = mid
        a = edges[lo]
        b = edges[lo + 1]
        t = (2.0 * rv - a - b) / (b - a)
        t2 = 2.0 * t
        cf = coef[lo]
        for c in range(nc):
            b1[c] = cf[K - 1, c]
            b2[c] = 0.0
        for j in range(K - 2, 0, -1):
            for c in range(nc):
                b0 = t2 * b1[c] - b2[c] + cf[j, c]
                b2[c] = b1[c]
                b1[c] = b0
        for c in range(nc):
            out[n, c] = t * b1[c] - b2[c] + cf[0, c]


@njit(cache=True)
def r2b_inf_cheb_subtract_nb(r, r_floor, edges, coef, table):
    """``table[n, :] −= R2B∞(max(r[n], r_floor))`` from the interpolant, in place.

    Turns a two-sphere table (K&K, SCALAR_NAMES order) into the SD near-field
    correction ``R2B − R2B∞`` with R2B∞ taken at the same floored distance as
    the two-sphere kernel (``r_floor = 2 + two_sphere.MIN_GAP``).

    Args:
        r: ``(P,)`` centre distances [a].
        r_floor: distance floor [a].
        edges, coef: :data:`CHEB_EDGES`, :data:`CHEB_COEFFS`.
        table: ``(P, 22)`` float64, updated in place.
    """
    P = r.shape[0]
    reff = np.empty(P)
    for n in range(P):
        reff[n] = r[n] if r[n] > r_floor else r_floor
    inf = np.empty((P, 22))
    _cheb_table_nb(reff, edges, coef, inf)
    for n in range(P):
        for c in range(22):
            table[n, c] -= inf[n, c]


def r2b_inf_cheb_table(r: np.ndarray) -> np.ndarray:
    """R2B∞ scalars as a ``(len(r), 22)`` table from the Chebyshev interpolant (fast path).

    Agrees with :func:`r2b_inf_scalars` to :data:`CHEB_ACCURACY` (absolute) for
    ``2 ≤ r ≤ 16``; elsewhere it is the direct inverse.

    Args:
        r: 1-D array of centre distances [a], all ``> 0``.
    """
    arr, _ = check_distances(r)
    out = np.empty((arr.size, 22))
    _cheb_table_nb(np.ascontiguousarray(arr), CHEB_EDGES, CHEB_COEFFS, out)
    return out
