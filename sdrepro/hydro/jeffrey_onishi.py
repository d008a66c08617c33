"""Jeffrey & Onishi twin-multipole recurrences for equal spheres (private).

Used offline by ``tools/generate_two_sphere_tables.py`` to compute the power
series coefficients of the 22 two-sphere resistance scalars in t = 2/r
(r = centre distance in sphere radii), and by the tests as a slow
cross-check. Nothing here is called on the simulation's hot path.

Sources (facts and formulas only, re-implemented):

* D. J. Jeffrey & Y. Onishi (1984), J. Fluid Mech. 139, 261 ("J&O"):
  X^A (eqs. 3.x), Y^A, Y^B (4.x, 5.x), X^C (6.x), Y^C (7.x).
* D. J. Jeffrey (1992), Phys. Fluids A 4, 16 ("J"): X^G, Y^G, Y^H, X^M,
  Y^M, Z^M.
* A. K. Townsend (2023), Phys. Fluids 35, 127126 / arXiv:1802.08226 ("T"),
  which collects and corrects the recurrences (T eqs. 5-8, J&O 4.6-4.11,
  J 58, J 73-76) and the resummation of the singular part (T eqs. 14-15).

Conventions. Each family of coefficients P_{npq}, V_{npq}, Q_{npq} is stored
*scaled*: ``X~_{npq} = X_{npq} 2^{-(p+q)}``, which keeps every number O(1)
(the binomial weights C(n+s, k) are stored as C(n+s, k) 2^{-(n+s)}); for
lambda = 1 the power-series coefficient of t^m of a function is then
``prefactor * sum_q X~_{n0, m-q, q}`` (T eq. 9 with lambda = 1: the
2^{-m}(1+lambda)^{-m} f_m of the papers). Recurrence children always have a
smaller n + p + q, so all coefficients with n + p + q <= K are computed in
order of increasing p + q and stored in a flat tetrahedral array laid out so
that each recurrence sum is a contiguous dot product.

X^C (rotation about the line of centres) uses the rotlet-only recurrence
Q_{npq} = sum_{s=1}^{q} C(n+s, n) s/(n+1) Q_{s, q-s-1, p-n}, Q_{n00} =
delta_{1n} (J&O section 6); it is checked against Jeffery's exact bispherical
series in the tests.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
from numba import njit

#: The 22 scalar names (public as ``two_sphere.SCALAR_NAMES``).
SCALAR_NAMES = (
    "XA11", "XA12", "YA11", "YA12", "YB11", "YB12", "XC11", "XC12",
    "YC11", "YC12", "XG11", "XG12", "YG11", "YG12", "YH11", "YH12",
    "XM11", "XM12", "YM11", "YM12", "ZM11", "ZM12",
)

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

#: Near-contact constants known in closed form: X^C_11 = lambda^3 (1+lambda)^-3
#: zeta(3, lambda/(1+lambda)) and X^C_12 = -lambda^3 (1+lambda)^-3 zeta(3)
#: (J&O 1984 section 6; T eqs. 26-27) at lambda = 1 (zeta(3, 1/2) = 7 zeta(3)).
EXACT_F0 = {"XC11": 7.0 * _ZETA3 / 8.0, "XC12": -_ZETA3 / 8.0}


# Family codes.
_FAM_XA = 0  # P, V; weights C(n+s, n), s >= 1          (XA, XG, XM)
_FAM_YA = 1  # P, V, Q; weights C(n+s, n+1), s >= 1     (YA, YB, YG, YC, YH, YM)
_FAM_ZM = 2  # P, V, Q; weights C(n+s, n+2), s >= 2     (ZM)
_FAM_XC = 3  # Q only; weights C(n+s, n), s >= 1        (XC)

#: How each scalar function's series is obtained, lambda = 1, K&K
#: normalisation. Per function type: (family, P start n, Q start n, array
#: ("P" or "Q"), n0, prefactor, (parity, sign) of the 11 function, (parity,
#: sign) of the 12 function). "P start n" = N means P_{n00} = V_{n00} =
#: delta_{Nn} (0: none); the function is prefactor * sum_q X_{n0, m-q, q}.
#: The 11 function is sign * sum over m of that parity of c_m t^m, likewise
#: the 12 function (T eqs. 14-46 at lambda = 1; J&O 3.15, 4.x; J eqs. 19-81).
FUNCTION_SPECS = {
    "XA": (_FAM_XA, 1, 0, "P", 1, 1.0, (0, 1.0), (1, -1.0)),
    "YA": (_FAM_YA, 1, 0, "P", 1, 1.0, (0, 1.0), (1, -1.0)),
    "YB": (_FAM_YA, 1, 0, "Q", 1, 2.0, (1, 1.0), (0, -1.0)),
    "XC": (_FAM_XC, 0, 1, "Q", 1, 1.0, (0, 1.0), (1, -1.0)),
    "YC": (_FAM_YA, 0, 1, "Q", 1, 1.0, (0, 1.0), (1, 1.0)),
    "XG": (_FAM_XA, 1, 0, "P", 2, 0.75, (1, 1.0), (0, -1.0)),
    "YG": (_FAM_YA, 1, 0, "P", 2, 0.75, (1, 1.0), (0, -1.0)),
    "YH": (_FAM_YA, 0, 1, "P", 2, -0.375, (0, 1.0), (1, 1.0)),
    "XM": (_FAM_XA, 2, 0, "P", 2, 1.0, (0, 1.0), (1, 1.0)),
    "YM": (_FAM_YA, 2, 0, "P", 2, 1.0, (0, 1.0), (1, 1.0)),
    "ZM": (_FAM_ZM, 2, 0, "P", 2, 1.0, (0, 1.0), (1, -1.0)),
}


@njit(cache=True)
def _layout(K):
    """Flat layout of (n, p, q), n + p + q <= K.

    The entry (n, p, q) lives at ``base[q, n + p] + n``: for fixed third index
    q and fixed n + p, consecutive n are contiguous, which is exactly the
    access pattern of the recurrences (children (s, j - s, c) for s = 1..j).
    """
    base = np.full((K + 1, K + 1), -1, dtype=np.int64)
    c = 0
    for q in range(K + 1):
        for j in range(K + 1 - q):
            base[q, j] = c
            c += j + 1
    return base, c


@njit(cache=True)
def _half_binomials(N):
    """hb[n, k] = C(n, k) 2^{-n} for 0 <= k <= n <= N (no overflow)."""
    hb = np.zeros((N + 1, N + 1))
    hb[0, 0] = 1.0
    for n in range(1, N + 1):
        hb[n, 0] = 0.5 * hb[n - 1, 0]
        for k in range(1, n + 1):
            hb[n, k] = 0.5 * (hb[n - 1, k - 1] + hb[n - 1, k])
    return hb


@njit(cache=True)
def _weights(fam, K):
    """Per-(n, s) weights of the recurrence terms, scaling factors included.

    Rows: 0..3 the P-equation terms (P at p-n+1, P at p-n-1, V at p-n+1,
    Q at p-n+1), 4 the V-equation sum (P at p-n-1), 5..6 the Q-equation terms
    (Q at p-n, P at p-n). The 2^{level(child) - level(parent)} factors of the
    scaled storage (2, 1/2, 1/2, 1, 1/2, 1/2, 1) are folded in.
    """
    hb = _half_binomials(2 * K + 2)
    w = np.zeros((7, K + 1, K + 1))
    for n in range(1, K + 1):
        fn = float(n)
        for s in range(1, K + 1):
            fs = float(s)
            if fam == _FAM_XA or fam == _FAM_XC:
                h = hb[n + s, n]
            elif fam == _FAM_YA:
                h = hb[n + s, n + 1]
            else:
                if s < 2:
                    continue
                h = hb[n + s, n + 2]
            if fam == _FAM_XA:
                w[0, n, s] = h * 2.0 * (fn * (2 * fn + 1) * (2 * fn * fs - fn - fs + 2)
                                        / (2 * (fn + 1) * (2 * fs - 1) * (fn + fs)))
                w[1, n, s] = -h * 0.5 * fn * (2 * fn - 1) / (2 * (fn + 1))
                w[2, n, s] = -h * 0.5 * fn * (4 * fn * fn - 1) / (2 * (fn + 1) * (2 * fs + 1))
                w[4, n, s] = h * 0.5
            elif fam == _FAM_YA:
                w[0, n, s] = h * 2.0 * ((2 * fn + 1) / (2 * (fn + 1))
                                        * (3 * (fn + fs) - (fn * fs + 1) * (2 * fn * fs - fs - fn + 2))
                                        / (fs * (fn + fs) * (2 * fs - 1)))
                w[1, n, s] = h * 0.5 * fn * (2 * fn - 1) / (2 * (fn + 1))
                w[2, n, s] = h * 0.5 * fn * (4 * fn * fn - 1) / (2 * (fn + 1) * (2 * fs + 1))
                w[3, n, s] = -h * 2 * (4 * fn * fn - 1) / (3 * (fn + 1))
                w[4, n, s] = h * 0.5
                w[5, n, s] = h * 0.5 * fs / (fn + 1)
                w[6, n, s] = -h * 3.0 / (2 * fn * fs * (fn + 1))
            elif fam == _FAM_ZM:
                w[0, n, s] = h * 2.0 * ((2 * fn + 1) / (fn + 1)
                                        * (fn * fs * (fn + fs - 2 * fn * fs - 2)
                                           - 4 * (2 * fn * fs - 4 * fs - 4 * fn + 2))
                                        / (2 * fs * (fn + fs) * (2 * fs - 1)))
                w[1, n, s] = h * 0.5 * fn * (2 * fn - 1) / (2 * (fn + 1))
                w[2, n, s] = h * 0.5 * fn * (2 * fn + 1) * (2 * fn - 1) / (2 * (fn + 1) * (2 * fs + 1))
                w[3, n, s] = -h * 2 * (2 * fn + 1) * (2 * fn - 1) / (fn + 1)
                w[4, n, s] = h * 0.5
                w[5, n, s] = h * 0.5 * fs / (fn + 1)
                w[6, n, s] = -h * 2.0 / (fn * fs * (fn + 1))
            else:  # _FAM_XC: rotlets only
                w[5, n, s] = h * 0.5 * fs / (fn + 1)
    return w


@njit(cache=True)
def _dot(w, arr, start, s0, s1):
    acc = 0.0
    for s in range(s0, s1 + 1):
        acc += w[s] * arr[start + s]
    return acc


@njit(cache=True)
def _run_family(fam, p_start, q_start, K):
    """Scaled P~, V~, Q~ of one family for all n + p + q <= K (flat arrays)."""
    base, size = _layout(K)
    w = _weights(fam, K)
    P = np.zeros(size)
    V = np.zeros(size)
    Q = np.zeros(size)
    smin = 2 if fam == _FAM_ZM else 1
    v_sign = -1.0 if fam == _FAM_XA else 1.0
    for n in range(1, K + 1):
        i = base[0, n] + n
        if n == p_start:
            P[i] = 1.0
            V[i] = 1.0
        if n == q_start:
            Q[i] = 1.0
    for L in range(1, K + 1):
        for n in range(1, K - L + 1):
            fn = float(n)
            vfac = v_sign * 2 * fn / ((fn + 1) * (2 * fn + 3))
            for p in range(0, L + 1):
                q = L - p
                i = base[q, n + p] + n
                cp = p - n + 1
                cm = p - n - 1
                c0 = p - n
                accP = 0.0
                accV = 0.0
                accQ = 0.0
                if fam != _FAM_XC:
                    if cp >= 0:
                        accP += _dot(w[0, n], P, base[cp, q], smin, q)
                        if q - 2 >= smin:
                            accP += _dot(w[2, n], V, base[cp, q - 2], smin, q - 2)
                        if fam != _FAM_XA and q - 1 >= smin:
                            accP += _dot(w[3, n], Q, base[cp, q - 1], smin, q - 1)
                    if cm >= 0:
                        accP += _dot(w[1, n], P, base[cm, q], smin, q)
                        accV = _dot(w[4, n], P, base[cm, q], smin, q)
                    P[i] = accP
                    V[i] = accP + vfac * accV
                if fam != _FAM_XA and c0 >= 0:
                    if q - 1 >= smin:
                        accQ += _dot(w[5, n], Q, base[c0, q - 1], smin, q - 1)
                    if fam != _FAM_XC:
                        accQ += _dot(w[6, n], P, base[c0, q], smin, q)
                    Q[i] = accQ
    return P, V, Q, base


@njit(cache=True)
def _extract(arr, base, K, n0, M):
    """e[m] = sum_q X~_{n0, m-q, q} for m = 0..M."""
    e = np.zeros(M + 1)
    for m in range(M + 1):
        acc = 0.0
        for q in range(m + 1):
            p = m - q
            if n0 + p + q <= K:
                acc += arr[base[q, n0 + p] + n0]
        e[m] = acc
    return e


def series_coefficients(M):
    """Power-series coefficients of all 11 function types, lambda = 1.

    Args:
        M: Highest power of t = 2/r to compute (e.g. 400).

    Returns:
        dict type -> ndarray (M + 1,): c_m with c_m t^m the m-th term
        *before* the 11/12 parity split and signs of ``FUNCTION_SPECS``.
    """
    K = M + 2
    families = {}
    for ftype, spec in FUNCTION_SPECS.items():
        families.setdefault(spec[:3], []).append(ftype)
    out = {}
    for (fam, p_start, q_start), ftypes in families.items():
        P, _V, Q, base = _run_family(fam, p_start, q_start, K)
        for ftype in ftypes:
            _f, _p, _q, which, n0, pref, _s11, _s12 = FUNCTION_SPECS[ftype]
            arr = P if which == "P" else Q
            out[ftype] = pref * _extract(arr, base, K, n0, M)
        del P, _V, Q, base  # one family in memory at a time (~ K^3/6 doubles each)
    return out


def split_11_12(coeffs):
    """Signed, parity-restricted coefficient arrays of the 22 functions.

    Args:
        coeffs: output of :func:`series_coefficients`.

    Returns:
        dict name ("XA11", ...) -> (C (M+1,), parity) with C_m = 0 for m of
        the other parity, such that F(t) = sum_m C_m t^m.
    """
    out = {}
    for ftype, spec in FUNCTION_SPECS.items():
        c = coeffs[ftype]
        m = np.arange(c.shape[0])
        for label, (parity, sign) in (("11", spec[6]), ("12", spec[7])):
            C = np.where(m % 2 == parity, sign * c, 0.0)
            out[ftype + label] = (C, parity)
    return out


def singular_sums(t, parity):
    """Closed forms of the subtracted singular series (T eqs. 14-15).

    For m of the given parity (m >= 1), returns (S1, S2, S3) with
    S1 = sum t^m, S2 = sum (2/m) t^m, S3 = sum 4 t^m / (m (m + 2)).

    Args:
        t: 2/r, array-like with 0 < t < 1.
        parity: 0 (even m >= 2) or 1 (odd m >= 1).
    """
    t = np.asarray(t, dtype=np.float64)
    if parity == 0:
        l1 = np.log1p(-t * t)
        return t * t / (1 - t * t), -l1, 1.0 + (1 - t * t) * l1 / (t * t)
    at2 = 2.0 * np.arctanh(t)
    return t / (1 - t * t), at2, at2 * (1 - 1 / (t * t)) + 2.0 / t


def resummed_series(C, parity, g, t):
    """Evaluate F(t) = sum_m C_m t^m with the singular part summed exactly.

    F = C_0 + sum_{m>=1} D_m t^m + g1 S1 + g2 S2 - g3 S3 with
    D_m = C_m - g1 - 2 g2/m + 4 g3/(m(m+2)) (m of the function's parity), the
    series truncated at the length of ``C``. Exact for t -> 0; near t = 1 the
    truncation error is ~ sum_{m>M} |D_m| t^m (D_m ~ m^-3, oscillating).

    Args:
        C: (M+1,) signed coefficients (zero for the other parity).
        parity: 0 or 1.
        g: (g1, g2, g3) singular coefficients of the function.
        t: 2/r, array-like in (0, 1).
    """
    g1, g2, g3 = (float(x) for x in g)
    m = np.arange(C.shape[0], dtype=np.float64)
    sel = (np.arange(C.shape[0]) % 2 == parity) & (m > 0)
    mm = np.maximum(m, 1.0)
    D = np.where(sel, C - g1 - 2 * g2 / mm + 4 * g3 / (mm * (mm + 2)), 0.0)
    D[0] = C[0]
    S1, S2, S3 = singular_sums(t, parity)
    return np.polynomial.polynomial.polyval(np.asarray(t, dtype=np.float64), D) \
        + g1 * S1 + g2 * S2 - g3 * S3
