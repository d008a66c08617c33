"""``sdrepro.hydro.ewald_sums``: the radial iterates and the pair scalars of the Ewald kernel.

Independent expectations:

* the iterates ``F_{k+1} = r^-1 dF_k/dr`` of ``f = r`` by hand (F_1 = 1/r, F_2 = -1/r^3,
  F_3 = 3/r^5, ...) and of ``f = r erfc(lam r)`` by numerical differentiation of the
  previous iterate (a 4th-order central difference, written here);
* with ``f = r`` the scalars x^a, y^a are the Rotne-Prager mobility of two equal spheres
  (Rotne & Prager 1969, J. Chem. Phys. 50, 4831):
  x^a_12 = 3/(2r) - 1/r^3, y^a_12 = 3/(4r) + 1/(2 r^3), in units 1/(6 pi eta a);
* the Ewald split: the erfc iterates tend to the free ones as lam -> 0 and vanish
  (faster than any power) as lam r grows.
The assembled far-field mobility is checked against REFERENCE tables in
``test_far_field.py``.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from sdrepro.hydro import ewald_sums as es


def free(r):
    F = np.zeros(es.KMAX + 1)
    es.free_iterates(r, F)
    return F


def erfc_it(r, lam):
    c, p = es.erfc_iterate_coefficients(lam)
    F = np.zeros(es.KMAX + 1)
    es.erfc_iterates(r, lam, c, p, F)
    return F


@pytest.mark.parametrize("r", [2.0, 3.7, 11.0])
def test_free_iterates_by_hand(r):
    # (r^-1 d/dr)^k r = (-1)^(k-1) (2k-3)!! r^(1-2k): 1/r, -1/r^3, 3/r^5, -15/r^7, 105/r^9, -945/r^11
    want = [r, 1 / r, -1 / r**3, 3 / r**5, -15 / r**7, 105 / r**9, -945 / r**11]
    np.testing.assert_allclose(free(r), want, rtol=1e-14)


@pytest.mark.parametrize("lam", [0.3, 0.8])
def test_erfc_iterates_are_successive_radial_derivatives(lam):
    f0 = lambda r: r * math.erfc(lam * r)  # noqa: E731
    for r in (1.5, 2.5, 4.0):
        F = erfc_it(r, lam)
        assert F[0] == pytest.approx(f0(r), rel=1e-15)
        h = 1e-3 * r
        for k in range(es.KMAX):
            g = lambda x: erfc_it(x, lam)[k]  # noqa: E731
            d = (-g(r + 2 * h) + 8 * g(r + h) - 8 * g(r - h) + g(r - 2 * h)) / (12 * h)
            assert F[k + 1] == pytest.approx(d / r, rel=1e-7, abs=1e-12 * abs(F[k + 1]) + 1e-13), (r, k)


def test_ewald_split_limits():
    r = 3.0
    np.testing.assert_allclose(erfc_it(r, 1e-9), free(r), rtol=1e-8)
    far = erfc_it(r, 4.0)  # lam r = 12: erfc(12) ~ 1e-64, exp(-144) ~ 3e-63 (times powers of lam)
    assert np.all(np.abs(far) < 1e-50 * np.abs(free(r)))
    c, p = es.erfc_iterate_coefficients(0.7)
    assert c.tolist() == [1.0, 1.0, -1.0, 3.0, -15.0, 105.0, -945.0]  # the free iterates' factors
    assert np.all(np.triu(p) == 0.0)  # F_k's Gaussian part has powers r^-2j, j < k only


@pytest.mark.parametrize("r", [2.0, 2.5, 6.0, 20.0])
def test_free_scalars_are_the_rotne_prager_mobility(r):
    out = np.zeros(11)
    es.scalars_from_iterates(r, free(r), out)
    xa, ya = out[0], out[1]
    assert xa == pytest.approx(1.5 / r - 1 / r**3, rel=1e-14)
    assert ya == pytest.approx(0.75 / r + 0.5 / r**3, rel=1e-14)
    # the 11 scalars fall off as the multipole orders say: a ~ 1/r, b ~ 1/r^2, c ~ 1/r^3
    out2 = np.zeros(11)
    es.scalars_from_iterates(2 * r, free(2 * r), out2)
    assert out2[2] / out[2] == pytest.approx(0.25, rel=1e-12)  # y^b: pure r^-2
    assert out2[4] / out[4] == pytest.approx(0.125, rel=1e-12)  # y^c: pure r^-3
