"""Tests for sdrepro.hydro.two_body_far (R2B∞, the far-field two-body resistance).

References used here (copied, with their sources):

* docs/theory.md §5 table "R2B∞ scalars in K&K normalisation, λ = 1", which
  equals Townsend's `scalars_general_resistance.txt` minus `_d.txt`
  (Pecnut/stokesian-dynamics, MIT) to 6 digits: s′ = 2.5, 3, 4.
* Far-field limits of the resistance functions: for r → ∞ the inverse of the
  RPY pair mobility gives X^A_12 = −3/(2r) + O(r⁻³), Y^A_12 = −3/(4r) + O(r⁻³)
  (Kim & Karrila 1991, §11.3; leading terms of J&O 1984 eq. 3.15/4.13 with
  f_1 = 3/2, 3/4 at λ = 1).
"""

import numpy as np
import pytest

from sdrepro.hydro.two_body_far import (
    CHEB_ACCURACY,
    CHEB_EDGES,
    SCALAR_NAMES,
    mobility_scalars_sd,
    r2b_inf_scalars,
    r2b_inf_cheb_table,
    r2b_inf_table,
)

ORDER = ("XA", "YA", "YB", "XC", "YC", "XG", "YG", "YH", "XM", "YM", "ZM")
# docs/theory.md §5, rows "(11)" then "(12)" for each s'.
TABLE_R2B_INF = {
    2.5: (
        (1.592077, 1.156922, -0.116629, 1.004113, 1.040817, 0.573820, 0.038201, 0.001719,
         1.156468, 1.025131, 1.000420),
        (-0.921661, -0.394993, 0.288728, -0.064263, 0.042966, -0.823815, -0.065582, 0.085122,
         0.296270, -0.078148, -0.020489),
    ),
    3.0: (
        (1.346696, 1.090332, -0.055959, 1.001374, 1.015925, 0.290711, 0.014136, -0.000305,
         1.069079, 1.009425, 1.000068),
        (-0.650029, -0.296162, 0.184329, -0.037088, 0.021888, -0.500847, -0.028669, 0.047512,
         0.171742, -0.059988, -0.008231),
    ),
    4.0: (
        (1.167137, 1.043035, -0.020322, 1.000244, 1.004054, 0.106559, 0.003249, -0.000194,
         1.019139, 1.001953, 1.000004),
        (-0.425434, -0.204373, 0.098096, -0.015629, 0.008470, -0.253269, -0.008444, 0.019669,
         0.073671, -0.031300, -0.001953),
    ),
}  # fmt: skip


@pytest.mark.parametrize("s", sorted(TABLE_R2B_INF), ids=lambda s: f"s={s}")
def test_r2b_inf_matches_reference_table(s):
    got = r2b_inf_scalars(s)
    for row, suffix in zip(TABLE_R2B_INF[s], ("11", "12")):
        for letter, ref in zip(ORDER, row):
            assert got[letter + suffix] == pytest.approx(ref, abs=6e-7), letter + suffix


def test_jitted_even_sector_path_equals_3d_path():
    r = np.array([2.0, 2.001, 2.3, 3.7, 6.0, 15.0])
    full = r2b_inf_scalars(r)
    tab = r2b_inf_table(r)
    for k, name in enumerate(SCALAR_NAMES):
        np.testing.assert_allclose(tab[:, k], full[name], rtol=1e-12, atol=1e-13, err_msg=name)


def test_inlined_even_mobility_layout_equals_pair_block_lift():
    """two_body_far writes the θ = 0 mobility layout by hand; it must equal the shared lift."""
    from sdrepro.hydro.pair_blocks import SD_UNIT_FACTORS, pair_resistance_blocks
    from sdrepro.hydro.two_body_far import _even_mobility_xhat, _mobility_pair_sd

    pair = np.empty(11)
    _mobility_pair_sd(2.37, pair)
    M = np.empty((12, 12))
    _even_mobility_xhat(pair, M)
    selfm = np.array([1.0, 1.0, 0.0, 0.75, 0.75, 0.0, 0.0, 0.0, 0.9, 0.9, 0.9])
    b = pair_resistance_blocks(selfm, pair, np.array([1.0, 0.0]), SD_UNIT_FACTORS)
    np.testing.assert_allclose(M, np.block([[b[0], b[1]], [b[2], b[3]]]), rtol=0, atol=1e-15)


