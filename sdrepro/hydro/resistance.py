"""Grand resistance matrix of the sheared monolayer (Stokesian Dynamics).

Assembles the dense ``6N × 6N`` resistance of the monolayer even sector
(paper §2, eqs. 4–5 and 8; Durlofsky, Brady & Bossis 1987; docs/theory.md §5).

Conventions:

* Per-particle order, rows ``(F_x, F_y, T_z, S1, S2, S3)``, columns
  ``(U_x − U∞_x, U_y − U∞_y, Ω_z − Ω∞_z, −E1, −E2, −E3)`` (basis of
  docs/theory.md §1.6); loads exerted by the particles **on the fluid**,
  ``ℱ = R·𝒰`` (§1.2). SD units: forces by ``6πηa²γ̇``, torques and
  stresslets by ``6πηa³γ̇``. An isolated sphere is
  ``diag(1, 1, 4/3, 10/9, 10/9, 10/9)``.
* Pairs: every pair with minimum-image (Lees–Edwards, docs/theory.md §6)
  centre distance ``r < cutoff`` [a]; the pair term uses the two-sphere
  scalars at that ``r`` and the direction of that image, with the
  equal-sphere rule (§1.3) through :mod:`sdrepro.hydro.pair_blocks`.

What each combination of options means (``R_iso`` = isolated-sphere
diagonal, ``R2B`` = two-sphere resistance of the isolated pair, ``R2B∞`` =
inverse of the free-space two-sphere far-field mobility,
:mod:`sdrepro.hydro.two_body_far`):

================  ===============  ==================================================
far_field         lubrication      R
================  ===============  ==================================================
``"none"``        ``"exact"``      ``R_iso + Σ_pairs (R2B_exact − R_iso,pair)``
``"none"``        ``"lubrication"`` ``R_iso + Σ_pairs (R2B_lub − R_iso,pair)``
``"none"``        ``"singular"``   ``R_iso + Σ_pairs L_sing``
``"none"``        ``"none"``       ``R_iso``
``"ewald"``       ``"exact"``      ``(M∞)⁻¹ + Σ_pairs (R2B_exact − R2B∞)``
``"ewald"``       ``"lubrication"`` ``(M∞)⁻¹ + Σ_pairs L_sing`` (same as "singular")
``"ewald"``       ``"singular"``   ``(M∞)⁻¹ + Σ_pairs L_sing``
``"ewald"``       ``"none"``       ``(M∞)⁻¹``
================  ===============  ==================================================

* ``R_iso,pair`` removes the isolated values from the pair's "11" functions
  (``X^A_11 − 1, Y^A_11 − 1, X^C_11 − 1, Y^C_11 − 1, X^M_11 − 1, Y^M_11 − 1,
  Z^M_11 − 1``); the "12" functions enter as they are. So two spheres alone
  (``far_field="none"``) give exactly the chosen two-sphere resistance.
* ``R2B_lub`` are the near-field forms of ``two_sphere`` (``form=
  "lubrication"``), accurate only for gaps ``ξ ≲ 0.01``; with
  ``far_field="none"`` they are used as they are at every pair within the
  cutoff, so use a small cutoff (e.g. ``2.1``) with that option.
* ``L_sing`` ("singular"; also what "lubrication" means when the far field
  is on, because ``R2B_lub − R2B∞`` would mix an asymptotic form with an
  exact far field): as in lubrication-only SD variants (e.g. Ball & Melrose
  1997), the pair term is the **singular part** of the near-field forms,
  shifted so that it vanishes at the cutoff:
  ``g1·(1/ξ − 1/ξc) + g2·ln(ξc/ξ)`` with ``ξc = cutoff − 2`` and ``g1, g2`` =
  ``two_sphere.SINGULAR_COEFFICIENTS``. It has the exact ``1/ξ`` and
  ``ln(1/ξ)`` divergences at contact and is continuous at the cutoff; the
  regular part of the pair resistance is left to ``(M∞)⁻¹`` or ``R_iso`` (an
  approximation: two spheres alone are *not* exactly R2B in this mode). The
  in-plane coefficient matrices of ``g1`` and ``g2`` are positive
  semi-definite and both weights are ``≥ 0`` for ``ξ < ξc``, so this mode
  keeps R positive definite for every configuration. It is an approximation
  whose size depends on the cutoff: at ``ξ = 0.06`` the X^A_11 pair term is
  1.78 (cutoff 2.1), 4.55 (cutoff 3) and 4.83 (cutoff 4) against the exact
  SD correction ``(R2B − R2B∞)`` = 3.69; Y^A_11: 0.085 / 0.47 / 0.58 vs 0.137.
  Use ``"exact"`` for quantitative work.

**Positive definiteness warning** (``far_field="none"`` with ``"exact"`` or
``"lubrication"``): pairwise-additive resistances over-count the drag
reduction of collective motion. For a square lattice near contact the uniform
translation mode has eigenvalue ``1 + 2(X^A_11 + X^A_12 − 1) + 2(Y^A_11 +
Y^A_12 − 1) ≈ 1 − 2·0.355 − 2·0.275 ≈ −0.26`` (the sums are the
Stimson–Jeffery values at contact), so R is **indefinite** at ``φ_a = 0.74``.
Those modes are correct only for isolated pairs or dilute scenes; dense
scenes without the far field should use ``"singular"``.

Gap floor: pairs with ``r < 2 + min_gap`` (argument of :func:`build_resistance`,
default ``two_sphere.MIN_GAP``; a scene's ``effects.lubrication.min_gap``; contact
or overlap) are evaluated at ``r = 2 + min_gap`` and counted in
:attr:`ResistanceMatrix.n_floored`; R2B∞ is taken at the same floored
distance, so such pairs never yield NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sdrepro.box import LeesEdwardsBox
from sdrepro.hydro.pair_blocks import KK_TO_SD
from sdrepro.hydro.pair_correction import ISOLATED_DIAGONAL, pair_correction_table
from sdrepro.hydro.two_sphere import MIN_GAP, check_min_gap
from sdrepro.hydro.system import (NotPositiveDefiniteError, ResistanceError, add_pairs_dense_nb, cholesky, diagnose,
                                  solve_cholesky)
from sdrepro.neighbors import pairs_within

__all__ = [
    "FAR_FIELD_OPTIONS",
    "LUBRICATION_OPTIONS",
    "ISOLATED_DIAGONAL",
    "ResistanceMatrix",
    "ResistanceError",
    "NotPositiveDefiniteError",
    "assemble_resistance",
    "build_resistance",
    "split_blocks",
    "cholesky_factor",
    "cholesky_solve",
]

FAR_FIELD_OPTIONS = ("none", "ewald")
LUBRICATION_OPTIONS = ("exact", "lubrication", "singular", "none")

# ISOLATED_DIAGONAL (isolated-sphere resistance per particle, SD units, docs/theory.md §1.4)
# is defined in sdrepro.hydro.pair_correction and re-exported here.

_KINEMATIC = (0, 1, 2)
_STRAIN = (3, 4, 5)


# NotPositiveDefiniteError: the name of earlier releases of the one error type of a non-SPD
# resistance, sdrepro.hydro.system.ResistanceError (an alias, kept for one release).


@dataclass(frozen=True)
class ResistanceMatrix:
    """A dense resistance matrix with the pair data it was built from.

    Attributes:
        matrix: ``(6N, 6N)`` resistance, SD units, order of the module docstring.
        i, j: ``(P,)`` indices of the pairs within the cutoff (``i < j``).
        dr: ``(P, 2)`` minimum-image separations ``x_j − x_i`` [a].
        n_floored: number of pairs evaluated at the gap floor (contact or overlap).
        far_field: the ``far_field`` option used.
        lubrication: the ``lubrication`` option used.
        cutoff: pair cutoff [a].
    """

    matrix: np.ndarray
    i: np.ndarray
    j: np.ndarray
    dr: np.ndarray
    n_floored: int
    far_field: str
    lubrication: str
    cutoff: float

    @property
    def gaps(self) -> np.ndarray:
        """Surface gaps ``ξ = r − 2`` [a] of the pairs (negative = overlap)."""
        return np.hypot(self.dr[:, 0], self.dr[:, 1]) - 2.0

    @property
    def n_particles(self) -> int:
        """Number of particles N."""
        return self.matrix.shape[0] // 6


def _check_positions(positions: object) -> np.ndarray:
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim == 2 and pos.shape[1] == 3:
        if np.any(pos[:, 2] != 0.0):
            raise ValueError("positions has non-zero z; the monolayer needs every centre at z = 0.")
        pos = pos[:, :2]
    if pos.ndim != 2 or pos.shape[1] != 2 or pos.shape[0] < 1:
        raise ValueError(
            f"positions must have shape (N, 2) (x, y in sphere radii), N >= 1; got {pos.shape}."
        )
    if not np.all(np.isfinite(pos)):
        raise ValueError("positions contains NaN or inf; pass finite coordinates.")
    return np.ascontiguousarray(pos)


def _far_field_resistance(positions: np.ndarray, box: LeesEdwardsBox, strain: float) -> np.ndarray:
    try:
        from sdrepro.hydro.far_field import resistance  # noqa: PLC0415  (helper "ewald")
    except ImportError as exc:  # pragma: no cover - depends on another helper's module
        raise ValueError(
            "far_field='ewald' needs sdrepro.hydro.far_field.resistance, which is not "
            "available; pass r_inf=(M∞)⁻¹ explicitly or use far_field='none'."
        ) from exc
    return np.asarray(resistance(positions, (box.hx, box.hy), strain=strain), dtype=np.float64)


def build_resistance(
    positions: np.ndarray,
    box: LeesEdwardsBox,
    strain: float,
    far_field: str = "none",
    lubrication: str = "exact",
    cutoff: float = 4.0,
    r_inf: np.ndarray | None = None,
    min_gap: float = MIN_GAP,
) -> ResistanceMatrix:
    """Assemble the resistance and keep the pair list and floor count.

    Args:
        positions: ``(N, 2)`` centres [a] (``(N, 3)`` with ``z = 0`` accepted).
        box: the Lees–Edwards cell.
        strain: shear strain ``γ`` (sets the image offset, docs/theory.md §6).
        far_field: ``"none"`` or ``"ewald"`` (see the module table).
        lubrication: ``"exact"``, ``"lubrication"``, ``"singular"`` or ``"none"``.
        cutoff: pair cutoff on the centre distance [a]; ``2 < cutoff ≤
            min(hx, hy)/2`` (default 4, Townsend's choice, docs/theory.md §5).
        r_inf: precomputed ``(M∞)⁻¹``, ``(6N, 6N)``, for ``far_field="ewald"``;
            built with ``sdrepro.hydro.far_field.resistance`` when ``None``.
            Must be ``None`` for ``far_field="none"``.
        min_gap: gap floor [a], ``>= two_sphere.MIN_GAP`` (the default).

    Returns:
        :class:`ResistanceMatrix`.
    """
    if not isinstance(box, LeesEdwardsBox):
        raise ValueError(f"box must be a sdrepro.box.LeesEdwardsBox; got {type(box).__name__}.")
    if far_field not in FAR_FIELD_OPTIONS:
        raise ValueError(f"far_field={far_field!r} is not known; use one of {FAR_FIELD_OPTIONS}.")
    if lubrication not in LUBRICATION_OPTIONS:
        raise ValueError(
            f"lubrication={lubrication!r} is not known; use one of {LUBRICATION_OPTIONS}."
        )
    c = float(cutoff)
    if not (math.isfinite(c) and c > 2.0):
        raise ValueError(f"cutoff must be a finite centre distance > 2 [a]; got {cutoff!r}.")
    floor = check_min_gap(min_gap)
    pos = _check_positions(positions)
    n = pos.shape[0]
    if far_field == "none":
        if r_inf is not None:
            raise ValueError("r_inf is only used with far_field='ewald'; drop it or set far_field.")
        R = np.diag(np.tile(ISOLATED_DIAGONAL, n))
    else:
        if r_inf is None:
            R = _far_field_resistance(pos, box, strain)
        else:
            R = np.array(r_inf, dtype=np.float64, copy=True)
        if R.shape != (6 * n, 6 * n) or not np.all(np.isfinite(R)):
            raise ValueError(
                f"r_inf must be a finite (6N, 6N) = ({6 * n}, {6 * n}) matrix (M∞)⁻¹; "
                f"got shape {R.shape}."
            )
    if lubrication == "none" or n < 2:
        empty = np.empty(0, np.int64)
        return ResistanceMatrix(R, empty, empty, np.empty((0, 2)), 0, far_field, lubrication, c)
    i, j, dr = pairs_within(pos, box, strain, c)
    n_floored = 0
    if i.size:
        r = np.hypot(dr[:, 0], dr[:, 1])
        table, n_floored = pair_correction_table(r, far_field, lubrication, c, floor)
        add_pairs_dense_nb(
            R,
            i,
            j,
            dr,
            np.ascontiguousarray(table[:, 0::2]),
            np.ascontiguousarray(table[:, 1::2]),
            KK_TO_SD,
        )
    return ResistanceMatrix(R, i, j, dr, int(n_floored), far_field, lubrication, c)


def assemble_resistance(*args, **kwargs) -> np.ndarray:
    """Dense ``(6N, 6N)`` monolayer resistance (see the module docstring).

    Same arguments as :func:`build_resistance` (positions, box, strain, far_field,
    lubrication, cutoff, r_inf); returns only the matrix.
    """
    return build_resistance(*args, **kwargs).matrix


def split_blocks(R: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Kinematic / strain sub-blocks of a ``(6N, 6N)`` resistance.

    With ``V_α = (U_x − y_α, U_y, Ω_z + 1/2)`` and ``ℰ_α = (0, 1/√2, 0)``
    (imposed shear, docs/theory.md §5), force and torque balance read
    ``R_VV·V = R_VE·ℰ + F^P`` and the hydrodynamic stresslet is
    ``S^H = −R_SV·V + R_SE·ℰ`` (paper eqs. 5 and 8).

    Args:
        R: ``(6N, 6N)`` resistance.

    Returns:
        ``(R_VV, R_VE, R_SV, R_SE)``, each ``(3N, 3N)``; rows/columns ordered
        per particle as ``(F_x, F_y, T_z)``/``(U_x, U_y, Ω_z)`` for V and
        ``(S1, S2, S3)``/``(E1, E2, E3)`` for E. ``R_VE`` is the raw block of
        R (its columns act on ``−E``).
    """
    R = np.asarray(R, dtype=np.float64)
    if R.ndim != 2 or R.shape[0] != R.shape[1] or R.shape[0] % 6:
        raise ValueError(f"R must be a square (6N, 6N) matrix; got shape {R.shape}.")
    n = R.shape[0] // 6
    kin = (6 * np.arange(n)[:, None] + np.array(_KINEMATIC)[None, :]).ravel()
    strn = (6 * np.arange(n)[:, None] + np.array(_STRAIN)[None, :]).ravel()
    return (
        R[np.ix_(kin, kin)],
        R[np.ix_(kin, strn)],
        R[np.ix_(strn, kin)],
        R[np.ix_(strn, strn)],
    )


def cholesky_factor(
    A: np.ndarray, pairs: ResistanceMatrix | None = None, block: int = 6
) -> np.ndarray:
    """Lower Cholesky factor of a symmetric positive-definite matrix.

    Args:
        A: ``(n, n)`` symmetric matrix (e.g. R or R_VV); symmetry is checked
            to ``1e-10`` relative.
        pairs: optional :class:`ResistanceMatrix` used to name the offending
            pair in the error message.
        block: unknowns per particle in ``A`` (6 for R, 3 for R_VV).

    Returns:
        ``L`` with ``A = L Lᵀ``.

    Raises:
        ResistanceError: (``NotPositiveDefiniteError``) with the failing pivot,
            particle and the smallest gap when ``pairs`` is given
            (``sdrepro.hydro.system.diagnose``).
    """
    A = np.asarray(A, dtype=np.float64)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"A must be square; got shape {A.shape}.")
    scale = max(float(np.max(np.abs(A))), 1e-300)
    asym = float(np.max(np.abs(A - A.T))) / scale
    if asym > 1e-10:
        raise ResistanceError(
            f"matrix is not symmetric (max |A − Aᵀ|/max|A| = {asym:.2e})."
        )

    def diagnosis(reason, pivot):
        return diagnose(A, reason, what="the resistance matrix", pairs=pairs, pivot=pivot, block=block)

    return cholesky(A, clean=True, diagnosis=diagnosis)


def cholesky_solve(L: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``A x = b`` given the lower factor ``L`` from :func:`cholesky_factor`.

    Args:
        L: ``(n, n)`` lower Cholesky factor.
        b: ``(n,)`` or ``(n, k)`` right-hand side.
    """
    return solve_cholesky(L, np.asarray(b, dtype=np.float64), what="cholesky_solve")
