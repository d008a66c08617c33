"""Tests of sdrepro.hydro.two_sphere against independent sources.

Independent references used here (none is the code's own output):

* exact bispherical-coordinate series, implemented in this file:
  Stimson & Jeffery (1926) for X^A_11 + X^A_12, Brenner (1961) for
  X^A_11 - X^A_12, Jeffery's rotation series for X^C_11 +- X^C_12;
* Wilson's Lamb's-method tables (H. Wilson 2013, J. Comput. Phys. 245, 302),
  copied below from Townsend's scalars_general_resistance.txt (repository
  Pecnut/stokesian-dynamics, MIT licence);
* the general size-ratio coefficient polynomials of Jeffrey & Onishi (1984)
  and Jeffrey (1992) (as corrected by Townsend 2023, arXiv:1802.08226),
  implemented below with exact fractions and evaluated at lambda = 1;
* Batchelor & Green's (1972) A(r) table and far-field series;
* method-of-reflections far-field limits derived from the Rotne-Prager
  far-field mobilities;
* positive definiteness of the 22x22 grand resistance built here from the
  tensor forms of Kim & Karrila section 11.3 / Jeffrey & Onishi (1.6);
* floor / input-validation contracts stated in the module docstring.
"""

import itertools
import math
from fractions import Fraction as F

import numpy as np
import pytest

from sdrepro.hydro import two_sphere as ts
from sdrepro.hydro.two_sphere import MIN_GAP, SCALAR_NAMES, resistance_scalars, scalar_table

from conftest import printed_tolerance

FORMS = ["exact", "lubrication"]


# ---------------------------------------------------------------------------
# General-lambda polynomials (J&O 3.19, 4.16, 5.6, 7.10; Jeffrey 1992 19b,
# 27b, 35b, 48b, 64b, 79b), written out here independently of the module.
# Each entry returns the (1/xi, ln(1/xi), xi ln(1/xi)) coefficients of the
# "11" and "12" functions in K&K normalisation.
# ---------------------------------------------------------------------------
def _general_lambda_coefficients(lam):
    lam = F(lam)
    p = 1 + lam
    xa = (2 * lam**2 / p**3, lam * (1 + 7 * lam + lam**2) / (5 * p**3),
          (1 + 18 * lam - 29 * lam**2 + 18 * lam**3 + lam**4) / (42 * p**3))
    ya = (F(0), 4 * lam * (2 + lam + 2 * lam**2) / (15 * p**3),
          2 * (16 - 45 * lam + 58 * lam**2 - 45 * lam**3 + 16 * lam**4) / (375 * p**3))
    yb = (F(0), -lam * (4 + lam) / (5 * p**2),
          -(32 - 33 * lam + 83 * lam**2 + 43 * lam**3) / (250 * p**2))
    xc = (F(0), F(0), -lam**2 / (4 * p))
    yc11 = (F(0), 2 * lam / (5 * p), (8 + 6 * lam + 33 * lam**2) / (125 * p))
    yc12 = (F(0), lam**2 / (10 * p), lam * (43 - 24 * lam + 43 * lam**2) / (500 * p))
    xg = (3 * lam**2 / p**3, 3 * (lam + 12 * lam**2 - 4 * lam**3) / (10 * p**3),
          (5 + 181 * lam - 453 * lam**2 + 566 * lam**3 - 65 * lam**4) / (140 * p**3))
    yg = (F(0), (4 * lam - lam**2 + 7 * lam**3) / (10 * p**3),
          (32 - 179 * lam + 532 * lam**2 - 356 * lam**3 + 221 * lam**4) / (500 * p**3))
    yh11 = (F(0), (2 * lam - lam**2) / (10 * p**2),
            (16 - 61 * lam + 180 * lam**2 + 2 * lam**3) / (500 * p**2))
    yh12 = (F(0), (lam**2 + 7 * lam**3) / (20 * p**2),
            (43 * lam + 147 * lam**2 - 185 * lam**3 + 221 * lam**4) / (1000 * p**2))
    xm11 = (6 * lam**2 / (5 * p**3), 3 * (lam + 17 * lam**2 - 9 * lam**3) / (25 * p**3),
            (5 + 272 * lam - 831 * lam**2 + 1322 * lam**3 - 415 * lam**4) / (350 * p**3))
    xm12 = (6 * lam**3 / (5 * p**3), 3 * (-4 * lam**2 + 17 * lam**3 - 4 * lam**4) / (25 * p**3),
            (-65 * lam + 832 * lam**2 - 1041 * lam**3 + 832 * lam**4 - 65 * lam**5)
            / (350 * p**3))
    ym11 = (F(0), 6 * (lam - lam**2 + 4 * lam**3) / (25 * p**3),
            (24 - 201 * lam + 882 * lam**2 - 1182 * lam**3 + 591 * lam**4) / (625 * p**3))
    ym12 = (F(0), 3 * (7 * lam**2 - 10 * lam**3 + 7 * lam**4) / (50 * p**3),
            3 * lam * (221 - 728 * lam + 1902 * lam**2 - 728 * lam**3 + 221 * lam**4)
            / (2500 * p**3))
    zm = (F(0), F(0), -3 * (lam**2 + lam**4) / (10 * p**3))

    def neg(c):
        return tuple(-x for x in c)

    # For XA, YA, YB, XC, XG, YG, ZM the 12 coefficients are minus the 11 ones
    # (K&K scaling); YC, YH, XM, YM have their own 12 coefficients.
    return {
        "XA11": xa, "XA12": neg(xa), "YA11": ya, "YA12": neg(ya),
        "YB11": yb, "YB12": neg(yb), "XC11": xc, "XC12": neg(xc),
        "YC11": yc11, "YC12": yc12, "XG11": xg, "XG12": neg(xg),
        "YG11": yg, "YG12": neg(yg), "YH11": yh11, "YH12": yh12,
        "XM11": xm11, "XM12": xm12, "YM11": ym11, "YM12": ym12,
        "ZM11": zm, "ZM12": neg(zm),
    }


