"""``sdrepro.hydro.jeffrey_onishi``: the twin-multipole series and their resummation.

Independent expectations:

* the leading series coefficients of X^A and Y^A from the method of reflections,
  derived here: the two-sphere mobility of equal spheres to O(r^-4) (Batchelor 1976,
  J. Fluid Mech. 74, 1, far-field forms at lambda = 1: x^a_11 = 1 - 15/(4 r^4),
  x^a_12 = 3/(2r) - 1/r^3, y^a_11 = 1 + O(r^-6), y^a_12 = 3/(4r) + 1/(2 r^3)) inverted as a
  2x2 matrix: X^A_11 = 1 + 9/(4r^2) + 93/(16r^4), X^A_12 = -3/(2r) - 19/(8r^3),
  Y^A_11 = 1 + 9/(16r^2), Y^A_12 = -3/(4r) - 59/(64 r^3); with t = 2/r;
* the closed forms of the singular sums against their partial sums;
* the resummation against the plain power series where that converges (t = 0.4).
The tabulated functions themselves are checked in ``test_two_sphere.py``.
"""
from __future__ import annotations

import numpy as np
import pytest

from sdrepro.hydro import jeffrey_onishi as jo


@pytest.fixture(scope="module")
def coeffs():
    return jo.split_11_12(jo.series_coefficients(60))


def test_leading_coefficients_are_the_method_of_reflections(coeffs):
    # in t = 2/r: 1/r = t/2, 1/r^2 = t^2/4, 1/r^3 = t^3/8, 1/r^4 = t^4/16
    want = {"XA11": {0: 1.0, 2: 9 / 16, 4: 93 / 256}, "XA12": {1: -3 / 4, 3: -19 / 64},
            "YA11": {0: 1.0, 2: 9 / 64}, "YA12": {1: -3 / 8, 3: -59 / 512}}
    for name, terms in want.items():
        c, parity = coeffs[name]
        for m, value in terms.items():
            assert c[m] == pytest.approx(value, rel=1e-14, abs=1e-15), (name, m)
        assert np.all(c[np.arange(c.size) % 2 != parity] == 0.0), name
    assert {n: coeffs[n][1] for n in ("XA11", "XA12", "YB11", "XC12")} == \
        {"XA11": 0, "XA12": 1, "YB11": 1, "XC12": 1}
    assert set(coeffs) == set(jo.SCALAR_NAMES)


@pytest.mark.parametrize("parity", [0, 1])
def test_singular_sums_equal_their_partial_sums(parity):
    t = np.array([0.1, 0.5, 0.9])
    m = np.arange(1, 4001)
    m = m[m % 2 == parity] if parity else m[(m % 2 == 0) & (m >= 2)]
    tm = t[:, None] ** m[None, :]
    direct = (tm.sum(1), (2.0 / m * tm).sum(1), (4.0 / (m * (m + 2)) * tm).sum(1))
    for got, want in zip(jo.singular_sums(t, parity), direct):
        np.testing.assert_allclose(got, want, rtol=1e-12)


def test_resummation_equals_the_power_series_where_it_converges(coeffs):
    t = np.array([0.2, 0.4])
    for name in ("XA11", "XA12", "YB12", "XC11"):
        c, parity = coeffs[name]
        plain = np.polynomial.polynomial.polyval(t, c)
        g = jo.SINGULAR_COEFFICIENTS[name]
        np.testing.assert_allclose(jo.resummed_series(c, parity, g, t), plain, rtol=1e-13,
                                   err_msg=name)
    # a purely singular series (D_m = 0) is summed exactly by the closed forms
    g = (0.25, 0.225, 3 / 112)
    m = np.arange(400, dtype=float)
    c = np.where((m % 2 == 0) & (m > 0), g[0] + 2 * g[1] / np.maximum(m, 1)
                 - 4 * g[2] / (np.maximum(m, 1) * (m + 2)), 0.0)
    c[0] = 1.0
    s1, s2, s3 = jo.singular_sums(np.array([0.99]), 0)
    assert jo.resummed_series(c, 0, g, np.array([0.99]))[0] == \
        pytest.approx(1.0 + g[0] * s1[0] + g[1] * s2[0] - g[2] * s3[0], rel=1e-14)
