"""Fused near-field correction R2B − R2B∞ of the kinematic scalars (the engine's hot path).

Stokesian Dynamics adds, per pair, the exact two-sphere resistance minus the
part the far field already holds, ``R2B − R2B∞`` (docs/theory.md §5). The
engine's stepping evaluations need only the 16 leading scalars of
``two_sphere.SCALAR_NAMES`` (X^A … Y^H, "11" and "12"; the M letters enter
the stresslets alone). Evaluated as two Chebyshev sums, the exact remainder on
the dyadic panels of :mod:`sdrepro.hydro.two_sphere` (24 terms) and R2B∞ on
the panels of :mod:`sdrepro.hydro.two_body_far` (12 terms, found by bisection),
that is ~370 ns per pair (``benchmarks/bench_near_correction.py``; 67 ns for the
fused path below), the largest single cost of a step at N = 25.

Here the same quantity is the singular part, exact,

    g1/ξ + g2 ln(1/ξ) + g3 ξ ln(1/ξ)     (two_sphere.SINGULAR_COEFFICIENTS)

plus **one** polynomial of the smooth difference

    D(ξ) = [R2B − singular](ξ) − R2B∞(2 + ξ),

on :data:`SUBPANELS` equal sub-panels of each dyadic panel
[2^(e−1), 2^e) of the gap ξ = r − 2 (in a), for 2^−(LEVELS−1) ≤ ξ < 2
(centre distances below the 4 a lubrication cutoff), :data:`DEGREE`
coefficients each. The coefficients are fitted on first use (:func:`powers`, not at import), at the first-kind
Chebyshev points, to the exact tables' remainder (``two_sphere.exact_kernel``
without its singular part) and to the *direct* R2B∞ (the 12 × 12 inverse of
``two_body_far``, not its interpolant), so D is at least as accurate as the
two-sum path: :data:`FIT_ACCURACY` bounds the error relative to
max(1, |R2B − R2B∞|) (measured 8e-15; tests/test_near_correction.py), against the 1e-12 (CHEB_ACCURACY) bound of the
R2B∞ interpolant the two-sum path carries. Gaps outside the range return
``False`` and the caller uses the two-sum path.

Units: K&K normalisation (docs/theory.md §1.5), as ``two_sphere`` returns them.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sdrepro.hydro import two_sphere
from sdrepro.hydro.two_body_far import r2b_inf_direct_table

__all__ = ["N_SCALARS", "LEVELS", "SUBPANELS", "DEGREE", "XI_MIN", "XI_MAX", "FIT_ACCURACY",
           "COEFFS", "POWERS", "SINGULAR", "fitted", "coefficients", "powers", "in_range",
           "near_correction_into", "near_correction_pair_into", "near_correction_table"]

#: The leading scalars of SCALAR_NAMES the kinematic rows need (XA11 … YH12).
N_SCALARS = 16
#: Dyadic panels [2^(e-1), 2^e), e = 1, 0, …, 2 − LEVELS.
LEVELS = 20
#: Equal sub-panels per dyadic panel.
SUBPANELS = 4
#: Chebyshev coefficients per sub-panel.
DEGREE = 10
#: Gap range of the table [a]: 2^-19 ≈ 1.9e-6 <= ξ < 2.
XI_MIN = 2.0 ** (1 - LEVELS)
XI_MAX = 2.0
#: Documented bound on |fused − (exact − direct R2B∞)| / max(1, |R2B − R2B∞|) (tested).
FIT_ACCURACY = 5.0e-14

assert two_sphere.SCALAR_NAMES[N_SCALARS - 1] == "YH12"


def _nodes() -> np.ndarray:
    """Gaps of the first-kind Chebyshev points of every sub-panel, (LEVELS*SUBPANELS, DEGREE)."""
    k = np.arange(DEGREE)
    t = np.cos(np.pi * (k + 0.5) / DEGREE)
    out = np.empty((LEVELS * SUBPANELS, DEGREE))
    for p in range(LEVELS):
        lo = 2.0 ** (-p)  # panel p = 1 - e spans [2^-p, 2^(1-p))
        w = lo / SUBPANELS
        for s in range(SUBPANELS):
            a = lo + s * w
            out[p * SUBPANELS + s] = a + 0.5 * w * (t + 1.0)
    return out


def _smooth_difference(xi: np.ndarray) -> np.ndarray:
    """D(ξ) (P, N_SCALARS): exact remainder (no singular part) minus the direct R2B∞."""
    ts = two_sphere
    zero_g = np.zeros_like(ts.EXACT_G)
    rem = np.empty((xi.shape[0], 22))
    for n in range(xi.shape[0]):
        ts.exact_kernel(float(xi[n]), zero_g, ts.EXACT_NEAR, ts.EXACT_PANELS, ts.EXACT_FAR, rem[n])
    return rem[:, :N_SCALARS] - r2b_inf_direct_table(2.0 + xi)[:, :N_SCALARS]


def _fit() -> np.ndarray:
    k = np.arange(DEGREE)
    theta = np.pi * (k + 0.5) / DEGREE
    T = np.cos(np.outer(k, theta))  # T_j(t_m)
    x = _nodes()
    f = _smooth_difference(x.ravel()).reshape(x.shape[0], DEGREE, N_SCALARS)
    coef = (2.0 / DEGREE) * np.einsum("jm,pmc->pjc", T, f)
    coef[:, 0, :] *= 0.5
    return np.ascontiguousarray(coef)


_FIT: dict = {}


def fitted() -> bool:
    """Whether the fit has been made in this process (importing the module makes none)."""
    return "coeffs" in _FIT


def coefficients() -> np.ndarray:
    """Chebyshev coefficients of D, (LEVELS*SUBPANELS, DEGREE, N_SCALARS): the fit, made on
    first use (~35 ms) and kept (importing the module fits nothing; issue 16 item 3)."""
    if "coeffs" not in _FIT:
        _FIT["coeffs"] = _fit()
    return _FIT["coeffs"]


def powers() -> np.ndarray:
    """The polynomials of :func:`coefficients` in powers of the local variable t in [-1, 1],
    highest power first, (LEVELS*SUBPANELS, DEGREE, N_SCALARS): evaluated by Horner's rule,
    all scalars at once (2.3x faster than Clenshaw's recurrence here; degree 9 on [-1, 1]
    with coefficients decaying to 1e-15, the two agree to 1e-15 relative, tested). Made on
    first use and kept."""
    if "powers" not in _FIT:
        coeffs = coefficients()
        _FIT["powers"] = np.ascontiguousarray(np.stack(
            [np.stack([np.polynomial.chebyshev.cheb2poly(coeffs[q, :, c])[::-1] for c in range(N_SCALARS)],
                      axis=1)
             for q in range(coeffs.shape[0])]))
    return _FIT["powers"]


def __getattr__(name):
    """``COEFFS`` and ``POWERS``, the module constants of earlier releases: the lazy fit."""
    if name == "COEFFS":
        return coefficients()
    if name == "POWERS":
        return powers()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: Singular coefficients (g1, g2, g3) of the kinematic scalars, (N_SCALARS, 3).
SINGULAR = np.ascontiguousarray(two_sphere.EXACT_G[:N_SCALARS])


@njit(cache=True, inline="always")
def in_range(xi):
    """Whether the fused table covers gap ``xi`` [a]: ``XI_MIN <= xi < XI_MAX``."""
    return XI_MIN <= xi < XI_MAX


@njit(cache=True, inline="always")
def _panel(xi):
    """``(row of powers(), t)``: the sub-panel of gap ``xi`` and its local variable in [-1, 1)."""
    mant, e = math.frexp(xi)  # xi = mant 2^e, 0.5 <= mant < 1: dyadic panel 1 - e
    u = (2.0 * mant - 1.0) * SUBPANELS
    s = min(int(u), SUBPANELS - 1)
    return (1 - e) * SUBPANELS + s, 2.0 * (u - s) - 1.0


@njit(cache=True, inline="always")
def _singular(xi):
    """``(1/ξ, ln(1/ξ), ξ ln(1/ξ))``, what the singular coefficients multiply."""
    L = -math.log(xi)
    return 1.0 / xi, L, xi * L


@njit(cache=True, inline="always")
def near_correction_into(xi, powers, g, out):
    """R2B − R2B∞ (K&K, the N_SCALARS leading scalars) at gap ``xi`` into ``out``.

    Args:
        xi: gap r − 2 [a].
        powers, g: :func:`powers`, :data:`SINGULAR`.
        out: ``(N_SCALARS,)``, overwritten when in range.

    Returns:
        True if ``XI_MIN <= xi < XI_MAX`` (written), else False (``out`` untouched).
    """
    if not in_range(xi):
        return False
    p, t = _panel(xi)
    m = powers[p]
    K = m.shape[0]
    nc = m.shape[1]
    for c in range(nc):  # Horner's rule, the scalars innermost (vectorised)
        out[c] = m[0, c]
    for j in range(1, K):
        for c in range(nc):
            out[c] = out[c] * t + m[j, c]
    inv, L, xl = _singular(xi)
    for c in range(nc):
        out[c] += g[c, 0] * inv + g[c, 1] * L + g[c, 2] * xl
    return True


@njit(cache=True, inline="always")
def near_correction_pair_into(xa, xb, powers, g, oa, ob):
    """:func:`near_correction_into` at two gaps in range (:func:`in_range`, unchecked here) into
    ``oa`` and ``ob``: the same operations per scalar (bitwise, tested), the two Horner
    recurrences interleaved so that each hides the other's latency (~25 % faster a pair)."""
    pa, ta = _panel(xa)
    pb, tb = _panel(xb)
    ma = powers[pa]
    mb = powers[pb]
    K = ma.shape[0]
    nc = ma.shape[1]
    for c in range(nc):
        oa[c] = ma[0, c]
        ob[c] = mb[0, c]
    for j in range(1, K):
        for c in range(nc):
            oa[c] = oa[c] * ta + ma[j, c]
            ob[c] = ob[c] * tb + mb[j, c]
    inva, La, xla = _singular(xa)
    invb, Lb, xlb = _singular(xb)
    for c in range(nc):
        oa[c] += g[c, 0] * inva + g[c, 1] * La + g[c, 2] * xla
        ob[c] += g[c, 0] * invb + g[c, 1] * Lb + g[c, 2] * xlb


def near_correction_table(r: np.ndarray) -> np.ndarray:
    """R2B − R2B∞ (K&K, (P, N_SCALARS)) at centre distances ``r`` [a] from the fused table.

    Outside the table's range, ``None`` rows are not produced: a ``ValueError``
    names the offending distance (use ``two_sphere.scalar_table`` minus
    ``two_body_far.r2b_inf_table`` there).
    """
    arr = np.atleast_1d(np.asarray(r, dtype=np.float64))
    out = np.empty((arr.size, N_SCALARS))
    table = powers()
    for n, rn in enumerate(arr):
        if not near_correction_into(float(rn) - 2.0, table, SINGULAR, out[n]):
            raise ValueError(f"r = {rn!r} a is outside the fused table's range "
                             f"[2 + {XI_MIN:.3g}, {2.0 + XI_MAX}) a")
    return out