@pytest.mark.parametrize("name", SCALAR_NAMES)
def test_singular_coefficients_are_the_jeffrey_onishi_fractions(name):
    expected = _general_lambda_coefficients(1)[name]
    assert tuple(ts.SINGULAR_COEFFICIENTS[name]) == expected


def test_lubrication_form_structure():
    """g1/xi + g2 L + F0 + g3 xi L reproduced exactly by the lubrication form."""
    r = 2.0 + np.array([1e-6, 1e-4, 3e-3, 1e-2])
    xi = r - 2.0  # the gap the module sees (exact in floating point)
    got = resistance_scalars(r, "lubrication")
    L = np.log(1.0 / xi)
    coeffs = _general_lambda_coefficients(1)
    for name in SCALAR_NAMES:
        g1, g2, g3 = (float(c) for c in coeffs[name])
        f0 = ts.LUBRICATION_CONSTANTS[name]
        expected = g1 / xi + g2 * L + f0 + g3 * xi * L
        np.testing.assert_allclose(got[name], expected, rtol=1e-12, atol=1e-13, err_msg=name)


# ---------------------------------------------------------------------------
# API contracts: floor, counting, bad input.
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("form", FORMS)
def test_overlap_is_floored_and_counted_never_nan(form):
    r = np.array([1.0, 1.999, 2.0, 2.0 + 0.5 * MIN_GAP, 2.0 + MIN_GAP, 2.0 + 1e-6, 2.5])
    table, n_floored = scalar_table(r, form, return_floored=True)
    assert n_floored == 4
    assert np.all(np.isfinite(table))
    for i in range(1, 4):
        np.testing.assert_array_equal(table[i], table[0])
    # the floor is the value at xi = MIN_GAP: r = 2 + MIN_GAP (xi = MIN_GAP to
    # round-off, 1e-4 relative) gives the same numbers to that accuracy
    np.testing.assert_allclose(table[4], table[0], rtol=1e-3)
    assert np.all(np.abs(table[0]) < 1e12)
    d, n = resistance_scalars(1.5, form, return_floored=True)
    assert n == 1 and all(np.isfinite(v) for v in d.values())
    _, n = resistance_scalars(2.5, form, return_floored=True)
    assert n == 0


#: a dyadic gap floor [a]: r = 2 + FLOOR is exact in binary, so "evaluated at r = 2 + FLOOR"
#: can be checked bitwise against the scalars at that distance under the default floor
FLOOR = 2.0 ** -13


@pytest.mark.parametrize("form", FORMS)
def test_a_larger_gap_floor_is_the_two_sphere_value_at_2_plus_floor(form):
    """``min_gap``: every r < 2 + min_gap (overlap, touching, closer than the floor) gives
    bitwise the scalars evaluated directly at r = 2 + min_gap (under the default floor,
    which that distance does not reach), and is counted; r at or beyond it is not floored
    and keeps its own value."""
    r = np.array([1.5, 2.0, 2.0 + MIN_GAP, 2.0 + 1e-6, 2.0 + 0.5 * FLOOR, 2.0 + FLOOR, 2.0 + 2 * FLOOR])
    table, n_floored = scalar_table(r, form, return_floored=True, min_gap=FLOOR)
    assert n_floored == 5
    at_floor = scalar_table(np.array([2.0 + FLOOR]), form)[0]
    for k in range(5):
        np.testing.assert_array_equal(table[k], at_floor)
    np.testing.assert_array_equal(table[5], at_floor)  # exactly at the floor: its own value
    np.testing.assert_array_equal(table[6], scalar_table(np.array([2.0 + 2 * FLOOR]), form)[0])
    _, n_default = scalar_table(r, form, return_floored=True)
    assert n_default == 2  # under the default floor only the overlap and the contact
    d, n = resistance_scalars(2.0, form, return_floored=True, min_gap=FLOOR)
    assert n == 1 and d["XA11"] == at_floor[SCALAR_NAMES.index("XA11")]


