"""Tests of sdrepro.hydro.two_sphere against independent sources.

Independent references used here (none is the code's own output):

* the general size-ratio coefficient polynomials of Jeffrey & Onishi (1984)
  and Jeffrey (1992) (as corrected by Townsend 2023, arXiv:1802.08226),
  implemented below with exact fractions and evaluated at lambda = 1;
* floor / input-validation contracts stated in the module docstring.
"""

from fractions import Fraction as F

import numpy as np
import pytest

from sdrepro.hydro import two_sphere as ts
from sdrepro.hydro.two_sphere import MIN_GAP, SCALAR_NAMES, resistance_scalars, scalar_table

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
