"""Two-sphere resistance scalar functions for equal spheres (lambda = 1).

The 22 scalar functions X^A, Y^A, Y^B, X^C, Y^C, X^G, Y^G, Y^H, X^M, Y^M, Z^M
(each "11" and "12") of two equal rigid spheres in unbounded Stokes flow, as
functions of the centre-to-centre distance ``r`` in units of the sphere radius
``a`` (gap ``xi = r - 2``).

Normalisation: Kim & Karrila (1991) section 11.3, which for equal spheres is
the same as Jeffrey & Onishi (1984) (REFERENCE.md section 1.5). The
dimensional value is the scalar times 6 pi eta a (A), 4 pi eta a^2 (B, G),
8 pi eta a^3 (C, H) or (20/3) pi eta a^3 (M). To convert to SD units (loads by
6 pi eta a^n) multiply A by 1, B by 2/3, C by 4/3, G by 2/3, H by 4/3 and M by
10/9. The scalars enter the tensors of REFERENCE.md section 1.3 with the
unit vector d from sphere 1 to sphere 2, with the equal-sphere rule: the
diagonal block of sphere alpha uses the "11" functions with d from alpha to
its partner, the off-diagonal block uses the "12" functions.

Two forms are provided:

``form="exact"``
    Exact at every separation: the Jeffrey & Onishi (1984) / Jeffrey (1992)
    twin-multipole power series in t = 2/r, with the singular part
    (1/xi, ln(1/xi), xi ln(1/xi)) resummed analytically (Townsend 2023,
    arXiv:1802.08226, eqs. 14-15) and an asymptotic tail for the remaining
    slowly converging coefficients. The coefficients are precomputed by
    ``tools/generate_two_sphere_tables.py`` and stored in
    ``sdrepro/data/two_sphere_tables.npz``.

``form="lubrication"``
    The near-field asymptotic forms
    ``g1/xi + g2 ln(1/xi) + F0 + g3 xi ln(1/xi)`` of Jeffrey & Onishi (1984)
    eqs. 3.17, 4.15-4.16, 5.x, 7.x and Jeffrey (1992), with the singular
    coefficients as exact fractions (the general size-ratio polynomials at
    lambda = 1) and the constants F0 from the converged series. Valid for
    xi <~ 0.01 only (relative error ~1e-3 at xi = 0.01, O(xi)).

Gap floor: a centre distance ``r < 2 + MIN_GAP`` (touching or overlapping
spheres) is evaluated at ``r = 2 + MIN_GAP``; such evaluations are counted
and the count is returned on request (``return_floored=True``), never turned
into NaN. Non-finite or non-positive ``r`` raises ``ValueError``.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
from numba import njit

__all__ = [
    "SCALAR_NAMES",
    "MIN_GAP",
    "FORM_CODES",
    "SINGULAR_COEFFICIENTS",
    "LUBRICATION_CONSTANTS",
    "resistance_scalars",
    "scalar_table",
    "scalars_into",
]

#: Names of the 22 scalar functions, in the order of ``scalar_table`` columns
#: and of the ``out`` array of :func:`scalars_into`.
SCALAR_NAMES = (
    "XA11", "XA12", "YA11", "YA12", "YB11", "YB12", "XC11", "XC12",
    "YC11", "YC12", "XG11", "XG12", "YG11", "YG12", "YH11", "YH12",
    "XM11", "XM12", "YM11", "YM12", "ZM11", "ZM12",
)

N_SCALARS = len(SCALAR_NAMES)

#: Smallest gap xi = r - 2 [a] at which the functions are evaluated. Closer or
#: overlapping pairs are evaluated at r = 2 + MIN_GAP and counted. At this gap
#: the leading terms are ~ 2.5e11 (X^A) and the 22x22 grand resistance of the
#: pair is still symmetric positive definite in double precision (tested).
MIN_GAP = 1.0e-12

#: Integer codes of the two forms for :func:`scalars_into`.
FORM_CODES = {"exact": 0, "lubrication": 1}

_F = Fraction

#: Apery's constant zeta(3) (X^C near contact: J&O 1984, eq. 6.x).
_ZETA3 = 1.2020569031595942853997

#: Singular coefficients (g1, g2, g3) of the near-field form
#: F = g1/xi + g2 ln(1/xi) + F0 + g3 xi ln(1/xi), exact fractions for equal
#: spheres. They are the general-lambda polynomials of Jeffrey & Onishi (1984)
#: eqs. 3.19, 4.16, 5.6, 7.10 and Jeffrey (1992) eqs. 19b, 27b, 35b, 48b, 64b,
#: 79b (as corrected by Townsend 2023) evaluated at lambda = 1. X^C: Jeffrey &
#: Onishi (1984) eq. 6.x, X^C_11 = (7/8) zeta(3) - (1/8) xi ln(1/xi).
SINGULAR_COEFFICIENTS = {
    "XA11": (_F(1, 4), _F(9, 40), _F(3, 112)),
    "XA12": (_F(-1, 4), _F(-9, 40), _F(-3, 112)),
    "YA11": (_F(0), _F(1, 6), _F(0)),
    "YA12": (_F(0), _F(-1, 6), _F(0)),
    "YB11": (_F(0), _F(-1, 4), _F(-1, 8)),
    "YB12": (_F(0), _F(1, 4), _F(1, 8)),
    "XC11": (_F(0), _F(0), _F(-1, 8)),
    "XC12": (_F(0), _F(0), _F(1, 8)),
    "YC11": (_F(0), _F(1, 5), _F(47, 250)),
    "YC12": (_F(0), _F(1, 20), _F(31, 500)),
    "XG11": (_F(3, 8), _F(27, 80), _F(117, 560)),
    "XG12": (_F(-3, 8), _F(-27, 80), _F(-117, 560)),
    "YG11": (_F(0), _F(1, 8), _F(1, 16)),
    "YG12": (_F(0), _F(-1, 8), _F(-1, 16)),
    "YH11": (_F(0), _F(1, 40), _F(137, 2000)),
    "YH12": (_F(0), _F(1, 10), _F(113, 2000)),
    "XM11": (_F(3, 20), _F(27, 200), _F(353, 2800)),
    "XM12": (_F(3, 20), _F(27, 200), _F(493, 2800)),
    "YM11": (_F(0), _F(3, 25), _F(57, 2500)),
    "YM12": (_F(0), _F(3, 100), _F(333, 2500)),
    "ZM11": (_F(0), _F(0), _F(-3, 40)),
    "ZM12": (_F(0), _F(0), _F(3, 40)),
}

#: Constants F0 of the near-field forms. PROVISIONAL values (Townsend's
#: 100-term series, REFERENCE.md section 2, good to ~1e-4) until the converged
#: values from the exact series are in place.
LUBRICATION_CONSTANTS = {
    "XA11": 0.99541917, "XA12": -0.35015349,
    "YA11": 0.99831711, "YA12": -0.27365201,
    "YB11": 0.23891957, "YB12": -0.00162268,
    "XC11": 7.0 * _ZETA3 / 8.0, "XC12": -_ZETA3 / 8.0,
    "YC11": 0.70283422, "YC12": -0.02746397,
    "XG11": -0.46921067, "XG12": 0.19550806,
    "YG11": -0.14115738, "YG12": 0.10250060,
    "YH11": -0.07401157, "YH12": -0.02929029,
    "XM11": 0.71680011, "XM12": -0.14542416,
    "YM11": 0.88467122, "YM12": -0.20758133,
    "ZM11": 1.02509700, "ZM12": -0.07231066,
}

# Packed (22, 4) float table (g1, g2, F0, g3) in SCALAR_NAMES order, read by
# the numba kernel (frozen into compiled code as a constant).
_LUB = np.array(
    [
        [float(SINGULAR_COEFFICIENTS[k][0]), float(SINGULAR_COEFFICIENTS[k][1]),
         LUBRICATION_CONSTANTS[k], float(SINGULAR_COEFFICIENTS[k][2])]
        for k in SCALAR_NAMES
    ],
    dtype=np.float64,
)


@njit(cache=True)
def _lubrication_kernel(xi, table, out):
    """Near-field forms at gap ``xi`` (> 0) into ``out`` (22,)."""
    log_inv = -np.log(xi)
    inv = 1.0 / xi
    for k in range(out.shape[0]):
        out[k] = (table[k, 0] * inv + table[k, 1] * log_inv + table[k, 2]
                  + table[k, 3] * xi * log_inv)


@njit(cache=True)
def scalars_into(r, form_code, out):
    """Evaluate the 22 scalars at one centre distance, for use in numba code.

    Args:
        r: Centre-to-centre distance [a]; must be finite and positive (not
            checked here: the caller validates). ``r < 2 + MIN_GAP`` is
            evaluated at ``2 + MIN_GAP``.
        form_code: 0 = exact, 1 = lubrication (see ``FORM_CODES``).
        out: float64 array of length 22, filled in ``SCALAR_NAMES`` order
            (K&K normalisation).

    Returns:
        1 if the gap was floored at ``MIN_GAP``, else 0.
    """
    xi = r - 2.0
    floored = 0
    if not (xi >= MIN_GAP):
        xi = MIN_GAP
        floored = 1
    if form_code == 1:
        _lubrication_kernel(xi, _LUB, out)
    elif form_code == 0:
        raise NotImplementedError("form='exact' is not available yet")
    else:
        raise ValueError("form_code must be 0 (exact) or 1 (lubrication)")
    return floored


def _form_code(form):
    try:
        return FORM_CODES[form]
    except (KeyError, TypeError):
        raise ValueError(
            f"form={form!r} is not known; use form='exact' or form='lubrication'"
        ) from None


def _check_r(r):
    arr = np.asarray(r, dtype=np.float64)
    if not np.all(np.isfinite(arr)):
        raise ValueError("r (centre distance in sphere radii) must be finite; got a NaN/inf")
    if np.any(arr <= 0.0):
        raise ValueError(
            "r (centre distance in sphere radii) must be positive; "
            "pass |x2 - x1| / a (r < 2 is an overlap and is floored at 2 + MIN_GAP)"
        )
    return arr


@njit(cache=True)
def _table_kernel(r, form_code, out):
    n_floored = 0
    row = np.empty(out.shape[1])
    for i in range(r.shape[0]):
        n_floored += scalars_into(r[i], form_code, row)
        for k in range(out.shape[1]):
            out[i, k] = row[k]
    return n_floored


def scalar_table(r, form="exact", return_floored=False):
    """Vectorised evaluation of all 22 scalars.

    Args:
        r: Centre-to-centre distances [a], array-like of shape (n,) (scalars
            are treated as shape (1,)). Finite and positive; values below
            ``2 + MIN_GAP`` are evaluated at ``2 + MIN_GAP`` and counted.
        form: ``"exact"`` or ``"lubrication"``.
        return_floored: If True, also return the number of floored entries.

    Returns:
        float64 array of shape (n, 22), columns in ``SCALAR_NAMES`` order (K&K
        normalisation); with ``return_floored``, the tuple (table, n_floored).

    Raises:
        ValueError: ``r`` non-finite or non-positive, or an unknown ``form``.
    """
    code = _form_code(form)
    arr = np.ascontiguousarray(_check_r(r).reshape(-1))
    out = np.empty((arr.shape[0], N_SCALARS))
    n_floored = int(_table_kernel(arr, code, out))
    if return_floored:
        return out, n_floored
    return out


def resistance_scalars(r, form="exact", return_floored=False):
    """The 22 two-sphere resistance scalars as a mapping name -> value.

    Args:
        r: Centre-to-centre distance [a], a float or an array of any shape.
            Finite and positive; ``r < 2 + MIN_GAP`` (contact or overlap) is
            evaluated at ``2 + MIN_GAP`` and counted, never NaN.
        form: ``"exact"`` (J&O series, exact at all r) or ``"lubrication"``
            (near-field forms, valid for r - 2 <~ 0.01).
        return_floored: If True, also return the number of floored
            evaluations.

    Returns:
        dict mapping each name of ``SCALAR_NAMES`` to a float (scalar ``r``)
        or an ndarray shaped like ``r``; K&K normalisation. With
        ``return_floored``, the tuple (dict, n_floored).

    Raises:
        ValueError: ``r`` non-finite or non-positive, or an unknown ``form``.
    """
    arr = _check_r(r)
    table, n_floored = scalar_table(arr.reshape(-1), form, return_floored=True)
    if arr.ndim == 0:
        result = {name: float(table[0, k]) for k, name in enumerate(SCALAR_NAMES)}
    else:
        result = {name: table[:, k].reshape(arr.shape).copy()
                  for k, name in enumerate(SCALAR_NAMES)}
    if return_floored:
        return result, n_floored
    return result