def test_gap_floor_caps_the_contact_resistance_at_the_published_leading_term():
    """A touching pair (r = 2) floored at f has X^A_11 = 1/(4 f) + (9/40) ln(1/f) + O(1)
    (Jeffrey & Onishi 1984: g1 = 2 l^2/(1 + l)^3, g2 = l(1 + 7l + l^2)/(5(1 + l)^3) at l = 1;
    K&K normalisation; typed here, not read from the package): the squeeze resistance
    the floor leaves is set by f alone, falling as 1/f from the default 1e-12 floor up."""
    prev = math.inf
    for f in (1e-12, 1e-9, 1e-6, 1e-4):
        xa = resistance_scalars(2.0, "exact", min_gap=f)["XA11"]
        singular = 0.25 / f + 9.0 / 40.0 * math.log(1.0 / f)
        assert abs(xa - singular) < 1.5  # the O(1) remainder (F0 = 0.995, plus O(f ln f))
        assert xa < prev
        prev = xa


@pytest.mark.parametrize("bad", [0.0, 1e-13, -1e-6, np.nan, np.inf, "1e-9", None, True])
def test_bad_gap_floor_is_refused_naming_min_gap(bad):
    with pytest.raises(ValueError, match=r"^min_gap \(gap floor \[a\]\) must be"):
        scalar_table(np.array([2.5]), "exact", min_gap=bad)
    with pytest.raises(ValueError, match=r"^min_gap"):
        ts.check_min_gap(bad)
    assert ts.check_min_gap(1e-9) == 1e-9 and ts.check_min_gap(MIN_GAP) == MIN_GAP


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan, np.inf, [2.5, np.nan]])
def test_bad_r_raises_value_error(bad):
    with pytest.raises(ValueError, match="r "):
        resistance_scalars(bad, "lubrication")


def test_unknown_form_raises_value_error():
    with pytest.raises(ValueError, match="form"):
        resistance_scalars(2.5, "near")


@pytest.mark.parametrize("form", FORMS)
def test_scalar_and_array_and_kernel_agree(form):
    r = np.array([[2.001, 2.3], [3.0, 7.5]])
    arr = resistance_scalars(r, form)
    out = np.empty(22)
    for idx in np.ndindex(r.shape):
        one = resistance_scalars(float(r[idx]), form)
        assert ts.scalars_into(float(r[idx]), ts.FORM_CODES[form], out) == 0
        for k, name in enumerate(SCALAR_NAMES):
            assert isinstance(one[name], float)
            assert arr[name].shape == r.shape
            assert arr[name][idx] == one[name] == out[k]



# ---------------------------------------------------------------------------
# Exact bispherical series (equal spheres, r = 2 cosh(alpha)). Written in an
# overflow-safe form: numerator and denominator divided by exp((2n+1) alpha).
# ---------------------------------------------------------------------------
def _bispherical_translation(r):
    """(X^A_11 + X^A_12, X^A_11 - X^A_12): Stimson & Jeffery 1926, Brenner 1961."""
    al = np.arccosh(r / 2.0)
    n = np.arange(1, int(50.0 / al) + 60, dtype=np.float64)
    b = (2 * n + 1) * al
    x = np.exp(-b)
    one_m_x2 = -np.expm1(-2 * b)
    sh2 = np.sinh(al) ** 2
    pref = (4.0 / 3.0) * np.sinh(al) * n * (n + 1) / ((2 * n - 1) * (2 * n + 3))
    num = (1 - x) ** 2 - (2 * n + 1) ** 2 * sh2 * x
    den = one_m_x2 + (2 * n + 1) * np.sinh(2 * al) * x
    together = np.sum(pref * (1 - num / den))
    num = (1 + x) ** 2 + (2 * n + 1) ** 2 * sh2 * x
    den = one_m_x2 - (2 * n + 1) * np.sinh(2 * al) * x
    apart = np.sum(pref * (num / den - 1))
    return together, apart


def _bispherical_rotation(r):
    """(X^C_11 + X^C_12, X^C_11 - X^C_12): co- and counter-rotation (Jeffery 1915)."""
    al = np.arccosh(r / 2.0)
    n = np.arange(1, int(50.0 / al) + 60, dtype=np.float64)
    ratio = (np.sinh(al) / np.sinh(n * al)) ** 3
    return np.sum((-1.0) ** (n + 1) * ratio), np.sum(ratio)


def test_bispherical_reference_reproduces_published_values():
    """Guard the in-test series: docs/theory.md 7a table (6 digits)."""
    assert _bispherical_translation(3.0) == pytest.approx((0.698305, 2.038655), abs=1e-6)
    assert _bispherical_translation(2.05)[1] == pytest.approx(12.71129, abs=1e-5)
    assert _bispherical_rotation(2.5) == pytest.approx((0.942169, 1.071862), abs=1e-6)
    assert _bispherical_rotation(2.0 + 1e-7)[1] == pytest.approx(1.2020569, abs=1e-5)


BISPHERICAL_R = [2.0001, 2.001, 2.01, 2.05, 2.1, 2.5, 3.0, 4.0, 6.0]


