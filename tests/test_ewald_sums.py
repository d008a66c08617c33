"""``sdrepro.hydro.ewald_sums``: the radial iterates and the pair scalars of the Ewald kernel.

Independent expectations:

* the iterates ``F_{k+1} = r^-1 dF_k/dr`` of ``f = r`` by hand (F_1 = 1/r, F_2 = -1/r^3,
  F_3 = 3/r^5, ...) and of ``f = r erfc(lam r)`` by numerical differentiation of the
  previous iterate (a 4th-order central difference, written here);
* with ``f = r`` the scalars x^a, y^a are the Rotne-Prager mobility of two equal spheres
  (Rotne & Prager 1969, J. Chem. Phys. 50, 4831):
  x^a_12 = 3/(2r) - 1/r^3, y^a_12 = 3/(4r) + 1/(2 r^3), in units 1/(6 pi eta a);
* the Ewald split: the erfc iterates tend to the free ones as lam -> 0 and vanish
  (faster than any power) as lam r grows;
* the reciprocal sum's pieces against plain enumerations written here: the k_z presum in
  moment form against the multipliers added term by term (``kz_presum_direct``), the pair
  sum against a numpy ``cos``/``sin`` contraction over every ordered pair, the in-plane
  wave vectors against a brute-force search of the (n1, n2) lattice.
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


def _cell(n, strain, tol, aspect=1.0):
    """A phi_a = 0.74 sheared cell of n spheres: (hx, hy, delta, zc, lam, kc)."""
    from sdrepro.box import LeesEdwardsBox
    from sdrepro.hydro import far_field

    h = math.sqrt(n * math.pi / 0.74)
    hx, hy = h, h * aspect
    delta = LeesEdwardsBox(hx, hy).offset(strain)
    lam, _, kc = far_field.ewald_parameters(hx, hy, tol, None)
    return hx, hy, delta, 100.0 * hy, lam, kc


def _multipliers(n, strain, tol, aspect, presum):
    """The cell's wave vectors and its multipliers summed over k_z by ``presum``:
    ``(hx, kpar, C, S)``."""
    from sdrepro.hydro import far_field

    hx, hy, delta, zc, lam, kc = _cell(n, strain, tol, aspect)
    kpar, w = far_field._wave_vectors(hx, hy, delta, kc)
    C = np.zeros((kpar.shape[0], 6, 6))
    S = np.zeros_like(C)
    presum(kpar, w / (hx * hy * zc), zc, lam, kc, C, S)
    return hx, kpar, C, S


CELLS = [(25, 0.3, 1e-6, 1.0), (25, 0.77, 1e-10, 1.0), (9, -1.4, 1e-10, 1.3), (100, 0.2, 1e-8, 1.0)]


@pytest.mark.parametrize("n, strain, tol, aspect", CELLS)
def test_kz_presum_moment_form_is_the_term_by_term_sum(n, strain, tol, aspect):
    from sdrepro.hydro import far_field

    hx, hy, delta, zc, lam, kc = _cell(n, strain, tol, aspect)
    kpar, w = far_field._wave_vectors(hx, hy, delta, kc)
    w = w / (hx * hy * zc)
    shape = (kpar.shape[0], 6, 6)
    C0, S0, C1, S1 = (np.zeros(shape) for _ in range(4))
    es.kz_presum_direct(kpar, w, zc, lam, kc, C0, S0)
    es.kz_presum(kpar, w, zc, lam, kc, C1, S1)
    scale = max(np.abs(C0).max(), np.abs(S0).max())
    assert np.abs(C1 - C0).max() <= 1e-13 * scale
    assert np.abs(S1 - S0).max() <= 1e-13 * scale
    assert np.abs(C0[0]).max() > 0.0  # the k_par = 0 column (k_z != 0 only) is in both


@pytest.mark.parametrize("n, strain, tol, aspect", CELLS[:2])
def test_multipliers_are_cosine_within_and_sine_across_the_parity_classes(n, strain, tol, aspect):
    # reciprocal_pair_sum reads C only within the classes and S only across them
    _, _, C, S = _multipliers(n, strain, tol, aspect, es.kz_presum_direct)
    same = es.PARITY_CLASS[:, None] == es.PARITY_CLASS[None, :]
    assert np.all(C[:, ~same] == 0.0) and np.all(S[:, same] == 0.0)
    assert np.all(np.abs(C[1:, same]).max(axis=0) > 0.0)  # every within-class entry is used
    assert np.all(np.abs(S[1:, ~same]).max(axis=0) > 0.0)


@pytest.mark.parametrize("n, strain, tol, aspect", CELLS[:3])
def test_reciprocal_pair_sum_is_the_cos_sin_contraction_over_all_pairs(n, strain, tol, aspect):
    hx, kpar, C, S = _multipliers(n, strain, tol, aspect, es.kz_presum)
    pos = np.random.default_rng(n).uniform(0.0, hx, (n, 2))
    ph = pos @ kpar.T  # (n, K)
    r = ph[:, None, :] - ph[None, :, :]  # k . (x_al - x_be)
    ref = np.einsum("abq,qij->aibj", np.cos(r), C) + np.einsum("abq,qij->aibj", np.sin(r), S)
    ref = ref.reshape(6 * n, 6 * n)
    M = np.zeros((6 * n, 6 * n))
    es.reciprocal_pair_sum(pos, kpar, C, S, M)
    assert np.abs(M - ref).max() <= 1e-13 * np.abs(ref).max()


@pytest.mark.parametrize("hx, hy, delta, kc", [(10.3, 10.3, 0.0, 2.75), (10.3, 10.3, -3.1, 2.75),
                                               (7.0, 9.1, 2.2, 4.0), (20.6, 20.6, 5.0, 0.2)])
def test_wave_vectors_are_the_half_plane_of_the_sheared_reciprocal_lattice(hx, hy, delta, kc):
    from sdrepro.hydro import far_field

    kpar, w = far_field._wave_vectors(hx, hy, delta, kc)
    want = [(0.0, 0.0, 1.0)]
    for n1 in range(0, 60):
        for n2 in range(-60, 61):
            if n1 == 0 and n2 <= 0:
                continue
            kx = 2 * math.pi * n1 / hx
            ky = 2 * math.pi * (n2 / hy - n1 * delta / (hx * hy))
            if kx * kx + ky * ky <= kc * kc:
                want.append((kx, ky, 2.0))
    got = sorted(zip(kpar[:, 0], kpar[:, 1], w))
    want = sorted(want)
    assert len(got) == len(want)
    assert np.allclose(np.array(got), np.array(want), rtol=0, atol=1e-12)
