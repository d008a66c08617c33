"""The Stokesian-Dynamics pair correction, every form in one module.

Per pair within the lubrication cutoff, SD adds to a *background* resistance the
part of the two-sphere resistance that the background does not already hold
(paper section 2; docs/theory.md section 5; Durlofsky, Brady & Bossis 1987):

==========================  ======================  ===============================================
background                  form                    pair correction (this module)
==========================  ======================  ===============================================
far field ``(M∞)⁻¹``        ``"exact"``             ``R2B_exact − R2B∞`` (:func:`far_field_correction_table`)
far field ``(M∞)⁻¹``        ``"exact"``, stepping   the same, kinematic scalars, fused table for gaps in
                                                    ``near_correction``'s range (:func:`kinematic_correction_nb`)
far field or isolated       ``"singular"``          ``L_sing`` (:func:`singular_table`), and what
                                                    ``"lubrication"`` means over the far field
isolated spheres ``R_iso``  ``"exact"``/``"lub…"``  ``R2B − R_iso,pair`` (:func:`isolated_correction_table`)
==========================  ======================  ===============================================

:func:`pair_correction_table` picks the form for a (far_field, lubrication) option
pair, as :func:`sdrepro.hydro.resistance.build_resistance` documents them; the
system builder :mod:`sdrepro.hydro.system` lifts the scalars into matrices.

Conventions: the 22 scalars of ``two_sphere.SCALAR_NAMES`` ("11" and "12"
functions interleaved, X^A_11, X^A_12, ...), K&K normalisation (docs/theory.md
section 1.5); centre distances ``r`` in sphere radii a. Gaps below the gap floor
``min_gap`` [a] (contact, overlap) are evaluated at ``r = 2 + min_gap`` for *both*
terms of a difference, and counted; every function takes ``min_gap`` (default
``two_sphere.MIN_GAP``; a scene's ``effects.lubrication.min_gap``).

Isolated sphere (docs/theory.md section 1.4): the resistance of one sphere alone is
``diag(1, 1, 4/3, 10/9, 10/9, 10/9)`` in SD units (:data:`ISOLATED_DIAGONAL`); in
K&K normalisation its "11" functions are X^A = Y^A = X^C = Y^C = X^M = Y^M = Z^M = 1
and the rest 0 (:data:`ISOLATED_SCALARS11`, 22-column form :data:`ISOLATED_SCALARS`).
These constants are defined here only.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from sdrepro.hydro import near_correction
from sdrepro.hydro import two_sphere
from sdrepro.hydro.near_correction import in_range, near_correction_into, near_correction_pair_into
from sdrepro.hydro.two_body_far import (
    CHEB_COEFFS,
    CHEB_EDGES,
    check_distances,
    r2b_inf_cheb_into,
    r2b_inf_cheb_table,
    r2b_inf_into,
)
from sdrepro.hydro.two_sphere import MIN_GAP, SCALAR_NAMES, check_min_gap, exact_kernel, scalars_into

__all__ = [
    "ISOLATED_DIAGONAL",
    "ISOLATED_SCALARS11",
    "ISOLATED_SCALARS",
    "KINEMATIC_SCALARS",
    "far_field_correction_nb",
    "far_field_correction_into",
    "far_field_correction_table",
    "isolated_correction_table",
    "singular_table",
    "pair_correction_table",
    "kinematic_tables",
    "kinematic_correction_nb",
    "kinematic_correction_fused_nb",
    "kinematic_correction_fused_pair_nb",
]

#: Isolated-sphere resistance per particle, SD units, order (U_x, U_y, Ω_z, E1, E2, E3).
ISOLATED_DIAGONAL = np.array([1.0, 1.0, 4.0 / 3.0, 10.0 / 9.0, 10.0 / 9.0, 10.0 / 9.0])
#: The "11" scalars of an isolated sphere, K&K, in ``pair_blocks.SCALAR11`` order.
ISOLATED_SCALARS11 = np.array([1.0, 1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0])
#: The same in the 22 columns of ``SCALAR_NAMES`` (the "12" functions are 0).
ISOLATED_SCALARS = np.zeros(len(SCALAR_NAMES))
ISOLATED_SCALARS[0::2] = ISOLATED_SCALARS11

#: Scalars the kinematic rows need, a prefix of SCALAR_NAMES: XA..YH (11 and 12), 16 of
#: 22 (``pair_blocks.pair_block_nb`` reads A, B, C (Y^C only), G, H for R_VV and R_VE; M
#: for R_SE alone).
KINEMATIC_SCALARS = near_correction.N_SCALARS
assert SCALAR_NAMES[KINEMATIC_SCALARS - 1] == "YH12" and SCALAR_NAMES[KINEMATIC_SCALARS] == "XM11"


# ---------------------------------------------------------------------------
# over the far field: R2B - R2B_inf
# ---------------------------------------------------------------------------


@njit(cache=False)
def far_field_correction_nb(r, form_code, out, min_gap=MIN_GAP):
    """``out[:] = R2B(r) − R2B∞(r)`` (22,), form_code 0 exact / 1 lubrication.

    R2B∞ (Chebyshev interpolant, ``two_body_far.r2b_inf_cheb_into``) is evaluated
    at the same (floored) distance as R2B. Returns 1 if the gap was floored at
    ``min_gap`` [a] (unchecked here), else 0.

    ``cache=False`` on purpose: numba's on-disk cache is not invalidated when a
    jitted callee in another module changes (``two_sphere.scalars_into`` and its
    frozen tables), so a cached copy could keep stale coefficients.
    """
    inf = np.empty(22)
    floored = scalars_into(r, form_code, out, min_gap)
    r_eff = r if floored == 0 else 2.0 + min_gap
    r2b_inf_cheb_into(r_eff, CHEB_EDGES, CHEB_COEFFS, inf)
    for k in range(22):
        out[k] -= inf[k]
    return floored


def far_field_correction_into(r: float, form_code: int, out: np.ndarray, min_gap: float = MIN_GAP) -> int:
    """Checked call of :func:`far_field_correction_nb` (22 scalars into ``out``).

    Args:
        r: centre distance [a], ``r ≥ 2`` (gaps below the two-sphere floor are
            handled, and counted, by the two-sphere kernel).
        form_code: 0 exact, 1 lubrication.
        out: ``(22,)`` float64, overwritten.
        min_gap: gap floor [a] (``two_sphere.check_min_gap``).

    Returns:
        1 if the gap was floored at ``min_gap`` (R2B∞ is then taken at the same
        floored distance), else 0.
    """
    floor = check_min_gap(min_gap)
    if out.shape != (22,) or out.dtype != np.float64:
        raise ValueError(
            f"out must be a float64 array of shape (22,); got {out.dtype} {out.shape}."
        )
    if int(form_code) not in (0, 1):
        raise ValueError(f"form_code must be 0 (exact) or 1 (lubrication); got {form_code!r}.")
    return int(far_field_correction_nb(float(r), int(form_code), out, floor))


def far_field_correction_table(r: np.ndarray, form: str = "exact", return_floored: bool = False,
                               min_gap: float = MIN_GAP):
    """``R2B − R2B∞`` as a ``(len(r), 22)`` table (K&K, SCALAR_NAMES order).

    Args:
        r: 1-D array of centre distances [a].
        form: ``"exact"`` or ``"lubrication"`` (the two-sphere form used for R2B).
        return_floored: also return the number of floored distances.
        min_gap: gap floor [a] (``two_sphere.check_min_gap``).

    Distances below ``2 + min_gap`` are floored for both terms.
    """
    arr, _ = check_distances(r)
    table, n_floored = two_sphere.scalar_table(arr, form, return_floored=True, min_gap=min_gap)
    table = np.array(table, dtype=np.float64)
    table -= r2b_inf_cheb_table(np.maximum(arr, 2.0 + float(min_gap)))
    return (table, n_floored) if return_floored else table


# ---------------------------------------------------------------------------
# over the isolated spheres, and the singular form
# ---------------------------------------------------------------------------


def isolated_correction_table(r: np.ndarray, form: str = "exact", return_floored: bool = False,
                              min_gap: float = MIN_GAP):
    """``R2B − R_iso,pair`` (K&K, ``(len(r), 22)``): the two-sphere scalars less the isolated
    values of the "11" functions, so that two spheres alone over ``R_iso`` give exactly R2B
    (gap floor ``min_gap`` [a])."""
    table, n_floored = two_sphere.scalar_table(r, form, return_floored=True, min_gap=min_gap)
    table = np.array(table, dtype=np.float64)
    table[:, 0::2] -= ISOLATED_SCALARS11[None, :]
    return (table, n_floored) if return_floored else table


def singular_table(r: np.ndarray, cutoff: float, min_gap: float = MIN_GAP) -> tuple[np.ndarray, int]:
    """Shifted singular part of the near-field forms, ``(P, 22)`` K&K, and the floored count.

    ``g1·(1/ξ − 1/ξc) + g2·ln(ξc/ξ)``, ``ξc = cutoff − 2``, ``g1, g2`` =
    ``two_sphere.SINGULAR_COEFFICIENTS`` (``sdrepro.hydro.resistance`` docstring); ξ floored
    at ``min_gap`` [a].
    """
    floor = check_min_gap(min_gap)
    g = np.array(
        [[float(two_sphere.SINGULAR_COEFFICIENTS[n][0]), float(two_sphere.SINGULAR_COEFFICIENTS[n][1])]
         for n in SCALAR_NAMES]
    )  # fmt: skip
    xi = r - 2.0
    floored = ~(xi >= floor)
    xi = np.where(floored, floor, xi)
    xc = cutoff - 2.0
    f1 = 1.0 / xi - 1.0 / xc
    f2 = np.log(xc / xi)
    return f1[:, None] * g[None, :, 0] + f2[:, None] * g[None, :, 1], int(np.count_nonzero(floored))


def pair_correction_table(r: np.ndarray, far_field: str, lubrication: str, cutoff: float,
                          min_gap: float = MIN_GAP):
    """The pair correction of a (far_field, lubrication) option pair, ``(table (P, 22), n_floored)``.

    ``"singular"`` (and ``"lubrication"`` over the far field): :func:`singular_table`;
    other forms over ``"ewald"``: :func:`far_field_correction_table`; over ``"none"``:
    :func:`isolated_correction_table` (``sdrepro.hydro.resistance`` module table). Gap
    floor ``min_gap`` [a].
    """
    if lubrication == "singular" or (far_field == "ewald" and lubrication == "lubrication"):
        return singular_table(r, cutoff, min_gap)
    if far_field == "ewald":
        return far_field_correction_table(r, lubrication, return_floored=True, min_gap=min_gap)
    return isolated_correction_table(r, lubrication, return_floored=True, min_gap=min_gap)


# ---------------------------------------------------------------------------
# the stepping form: kinematic scalars, fused table where in range
# ---------------------------------------------------------------------------


def kinematic_tables() -> tuple:
    """The tables :func:`kinematic_correction_nb` reads, cut to :data:`KINEMATIC_SCALARS`
    columns: ``(g, near, panels, far, edges, coef, fused)`` (exact kernel, R2B∞ interpolant,
    ``near_correction.powers()``). Made on first use (the fused table's fit) and kept."""
    global _KINEMATIC_TABLES
    if _KINEMATIC_TABLES is None:
        k = KINEMATIC_SCALARS
        tables = tuple(np.ascontiguousarray(a) for a in (
            two_sphere.EXACT_G[:k], two_sphere.EXACT_NEAR[:k], two_sphere.EXACT_PANELS[:, :k, :],
            two_sphere.EXACT_FAR[:, :k], CHEB_EDGES, CHEB_COEFFS[:, :, :k], near_correction.powers()))
        assert np.array_equal(near_correction.SINGULAR, tables[0])
        _KINEMATIC_TABLES = tables
    return _KINEMATIC_TABLES


_KINEMATIC_TABLES = None


@njit(cache=True)
def kinematic_correction_nb(r, min_gap, g, near, panels, far, edges, coef, fused, row, inf, inf_all,
                            t11, t12):
    """``R2B_exact − R2B∞`` of the kinematic scalars at centre distance ``r``, into ``t11``/``t12``.

    The gap is floored at ``min_gap`` [a] first (unchecked here: ``two_sphere.check_min_gap``).
    Floored gaps in the range of ``near_correction`` (1.9e-6 <= ξ < 2 a) take its fused table
    (one polynomial of the difference instead of two Chebyshev sums, the same scalars
    to 1e-14 relative, tested); other gaps take the exact kernel
    (``two_sphere.exact_kernel``) minus R2B∞ from the
    Chebyshev interpolant at the same floored distance (the direct inverse beyond it,
    a cutoff > 14 a). Returns 1 if the gap was floored, else 0. The tables are :func:`kinematic_tables`; ``row``, ``inf``
    (``KINEMATIC_SCALARS``,) and ``inf_all`` (22,) are work arrays; ``t11``/``t12``
    (11,) receive the "11" and "12" scalars in ``pair_blocks.SCALAR11`` order, their
    M letters left as they are (they enter no kinematic entry).
    """
    floored = kinematic_correction_fused_nb(r, min_gap, g, fused, row, t11, t12)
    if floored >= 0:
        return floored
    xi, floored = _floored_gap(r, min_gap)
    _two_sum_correction_nb(r, xi, min_gap, g, near, panels, far, edges, coef, row, inf, inf_all, t11, t12)
    return floored


@njit(cache=True, inline="always")
def _floored_gap(r, min_gap):
    """``(ξ, floored)``: the gap ``r − 2`` [a] floored at ``min_gap`` (1 if it was)."""
    xi = r - 2.0
    if not (xi >= min_gap):
        return min_gap, 1
    return xi, 0


@njit(cache=True, inline="always")
def kinematic_correction_fused_nb(r, min_gap, g, fused, row, t11, t12):
    """:func:`kinematic_correction_nb` where the floored gap is in the fused table's range
    (``near_correction``), else nothing: returns 1 / 0 (floored or not) when it wrote
    ``t11``/``t12``, −1 when the gap is out of range (nothing written; call
    :func:`kinematic_correction_nb`). With its few arguments the cheap call of a pair loop's
    hot path (a call with all the tables' ~100 arguments cost ~80 ns a pair, about what the
    fused evaluation itself costs); :func:`kinematic_correction_nb` is built on it."""
    xi, floored = _floored_gap(r, min_gap)
    if near_correction_into(xi, fused, g, row):
        _split(row, t11, t12)
        return floored
    return -1


@njit(cache=True, inline="always")
def kinematic_correction_fused_pair_nb(ra, rb, min_gap, g, fused, row, row_b, t11, t12, t11_b, t12_b):
    """:func:`kinematic_correction_fused_nb` of two pairs at once (``near_correction_pair_into``,
    the same values), into ``t11``/``t12`` and ``t11_b``/``t12_b``: returns their floored flags
    ``(fa, fb)``, or ``(-1, -1)`` with nothing written when either gap is out of the table's range."""
    xa, fa = _floored_gap(ra, min_gap)
    xb, fb = _floored_gap(rb, min_gap)
    if not (in_range(xa) and in_range(xb)):
        return -1, -1
    near_correction_pair_into(xa, xb, fused, g, row, row_b)
    _split(row, t11, t12)
    _split(row_b, t11_b, t12_b)
    return fa, fb


@njit(cache=True, inline="always")
def _split(row, t11, t12):
    """The interleaved "11"/"12" scalars of ``row`` (SCALAR_NAMES order) into ``t11`` and ``t12``."""
    for k in range(row.shape[0] // 2):
        t11[k] = row[2 * k]
        t12[k] = row[2 * k + 1]


@njit(cache=True)
def _two_sum_correction_nb(r, xi, min_gap, g, near, panels, far, edges, coef, row, inf, inf_all, t11, t12):
    """:func:`kinematic_correction_nb` outside the fused table's range (``xi`` the floored gap):
    the exact kernel minus R2B∞."""
    nk = g.shape[0]
    r_floor = 2.0 + min_gap
    exact_kernel(xi, g, near, panels, far, row)
    reff = r if r > r_floor else r_floor
    if edges[0] <= reff <= edges[edges.shape[0] - 1]:
        r2b_inf_cheb_into(reff, edges, coef, inf)
    else:  # beyond the interpolant (a cutoff > 14 a): the direct inverse, all 22
        r2b_inf_into(reff, inf_all)
        for k in range(nk):
            inf[k] = inf_all[k]
    for k in range(nk // 2):
        t11[k] = row[2 * k] - inf[2 * k]
        t12[k] = row[2 * k + 1] - inf[2 * k + 1]