@pytest.mark.parametrize("r", BISPHERICAL_R)
def test_exact_translation_along_line_of_centres_vs_bispherical(r):
    d = resistance_scalars(r, "exact")
    together, apart = _bispherical_translation(r)
    assert d["XA11"] + d["XA12"] == pytest.approx(together, rel=1e-6)
    assert d["XA11"] - d["XA12"] == pytest.approx(apart, rel=1e-6)


@pytest.mark.parametrize("r", BISPHERICAL_R)
def test_exact_rotation_about_line_of_centres_vs_bispherical(r):
    d = resistance_scalars(r, "exact")
    co, counter = _bispherical_rotation(r)
    assert d["XC11"] + d["XC12"] == pytest.approx(co, rel=1e-6)
    assert d["XC11"] - d["XC12"] == pytest.approx(counter, rel=1e-6)


# ---------------------------------------------------------------------------
# Wilson's Lamb's-method tables, K&K normalisation, lambda = 1 (docs/theory.md
# 7b). Source: Wilson 2013 via Townsend's scalars_general_resistance.txt
# (Pecnut/stokesian-dynamics, MIT). Stored as printed strings so that the
# tolerance can honour the printed precision.
# ---------------------------------------------------------------------------
_WILSON_COLUMNS = ("XA", "YA", "YB", "XC", "YC", "XG", "YG", "YH", "XM", "YM", "ZM")
_WILSON = {
    (2.05, "11"): "6.67965 1.50312 -0.54319 1.03623 1.34306 8.09107 0.250598 0.0131997 4.14806 1.25504 1.01627",
    (2.05, "12"): "-6.03162 -0.774182 0.77305 -0.129598 0.131262 -8.36149 -0.287184 0.280554 3.28852 -0.0956319 -0.0591352",
    (2.5, "11"): "1.72267 1.16486 -0.124149 1.00702 1.05274 0.784088 0.0457145 -0.00325291 1.25059 1.04541 1.00236",
    (2.5, "12"): "-1.04975 -0.401079 0.297031 -0.0648468 0.0417154 -1.02308 -0.067786 0.0901033 0.376043 -0.0859622 -0.0205042",
    (3.0, "11"): "1.36848 1.09210 -0.0567465 1.00196 1.01799 0.325938 0.0162044 -0.00156236 1.08535 1.01454 1.00052",
    (3.0, "12"): "-0.670175 -0.297176 0.185388 -0.0371454 0.0216647 -0.530278 -0.0289983 0.0481558 0.182265 -0.0611897 -0.00822855",
    (4.0, "11"): "1.16947 1.04330 -0.0203314 1.00030 1.00423 0.110028 0.00356419 -0.000331 1.02060 1.00254 1.00005",
    (4.0, "12"): "-0.427212 -0.204477 0.0981523 -0.0156307 0.00845802 -0.255392 -0.0084855 0.0197006 0.0742488 -0.0313562 -0.00195305",
}
_WILSON_CASES = [
    (s, lab + "", col + lab, text)
    for (s, lab), row in _WILSON.items()
    for col, text in zip(_WILSON_COLUMNS, row.split())
]
#: The one table entry the series does not reproduce to its printed precision (next test).
_ZM_CASE = ("ZM12", 2.05)


@pytest.mark.parametrize("s, lab, name, text",
                         [pytest.param(*c, id=f"{c[2]}@{c[0]}") for c in _WILSON_CASES
                          if (c[2], c[0]) != _ZM_CASE])
def test_exact_vs_wilson_lamb_tables(s, lab, name, text):
    """<= 1e-4 relative, or half a unit of the last printed digit if larger."""
    tol = printed_tolerance(text, rel_floor=1e-4)
    assert resistance_scalars(s, "exact")[name] == pytest.approx(float(text), abs=tol)


def test_zm12_at_2_05_differs_from_wilson_by_the_known_amount():
    """Z^M_12 at s' = 2.05: series -0.0591900, Wilson's table -0.0591352 (9.3e-4 relative).

    A discrepancy with a published table, asserted with its measured size (it is not
    a pass): the J&O/Jeffrey (1992, eqs. 73-76) series and the Lamb's-method values
    drift apart as s' -> 2 (|diff| 5e-8 at 2.5, 5e-6 at 2.2, 1e-5 at 2.1, 5.5e-5 at
    2.05), growing like t^36 -- probably a truncated Z^M in the tabulating code --
    while the 21 other functions agree to ~1e-7. Not settled (sdrepro.hydro.two_sphere notes).
    If either side changes, the bracket fails and the note must be revisited.
    """
    wilson = float(_WILSON[(2.05, "12")].split()[_WILSON_COLUMNS.index("ZM")])
    rel = (resistance_scalars(2.05, "exact")["ZM12"] - wilson) / abs(wilson)
    assert -2e-3 < rel < -5e-4  # measured -9.26e-4: the series is the more negative


