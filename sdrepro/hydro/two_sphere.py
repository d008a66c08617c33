"""Two-sphere resistance scalar functions for equal spheres (lambda = 1).

The 22 scalar functions X^A, Y^A, Y^B, X^C, Y^C, X^G, Y^G, Y^H, X^M, Y^M, Z^M
(each "11" and "12") of two equal rigid spheres in unbounded Stokes flow, as
functions of the centre-to-centre distance ``r`` in units of the sphere radius
``a`` (gap ``xi = r - 2``).

Normalisation: Kim & Karrila (1991) section 11.3, which for equal spheres is
the same as Jeffrey & Onishi (1984) (docs/theory.md section 1.5). The
dimensional value is the scalar times 6 pi eta a (A), 4 pi eta a^2 (B, G),
8 pi eta a^3 (C, H) or (20/3) pi eta a^3 (M). To convert to SD units (loads by
6 pi eta a^n) multiply A by 1, B by 2/3, C by 4/3, G by 2/3, H by 4/3 and M by
10/9. The scalars enter the tensors of docs/theory.md section 1.3 with the
unit vector d from sphere 1 to sphere 2, with the equal-sphere rule: the
diagonal block of sphere alpha uses the "11" functions with d from alpha to
its partner, the off-diagonal block uses the "12" functions.

Two forms are provided:

``form="exact"``
    Exact at every separation, from the Jeffrey & Onishi (1984) / Jeffrey
    (1992) twin-multipole power series in t = 2/r (recurrences as collected
    and corrected by Townsend 2023, arXiv:1802.08226), computed to M = 600
    terms by ``tools/generate_two_sphere_tables.py`` and stored in
    ``sdrepro/data/two_sphere_tables.npz`` (metadata in ``TABLE_METADATA``).
    The singular part (1/xi, ln(1/xi), xi ln(1/xi)) is summed in closed form
    (Townsend 2023, eqs. 14-15). Representation at run time:

    * r >= 4: the power series itself (80 terms, t <= 1/2), which is also the
      far-field expansion to any r;
    * 2^-4 <= xi < 2: singular part + Chebyshev fit (24 terms) of the smooth
      remainder on dyadic panels [2^(e-1), 2^e);
    * xi < 2^-4: singular part + the near-contact expansion
      F0 + sum_{k=1..5} (b_k xi^k + c_k xi^k ln(1/xi)) of the remainder,
      least-squares fitted to the series on 0.035 <= xi <= 0.25. (After the
      singular subtraction the series coefficients still decay only like
      m^-3 and oscillate, so the truncated series itself fails below
      xi ~ 0.03; the oscillating part contributes only ~exp(-c/xi) to the
      function, so the regular expansion is the right model there.)

    Measured accuracy (tests): vs the exact bispherical series of Stimson &
    Jeffery, Brenner and Jeffery (X^A_11 +- X^A_12, X^C_11 +- X^C_12) <= 1e-9
    relative for 2.0001 <= r <= 6; vs Wilson's Lamb's-method tables
    (s' = 2.05-4) <= 4e-6 relative for 21 functions; near-contact constants
    stable to ~1e-8 (Y^M_12: 3e-7). Cost: ~1 us per :func:`scalars_into`.

``form="lubrication"``
    The near-field asymptotic forms
    ``g1/xi + g2 ln(1/xi) + F0 + g3 xi ln(1/xi)`` of Jeffrey & Onishi (1984)
    eqs. 3.17, 4.15-4.16, 5.x, 7.x and Jeffrey (1992), with the singular
    coefficients as exact fractions (the general size-ratio polynomials at
    lambda = 1, ``SINGULAR_COEFFICIENTS``) and the constants F0 from the
    converged series (``LUBRICATION_CONSTANTS``). The error is O(xi)
    (|exact - lubrication| <= 0.4 xi for all 22 functions): <= 1e-3 of
    max(|F|, 1) for xi <= 3e-3, up to ~3e-3 at xi = 0.01 (Y^B_11).

Notes found while building the exact form:

* Y^M_12: the series is inconsistent with the published xi ln(1/xi)
  coefficient 333/2500 (Jeffrey 1992 eq. 64b, lambda = 1); its large-m
  behaviour requires 0.12725(5) (e.g. 318/2500). The exact form fits this
  coefficient freely; the lubrication form keeps the published fraction (a
  difference of 0.006 xi ln(1/xi), below its O(xi) error). The 21 other
  published coefficients agree with the series to <= 2e-5.
* Z^M: the series and Wilson's Lamb's-method values agree at s' >= 2.7 to
  ~3e-9 but drift apart towards contact (|difference| 5e-8 at s' = 2.5,
  5e-6 at 2.2, 5.5e-5 at 2.05); all other functions agree to ~1e-7 there.
  From s' = 2.7 to 2.2 the difference grows like t^36, as a series truncated
  near order 36 would, and the float64 coefficients agree with a 50-digit
  re-run of the recurrence to 2e-13, so a truncation of the tabulated Z^M
  is the likely cause; not settled. The effect on the monolayer M blocks is
  <= 1e-4.

Gap floor: a centre distance ``r < 2 + min_gap`` (touching or overlapping
spheres) is evaluated at ``r = 2 + min_gap``; such evaluations are counted
and the count is returned on request (``return_floored=True``), never turned
into NaN. ``min_gap`` [a] defaults to :data:`MIN_GAP` (its one definition; a
scene sets another with ``effects.lubrication.min_gap``, checked by
:func:`check_min_gap`). Non-finite or non-positive ``r`` raises ``ValueError``.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import numbers
from pathlib import Path

import numpy as np
from numba import njit

from sdrepro.hydro import jeffrey_onishi as _jo

__all__ = [
    "SCALAR_NAMES",
    "MIN_GAP",
    "check_min_gap",
    "FORM_CODES",
    "SINGULAR_COEFFICIENTS",
    "LUBRICATION_CONSTANTS",
    "TABLE_METADATA",
    "resistance_scalars",
    "scalar_table",
    "scalars_into",
]

#: Names of the 22 scalar functions, in the order of ``scalar_table`` columns
#: and of the ``out`` array of :func:`scalars_into`.
SCALAR_NAMES = _jo.SCALAR_NAMES

N_SCALARS = len(SCALAR_NAMES)

#: Default gap floor [a] (the scene's ``effects.lubrication.min_gap`` default): the
#: smallest gap xi = r - 2 at which the functions are evaluated. Closer or
#: overlapping pairs are evaluated at r = 2 + MIN_GAP and counted; it is also the
#: smallest floor :func:`check_min_gap` accepts. At this gap
#: the leading terms are ~ 2.5e11 (X^A) and the 22x22 grand resistance of the
#: pair is still symmetric positive definite in double precision (tested).
MIN_GAP = 1.0e-12


def check_min_gap(min_gap) -> float:
    """``min_gap`` as a float, or ``ValueError``: a gap floor [a] must be finite and
    ``>= MIN_GAP`` (below it the pair's grand resistance is not tested SPD in double
    precision, and ``2 + min_gap`` stops resolving the gap near 4e-16)."""
    if isinstance(min_gap, bool) or not isinstance(min_gap, numbers.Real):
        raise ValueError(f"min_gap (gap floor [a]) must be a number; got {min_gap!r}")
    value = float(min_gap)
    if not (math.isfinite(value) and value >= MIN_GAP):
        raise ValueError(f"min_gap (gap floor [a]) must be finite and >= MIN_GAP = {MIN_GAP:g}; "
                         f"got {min_gap!r}")
    return value

#: Integer codes of the two forms for :func:`scalars_into`.
FORM_CODES = {"exact": 0, "lubrication": 1}

#: Singular coefficients (g1, g2, g3) of the near-field form
#: F = g1/xi + g2 ln(1/xi) + F0 + g3 xi ln(1/xi), exact ``Fraction``s for
#: equal spheres (see ``jeffrey_onishi.SINGULAR_COEFFICIENTS`` for sources).
SINGULAR_COEFFICIENTS = _jo.SINGULAR_COEFFICIENTS

# ---------------------------------------------------------------------------
# Exact form: tables generated by tools/generate_two_sphere_tables.py.
# ---------------------------------------------------------------------------
_DATA_FILE = Path(__file__).resolve().parent.parent / "data" / "two_sphere_tables.npz"
#: SHA-256 of the data file this source was written for. The numba kernels
#: freeze the tables into their (cached) machine code, and numba's cache is
#: keyed on this source file only; pinning the hash here makes a regenerated
#: table force a source change, hence a recompilation.
_DATA_SHA256 = "a441d97e2f7fd2047cb1faf385231c557a295c4ac5d306c4e79e32e4cded7066"


def _load_tables():
    raw = _DATA_FILE.read_bytes()
    digest = hashlib.sha256(raw).hexdigest()
    if digest != _DATA_SHA256:
        raise RuntimeError(
            f"{_DATA_FILE} has SHA-256 {digest}, but two_sphere.py expects {_DATA_SHA256}; "
            "after regenerating the tables update _DATA_SHA256 (this also invalidates "
            "numba's cache of the kernels)"
        )
    with np.load(io.BytesIO(raw)) as z:
        tables = {k: z[k] for k in z.files}
    meta = json.loads(str(tables.pop("meta")))
    names = tuple(meta["names"])
    if names != SCALAR_NAMES:
        raise RuntimeError(f"{_DATA_FILE}: names {names} differ from SCALAR_NAMES")
    return tables, meta


#: Metadata of the exact tables (M, date, generator, fit residuals), a dict.
_TABLES, TABLE_METADATA = _load_tables()
#: The exact form's tables, read by :func:`exact_kernel` (SCALAR_NAMES rows/columns).
EXACT_G = np.ascontiguousarray(_TABLES["g"])            # (22, 3) g1, g2, g3
EXACT_NEAR = np.ascontiguousarray(_TABLES["near"])      # (22, 2K+1) near-contact expansion
EXACT_PANELS = np.ascontiguousarray(_TABLES["panels"])  # (n_panels, 22, n_cheb)
EXACT_FAR = np.ascontiguousarray(_TABLES["far"])        # (n_far, 22) series in t = 2/r


@njit(cache=True)
def exact_kernel(xi, g, near, panels, far, out):
    """Exact scalars at gap ``xi`` (> 0) into ``out`` (22,), K&K normalisation.

    xi >= 2 (r >= 4): power series sum_m C_m t^m, t = 2/r <= 1/2.
    2^-(n_panels-1) <= xi < 2: singular part + Chebyshev remainder on the
    dyadic panel [2^(e-1), 2^e) containing xi.
    Smaller xi: singular part + near-contact expansion of the remainder.
    """
    n = out.shape[0]
    if xi >= 2.0:
        t = 2.0 / (2.0 + xi)
        nf = far.shape[0]
        for k in range(n):
            out[k] = far[nf - 1, k]
        for j in range(nf - 2, -1, -1):
            for k in range(n):
                out[k] = out[k] * t + far[j, k]
        return
    L = -math.log(xi)
    mant, e = math.frexp(xi)  # xi = mant 2^e, 0.5 <= mant < 1
    p = 1 - e
    if p < panels.shape[0]:
        x = 4.0 * mant - 3.0
        x2 = 2.0 * x
        nc = panels.shape[2]
        for k in range(n):
            b1 = 0.0
            b2 = 0.0
            for j in range(nc - 1, 0, -1):
                b0 = x2 * b1 - b2 + panels[p, k, j]
                b2 = b1
                b1 = b0
            out[k] = x * b1 - b2 + panels[p, k, 0]
    else:
        kmax = near.shape[1] // 2
        for k in range(n):
            acc = near[k, 0]
            pw = 1.0
            for j in range(1, kmax + 1):
                pw *= xi
                acc += (near[k, 2 * j - 1] * L + near[k, 2 * j]) * pw
            out[k] = acc
    inv = 1.0 / xi
    for k in range(n):
        out[k] += g[k, 0] * inv + g[k, 1] * L + g[k, 2] * xi * L


#: Constants F0 of the near-field forms, from the converged exact series
#: (the constant of the near-contact expansion fitted in
#: tools/generate_two_sphere_tables.py); X^C: the exact 7 zeta(3)/8 and
#: -zeta(3)/8 (J&O 1984 section 6). They differ from Townsend's 100-term values
#: (docs/theory.md section 2) by up to ~1e-4, e.g. X^A_11: 0.995361 here (the
#: exact bispherical value is 0.9953608) against 0.995419 there.
LUBRICATION_CONSTANTS = {name: float(EXACT_NEAR[k, 0]) for k, name in enumerate(SCALAR_NAMES)}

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
def scalars_into(r, form_code, out, min_gap=MIN_GAP):
    """Evaluate the 22 scalars at one centre distance, for use in numba code.

    Args:
        r: Centre-to-centre distance [a]; must be finite and positive (not
            checked here: the caller validates). ``r < 2 + min_gap`` is
            evaluated at ``2 + min_gap``.
        form_code: 0 = exact, 1 = lubrication (see ``FORM_CODES``).
        out: float64 array of length 22, filled in ``SCALAR_NAMES`` order
            (K&K normalisation).
        min_gap: gap floor [a] (checked by the caller, :func:`check_min_gap`).

    Returns:
        1 if the gap was floored at ``min_gap``, else 0.
    """
    xi = r - 2.0
    floored = 0
    if not (xi >= min_gap):
        xi = min_gap
        floored = 1
    if form_code == 1:
        _lubrication_kernel(xi, _LUB, out)
    elif form_code == 0:
        exact_kernel(xi, EXACT_G, EXACT_NEAR, EXACT_PANELS, EXACT_FAR, out)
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
            "pass |x2 - x1| / a (r < 2 is an overlap and is floored at 2 + min_gap)"
        )
    return arr


@njit(cache=True)
def _table_kernel(r, form_code, out, min_gap):
    n_floored = 0
    row = np.empty(out.shape[1])
    for i in range(r.shape[0]):
        n_floored += scalars_into(r[i], form_code, row, min_gap)
        for k in range(out.shape[1]):
            out[i, k] = row[k]
    return n_floored


def scalar_table(r, form="exact", return_floored=False, min_gap=MIN_GAP):
    """Vectorised evaluation of all 22 scalars.

    Args:
        r: Centre-to-centre distances [a], array-like of shape (n,) (scalars
            are treated as shape (1,)). Finite and positive; values below
            ``2 + min_gap`` are evaluated at ``2 + min_gap`` and counted.
        form: ``"exact"`` or ``"lubrication"``.
        return_floored: If True, also return the number of floored entries.
        min_gap: gap floor [a], ``>= MIN_GAP`` (:func:`check_min_gap`).

    Returns:
        float64 array of shape (n, 22), columns in ``SCALAR_NAMES`` order (K&K
        normalisation); with ``return_floored``, the tuple (table, n_floored).

    Raises:
        ValueError: ``r`` non-finite or non-positive, an unknown ``form``, or a
            bad ``min_gap``.
    """
    code = _form_code(form)
    floor = check_min_gap(min_gap)
    arr = np.ascontiguousarray(_check_r(r).reshape(-1))
    out = np.empty((arr.shape[0], N_SCALARS))
    n_floored = int(_table_kernel(arr, code, out, floor))
    if return_floored:
        return out, n_floored
    return out


def resistance_scalars(r, form="exact", return_floored=False, min_gap=MIN_GAP):
    """The 22 two-sphere resistance scalars as a mapping name -> value.

    Args:
        r: Centre-to-centre distance [a], a float or an array of any shape.
            Finite and positive; ``r < 2 + min_gap`` (contact or overlap) is
            evaluated at ``2 + min_gap`` and counted, never NaN.
        form: ``"exact"`` (J&O series, exact at all r) or ``"lubrication"``
            (near-field forms, valid for r - 2 <~ 0.01).
        return_floored: If True, also return the number of floored
            evaluations.
        min_gap: gap floor [a], ``>= MIN_GAP`` (:func:`check_min_gap`).

    Returns:
        dict mapping each name of ``SCALAR_NAMES`` to a float (scalar ``r``)
        or an ndarray shaped like ``r``; K&K normalisation. With
        ``return_floored``, the tuple (dict, n_floored).

    Raises:
        ValueError: ``r`` non-finite or non-positive, an unknown ``form``, or a
            bad ``min_gap``.
    """
    arr = _check_r(r)
    table, n_floored = scalar_table(arr.reshape(-1), form, return_floored=True, min_gap=min_gap)
    if arr.ndim == 0:
        result = {name: float(table[0, k]) for k, name in enumerate(SCALAR_NAMES)}
    else:
        result = {name: table[:, k].reshape(arr.shape).copy()
                  for k, name in enumerate(SCALAR_NAMES)}
    if return_floored:
        return result, n_floored
    return result