def test_array_and_scalar_forms_agree():
    a = r2b_inf_scalars(np.array([2.7]))
    b = r2b_inf_scalars(2.7)
    assert set(a) == set(SCALAR_NAMES) and isinstance(b["XA11"], float)
    for name in SCALAR_NAMES:
        assert a[name][0] == pytest.approx(b[name], rel=1e-15, abs=1e-300)


def test_far_limit_leading_terms():
    r = 1000.0
    got = r2b_inf_scalars(r)
    assert got["XA12"] == pytest.approx(-1.5 / r, abs=5 / r**3)
    assert got["YA12"] == pytest.approx(-0.75 / r, abs=5 / r**3)
    for name in ("XA11", "YA11", "XC11", "YC11", "XM11", "YM11", "ZM11"):
        assert got[name] == pytest.approx(1.0, abs=5 / r**2), name


def test_mobility_scalars_sign_of_rotlet():
    """docs/theory.md §4.2 sign check: F_y on β at +x spins α with Ω_z = +3F/(4r²)."""
    r = 3.0
    m = mobility_scalars_sd(r)
    # Omega_z <- F_y = y^b * eps_{z y k} d_k with d = x (receiver -> source) = -y^b
    assert -m["yb"] == pytest.approx(0.75 / r**2)


def test_inverse_is_spd_down_to_contact():
    for r in (2.0, 2.0 + 1e-10, 2.5, 4.0):
        full = r2b_inf_scalars(r)
        # the axial systems of the 22x22 are 2x2: [[X11, X12], [X12, X11]] must be SPD
        for letter in ("XA", "YA", "XC", "YC", "XM", "YM", "ZM"):
            x11, x12 = full[letter + "11"], full[letter + "12"]
            assert x11 > abs(x12), (r, letter)


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan, np.array([[2.5]])])
def test_bad_r(bad):
    with pytest.raises(ValueError, match="r must be"):
        r2b_inf_scalars(bad)


def test_chebyshev_interpolant_matches_3d_inverse():
    """The fast R2B∞ (piecewise Chebyshev) vs the independent full 3D 22 × 22 inverse.

    Dense sampling of every panel (incl. the edges and the contact region down to
    gaps of 1e-12, where R2B∞ stays finite) plus points outside the table, where the
    direct inverse is used.
    """
    inside = np.concatenate([
        np.linspace(CHEB_EDGES[0], CHEB_EDGES[-1], 1401),
        CHEB_EDGES,
        2.0 + np.geomspace(1e-12, 0.1, 25),
    ])  # fmt: skip
    outside = np.array([1.5, 16.5, 40.0])
    r = np.concatenate([inside, outside])
    full = r2b_inf_scalars(r)
    ref = np.column_stack([full[name] for name in SCALAR_NAMES])
    got = r2b_inf_cheb_table(r)
    err = np.abs(got - ref)
    assert np.max(err) <= CHEB_ACCURACY, (np.max(err), r[np.argmax(np.max(err, axis=1))])
    # relative to each scalar's own size where it is not near a zero crossing
    big = np.abs(ref) > 1e-3
    assert np.max(err[big] / np.abs(ref[big])) <= 1e-10
    # continuity at the interior panel edges (both sides within round-off)
    e = CHEB_EDGES[1:-1]
    lo, hi = r2b_inf_cheb_table(e * (1 - 1e-15)), r2b_inf_cheb_table(e)
    np.testing.assert_allclose(lo, hi, rtol=0, atol=CHEB_ACCURACY)