# ---------------------------------------------------------------------------
# Near-field forms vs exact.
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("xi", [1e-8, 1e-6, 1e-4, 1e-3, 3e-3])
def test_lubrication_matches_exact_near_contact(xi):
    """<= 1e-3 relative to max(|F|, 1) for xi <= 3e-3 (all 22 functions)."""
    ex = resistance_scalars(2.0 + xi, "exact")
    lu = resistance_scalars(2.0 + xi, "lubrication")
    for name in SCALAR_NAMES:
        assert abs(lu[name] - ex[name]) <= 1e-3 * max(abs(ex[name]), 1.0), name


def test_lubrication_error_at_xi_001_is_the_known_o_xi_term():
    """At xi = 0.01 the near-field forms miss by up to 2.9e-3 (Y^B_11), not 1e-3.

    Measured, relative to max(|F|, 1): Y^B_11 2.90e-3, Y^G_11 1.56e-3, Y^C_11 1.54e-3,
    Y^B_12 1.20e-3, Y^G_12 1.15e-3, Y^M_11 1.07e-3, the other 16 below 1e-3. This is
    the neglected O(xi) term (coefficients up to ~0.36), so the 1e-3 accuracy holds
    only for xi <= 3e-3 (test above); the bracket fails if the forms get better or worse.
    """
    ex = resistance_scalars(2.01, "exact")
    lu = resistance_scalars(2.01, "lubrication")
    err = {name: abs(lu[name] - ex[name]) / max(abs(ex[name]), 1.0) for name in SCALAR_NAMES}
    assert max(err, key=err.get) == "YB11"
    assert 2e-3 < err["YB11"] < 4e-3
    assert sorted(n for n, e in err.items() if e > 1e-3) == [
        "YB11", "YB12", "YC11", "YG11", "YG12", "YM11"]


@pytest.mark.parametrize("xi", [1e-10, 1e-7, 1e-5, 1e-3, 1e-2])
def test_lubrication_error_is_order_xi(xi):
    """exact - lubrication = O(xi): the singular terms and F0 are consistent."""
    r = 2.0 + xi
    xi = r - 2.0
    ex = scalar_table([r], "exact")[0]
    lu = scalar_table([r], "lubrication")[0]
    assert np.all(np.abs(ex - lu) <= 0.4 * xi)


def test_lubrication_constants_of_rotation_are_zeta3():
    """X^C: 7 zeta(3)/8 and -zeta(3)/8 (J&O 1984; Hurwitz zeta(3, 1/2) = 7 zeta(3))."""
    from scipy.special import zeta

    assert ts.LUBRICATION_CONSTANTS["XC11"] == pytest.approx(zeta(3.0, 0.5) / 8, rel=1e-13)
    assert ts.LUBRICATION_CONSTANTS["XC12"] == pytest.approx(-zeta(3.0, 1.0) / 8, rel=1e-13)


def test_lubrication_constant_xa_matches_high_precision_bispherical():
    """docs/theory.md 2: 50-digit bispherical limits 0.9953608 and -0.3502194."""
    assert ts.LUBRICATION_CONSTANTS["XA11"] == pytest.approx(0.9953608, abs=1e-7)
    assert ts.LUBRICATION_CONSTANTS["XA12"] == pytest.approx(-0.3502194, abs=1e-7)


# ---------------------------------------------------------------------------
# Batchelor & Green (1972) relative velocity function A(r).
# ---------------------------------------------------------------------------
def _batchelor_green_A(r):
    d = resistance_scalars(r, "exact")
    return 4.0 / (3.0 * r) * (d["XG11"] - d["XG12"]) / (d["XA11"] - d["XA12"])


@pytest.mark.parametrize("r, A", [(2.05, 0.841839), (2.1, 0.732436), (2.5, 0.347646),
                                  (3.0, 0.186663), (3.5, 0.114775), (4.0, 0.076287),
                                  (4.5, 0.053478)])
def test_batchelor_green_A_table(r, A):
    assert _batchelor_green_A(r) == pytest.approx(A, abs=1.5e-6)


def test_batchelor_green_A_is_one_at_contact():
    assert _batchelor_green_A(2.0 + 1e-10) == pytest.approx(1.0, abs=1e-8)


@pytest.mark.parametrize("r", [10.0, 20.0, 40.0])
def test_batchelor_green_A_far_field_series(r):
    series = 5 / r**3 - 8 / r**5 + 25 / r**6 - 35 / r**8 + 125 / r**9
    assert abs(_batchelor_green_A(r) - series) <= 150.0 / r**10


# ---------------------------------------------------------------------------
# Large r: isolated-sphere limits and method-of-reflections leading terms.
# With the far-field mobilities x^a_12 = 3/(2r) - 1/r^3, y^a_12 = 3/(4r) +
# 1/(2r^3) (Rotne-Prager, docs/theory.md 4.2), A-A reflections alone fix the
# resistance to O(r^-3) (rotation and stresslet couple at O(r^-4)):
# X^A_12 = -m - m^3 + ..., X^A_11 = 1 + m^2 + ..., with m = x^a_12 (same for Y).
# K&K rotation mobility x^c_12 = 1/r^3, y^c_12 = -1/(2r^3): X^C_12 -> -1/r^3,
# Y^C_12 -> +1/(2r^3).
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("r", [10.0, 20.0, 40.0, 80.0])
def test_far_field_leading_terms(r):
    d = resistance_scalars(r, "exact")
    assert abs(d["XA12"] - (-3 / (2 * r) + 1 / r**3 - 27 / (8 * r**3))) <= 20 / r**5
    assert abs(d["YA12"] - (-3 / (4 * r) - 1 / (2 * r**3) - 27 / (64 * r**3))) <= 20 / r**5
    assert abs(d["XA11"] - (1 + 9 / (4 * r**2))) <= 10 / r**4
    assert abs(d["YA11"] - (1 + 9 / (16 * r**2))) <= 10 / r**4
    assert abs(d["XC12"] + 1 / r**3) <= 1 / r**6
    assert abs(d["YC12"] - 1 / (2 * r**3)) <= 1 / r**5


def test_isolated_sphere_limits_at_large_r():
    d = resistance_scalars(1e4, "exact")
    for name in SCALAR_NAMES:
        isolated = 1.0 if (name[:2] in ("XA", "YA", "XC", "YC", "XM", "YM", "ZM")
                           and name.endswith("11")) else 0.0
        assert d[name] == pytest.approx(isolated, abs=2e-4), name
    huge = resistance_scalars(1e200, "exact")
    assert huge["XA11"] == 1.0 and abs(huge["XA12"]) < 1e-199


# ---------------------------------------------------------------------------
# Grand resistance of the pair (22 x 22) from the tensor forms, SD units.
# ---------------------------------------------------------------------------
_EPS = np.zeros((3, 3, 3))
for _i, _j, _k in itertools.permutations(range(3)):
    _EPS[_i, _j, _k] = np.linalg.det(np.eye(3)[[_i, _j, _k]])
_E5 = np.zeros((5, 3, 3))
_E5[0][0, 0], _E5[0][1, 1] = 1 / np.sqrt(2), -1 / np.sqrt(2)
_E5[1][0, 1] = _E5[1][1, 0] = 1 / np.sqrt(2)
_E5[2][0, 0] = _E5[2][1, 1] = 1 / np.sqrt(6)
_E5[2][2, 2] = -2 / np.sqrt(6)
_E5[3][0, 2] = _E5[3][2, 0] = 1 / np.sqrt(2)
_E5[4][1, 2] = _E5[4][2, 1] = 1 / np.sqrt(2)


def _blocks(sc, lab, d):
    """A, B, C, G5, H5, M5 of one (alpha, beta) block in SD units (K&K x factors)."""
    g = lambda n: sc[n + lab]  # noqa: E731
    I = np.eye(3)
    dd = np.outer(d, d)
    A = g("XA") * dd + g("YA") * (I - dd)
    B = g("YB") * np.einsum("ijk,k->ij", _EPS, d)
    C = g("XC") * dd + g("YC") * (I - dd)
    G = (g("XG") * np.einsum("ij,k->ijk", dd - I / 3, d)
         + g("YG") * (np.einsum("i,jk->ijk", d, I) + np.einsum("j,ik->ijk", d, I)
                      - 2 * np.einsum("i,j,k->ijk", d, d, d)))
    H = g("YH") * (np.einsum("ikl,l,j->ijk", _EPS, d, d) + np.einsum("jkl,l,i->ijk", _EPS, d, d))
    d0 = 1.5 * np.einsum("ij,kl->ijkl", dd - I / 3, dd - I / 3)
    d1 = 0.5 * (np.einsum("i,jl,k->ijkl", d, I, d) + np.einsum("j,il,k->ijkl", d, I, d)
                + np.einsum("i,jk,l->ijkl", d, I, d) + np.einsum("j,ik,l->ijkl", d, I, d)
                - 4 * np.einsum("i,j,k,l->ijkl", d, d, d, d))
    d2 = 0.5 * (np.einsum("ik,jl->ijkl", I, I) + np.einsum("jk,il->ijkl", I, I)
                - np.einsum("ij,kl->ijkl", I, I) + np.einsum("ij,kl->ijkl", dd, I)
                + np.einsum("ij,kl->ijkl", I, dd) - np.einsum("i,jl,k->ijkl", d, I, d)
                - np.einsum("j,il,k->ijkl", d, I, d) - np.einsum("i,jk,l->ijkl", d, I, d)
                - np.einsum("j,ik,l->ijkl", d, I, d) + np.einsum("i,j,k,l->ijkl", d, d, d, d))
    M = g("XM") * d0 + g("YM") * d1 + g("ZM") * d2
    G5 = np.einsum("aij,ijk->ak", _E5, G)
    H5 = np.einsum("aij,ijk->ak", _E5, H)
    M5 = np.einsum("aij,ijkl,bkl->ab", _E5, M, _E5)
    return A, 2 / 3 * B, 4 / 3 * C, 2 / 3 * G5, 4 / 3 * H5, 10 / 9 * M5


def _grand_resistance(sc, d):
    """22x22: rows (F1, F2, T1, T2, S1, S2), columns (U1, U2, W1, W2, -E1, -E2)."""
    R = np.zeros((22, 22))
    u = lambda a: slice(3 * a, 3 * a + 3)  # noqa: E731
    w = lambda a: slice(6 + 3 * a, 9 + 3 * a)  # noqa: E731
    e = lambda a: slice(12 + 5 * a, 17 + 5 * a)  # noqa: E731
    for a, b in itertools.product(range(2), repeat=2):
        lab = "11" if a == b else "12"
        dab = d if (a == 0) else -d  # equal-sphere rule: d from alpha to its partner
        A, B, C, G, H, M = _blocks(sc, lab, dab)
        R[u(a), u(b)] = A
        R[w(a), u(b)] = B
        R[w(a), w(b)] = C
        R[e(a), u(b)] = G
        R[e(a), w(b)] = H
        R[e(a), e(b)] = M
    # blocks F<-W, F<-E, T<-E are the transposes of T<-U, S<-U, S<-W
    R[0:6, 6:12] = R[6:12, 0:6].T
    R[0:6, 12:22] = R[12:22, 0:6].T
    R[6:12, 12:22] = R[12:22, 6:12].T
    return R


def _orientations():
    rng = np.random.default_rng(20261213)
    ds = [np.array([1.0, 0.0, 0.0]), np.array([0.6, 0.8, 0.0]), np.array([0.0, 0.0, 1.0])]
    for _ in range(3):
        v = rng.normal(size=3)
        ds.append(v / np.linalg.norm(v))
    return ds


def test_grand_resistance_single_sphere_limit():
    R = _grand_resistance(resistance_scalars(1e6, "exact"), np.array([1.0, 0, 0]))
    expected = np.diag([1.0] * 6 + [4 / 3] * 6 + [10 / 9] * 10)
    np.testing.assert_allclose(R, expected, atol=5e-6)


@pytest.mark.parametrize("xi", np.geomspace(1e-10, 10.0, 12).tolist() + [1e-12])
def test_grand_resistance_symmetric_positive_definite(xi):
    sc = resistance_scalars(2.0 + xi, "exact")
    rng = np.random.default_rng(7)
    for d in _orientations():
        R = _grand_resistance(sc, d)
        np.testing.assert_allclose(R, R.T, rtol=0, atol=1e-12 * np.abs(R).max())
        np.linalg.cholesky(R)  # raises LinAlgError if not positive definite
        assert np.linalg.eigvalsh(R).min() > 0.0
        U = rng.normal(size=(8, 22))
        assert np.all(np.einsum("ni,ij,nj->n", U, R, U) > 0.0)  # dissipation


@pytest.mark.parametrize("r", [1.0, 1.99, 2.0])
def test_overlap_grand_resistance_is_floored_and_positive_definite(r):
    sc, n_floored = resistance_scalars(r, "exact", return_floored=True)
    assert n_floored == 1
    R = _grand_resistance(sc, np.array([0.6, 0.8, 0.0]))
    assert np.all(np.isfinite(R))
    np.linalg.cholesky(R)


@pytest.mark.parametrize("xi", [1e-12, 1e-8, 1e-5, 1e-3])
def test_lubrication_grand_resistance_positive_definite_near_contact(xi):
    sc = resistance_scalars(2.0 + xi, "lubrication")
    for d in _orientations()[:3]:
        np.linalg.cholesky(_grand_resistance(sc, d))


def test_squeeze_mode_dissipation_diverges_as_one_over_gap():
    """Approaching spheres: U.R.U ~ 2 X^A_11 - 2 X^A_12 ~ 1/xi (J&O 3.17)."""
    d = np.array([1.0, 0.0, 0.0])
    U = np.zeros(22)
    U[0:3], U[3:6] = d, -d
    diss = [U @ _grand_resistance(resistance_scalars(2 + xi, "exact"), d) @ U * xi
            for xi in (1e-8, 1e-10)]
    assert diss == pytest.approx([1.0, 1.0], rel=1e-5)


# ---------------------------------------------------------------------------
# Internal consistency of the exact form's piecewise representation.
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("xi_edge", [2.0**-4, 2.0**-3, 0.25, 0.5, 1.0, 2.0])
def test_exact_form_is_continuous_across_representation_edges(xi_edge):
    r = 2.0 + xi_edge
    below = scalar_table([np.nextafter(r, 0.0)], "exact")[0]
    at = scalar_table([r], "exact")[0]
    np.testing.assert_allclose(below, at, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("r", [2.07, 2.2, 2.9, 3.7, 4.2, 9.0, 17.0])
def test_exact_kernel_matches_direct_series(r):
    """Chebyshev panels / far series vs the resummed J&O series summed directly."""
    from sdrepro.hydro import jeffrey_onishi as jo

    coeffs = ts._TABLES["coeffs"]
    got = scalar_table([r], "exact")[0]
    for k, name in enumerate(SCALAR_NAMES):
        parity = 0 if np.all(coeffs[k, 1::2] == 0.0) else 1
        ref = jo.resummed_series(coeffs[k], parity, ts.SINGULAR_COEFFICIENTS[name], 2.0 / r)
        assert got[k] == pytest.approx(float(ref), rel=1e-11, abs=1e-13), name


def test_table_metadata_documents_generation():
    meta = ts.TABLE_METADATA
    assert meta["M"] >= 400 and meta["generator"].startswith("tools/")
    assert {"date_utc", "stats", "fit_window"} <= set(meta)


# ---------------------------------------------------------------------------
# Cross-implementation: the generator's scaled, flat-layout recurrences vs a
# direct memoised transcription in exact rationals (low orders).
# ---------------------------------------------------------------------------
def _direct_series(kind, n0, order):
    """sum_q P_{n0, m-q, q} 2^-m (or Q for kind 'YB') for m <= order, exact."""
    from functools import lru_cache
    from math import comb

    @lru_cache(None)
    def P(n, p, q):
        if p < 0 or q < 0:
            return F(0)
        if p == 0 and q == 0:
            return F(int(n == (2 if kind == "ZM" else 1)))
        o = F(0)
        if kind == "XA":
            for s in range(1, q + 1):
                o += comb(n + s, n) * (
                    F(n * (2 * n + 1) * (2 * n * s - n - s + 2), 2 * (n + 1) * (2 * s - 1) * (n + s))
                    * P(s, q - s, p - n + 1)
                    - F(n * (2 * n - 1), 2 * (n + 1)) * P(s, q - s, p - n - 1)
                    - F(n * (4 * n * n - 1), 2 * (n + 1) * (2 * s + 1)) * V(s, q - s - 2, p - n + 1))
        elif kind == "YB":
            for s in range(1, q + 1):
                o += comb(n + s, n + 1) * (
                    F(2 * n + 1, 2 * (n + 1))
                    * F(3 * (n + s) - (n * s + 1) * (2 * n * s - s - n + 2), s * (n + s) * (2 * s - 1))
                    * P(s, q - s, p - n + 1)
                    + F(n * (2 * n - 1), 2 * (n + 1)) * P(s, q - s, p - n - 1)
                    + F(n * (4 * n * n - 1), 2 * (n + 1) * (2 * s + 1)) * V(s, q - s - 2, p - n + 1)
                    - F(2 * (4 * n * n - 1), 3 * (n + 1)) * Q(s, q - s - 1, p - n + 1))
        else:  # ZM
            for s in range(2, q + 1):
                o += comb(n + s, n + 2) * (
                    -F(2 * (2 * n + 1) * (2 * n - 1), n + 1) * Q(s, q - s - 1, p - n + 1)
                    + F(n * (2 * n + 1) * (2 * n - 1), 2 * (n + 1) * (2 * s + 1)) * V(s, q - s - 2, p - n + 1)
                    + F(2 * n + 1, n + 1)
                    * F(n * s * (n + s - 2 * n * s - 2) - 4 * (2 * n * s - 4 * s - 4 * n + 2),
                        2 * s * (n + s) * (2 * s - 1))
                    * P(s, q - s, p - n + 1)
                    + F(n * (2 * n - 1), 2 * (n + 1)) * P(s, q - s, p - n - 1))
        return o

    @lru_cache(None)
    def V(n, p, q):
        if p < 0 or q < 0:
            return F(0)
        if p == 0 and q == 0:
            return P(n, 0, 0)
        smin = 2 if kind == "ZM" else 1
        k = 0 if kind == "XA" else (1 if kind == "YB" else 2)
        acc = sum((comb(n + s, n + k) * P(s, q - s, p - n - 1) for s in range(smin, q + 1)), F(0))
        sign = -1 if kind == "XA" else 1
        return P(n, p, q) + sign * F(2 * n, (n + 1) * (2 * n + 3)) * acc

    @lru_cache(None)
    def Q(n, p, q):
        if p < 0 or q < 0 or (p == 0 and q == 0):
            return F(0)
        smin, k, c = (2, 2, F(2)) if kind == "ZM" else (1, 1, F(3, 2))
        return sum((comb(n + s, n + k) * (F(s, n + 1) * Q(s, q - s - 1, p - n)
                                          - c / (n * s * (n + 1)) * P(s, q - s, p - n))
                    for s in range(smin, q + 1)), F(0))

    X = Q if kind == "YB" else P
    return [sum((X(n0, m - q, q) for q in range(m + 1)), F(0)) / 2**m for m in range(order + 1)]


def test_generator_recurrences_match_exact_rational_transcription():
    from sdrepro.hydro import jeffrey_onishi as jo

    order = 10
    got = jo.series_coefficients(order)
    for ftype, kind, n0, pref in (("XA", "XA", 1, 1), ("XG", "XA", 2, F(3, 4)),
                                  ("YB", "YB", 1, 2), ("ZM", "ZM", 2, 1)):
        exact = [float(pref * c) for c in _direct_series(kind, n0, order)]
        np.testing.assert_allclose(got[ftype], exact, rtol=1e-13, atol=1e-16, err_msg=ftype)
