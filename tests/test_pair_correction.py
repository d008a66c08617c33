"""Tests of sdrepro.hydro.pair_correction: the SD pair correction of every form.

Independent references: the two-sphere tables minus the *direct* R2B∞ (the 12 x 12
inverse of ``two_body_far.r2b_inf_table``, not the interpolant the module uses), the
isolated sphere of docs/theory.md §1.4 (diag(1, 1, 4/3, 10/9, 10/9, 10/9) in SD units)
and the shifted singular form written out from ``two_sphere.SINGULAR_COEFFICIENTS``.
"""

import numpy as np
import pytest

from sdrepro.hydro import pair_correction as pc
from sdrepro.hydro import two_sphere
from sdrepro.hydro.near_correction import XI_MIN
from sdrepro.hydro.pair_blocks import pair_resistance_blocks
from sdrepro.hydro.pair_correction import far_field_correction_into, far_field_correction_table
from sdrepro.hydro.two_body_far import CHEB_ACCURACY, SCALAR_NAMES, r2b_inf_table

ISOLATED_ONE = ("XA11", "YA11", "XC11", "YC11", "XM11", "YM11", "ZM11")


def test_isolated_constants_are_one_sphere():
    """The lift of the isolated "11" scalars is the isolated-sphere diagonal (docs/theory.md §1.4)."""
    R11, R12, _, _ = pair_resistance_blocks(pc.ISOLATED_SCALARS11, np.zeros(11), np.array([0.6, 0.8]))
    np.testing.assert_allclose(R11, np.diag(pc.ISOLATED_DIAGONAL), rtol=0, atol=1e-15)
    assert pc.ISOLATED_DIAGONAL.tolist() == [1.0, 1.0, 4.0 / 3.0, 10.0 / 9.0, 10.0 / 9.0, 10.0 / 9.0]
    assert not np.any(R12)
    names = [n for n, v in zip(SCALAR_NAMES, pc.ISOLATED_SCALARS) if v == 1.0]
    assert tuple(names) == ISOLATED_ONE and pc.ISOLATED_SCALARS.sum() == 7.0


def test_pair_correction_table_picks_each_form():
    r = np.array([1.99, 2.0 + 1e-5, 2.05, 2.7, 3.9])
    cut = 4.0
    ts = two_sphere
    # over the far field: exact and lubrication forms minus the direct R2B∞ at the floored distance
    reff = np.maximum(r, 2.0 + ts.MIN_GAP)
    for form in ("exact",):
        got, nf = pc.pair_correction_table(r, "ewald", form, cut)
        ref = ts.scalar_table(r, form) - r2b_inf_table(reff)
        assert nf == 1
        np.testing.assert_allclose(got, ref, rtol=1e-13, atol=2 * CHEB_ACCURACY)
    # over the isolated spheres: the isolated "11" values taken off, the "12" as they are
    for form in ("exact", "lubrication"):
        got, nf = pc.pair_correction_table(r, "none", form, cut)
        ref = ts.scalar_table(r, form)
        ref[:, [SCALAR_NAMES.index(n) for n in ISOLATED_ONE]] -= 1.0
        assert nf == 1
        np.testing.assert_array_equal(got, ref)
    # singular (and "lubrication" over the far field): g1 (1/xi - 1/xc) + g2 ln(xc/xi)
    xi = np.maximum(r - 2.0, ts.MIN_GAP)
    g1 = np.array([float(ts.SINGULAR_COEFFICIENTS[n][0]) for n in SCALAR_NAMES])
    g2 = np.array([float(ts.SINGULAR_COEFFICIENTS[n][1]) for n in SCALAR_NAMES])
    ref = (1 / xi - 1 / (cut - 2))[:, None] * g1 + np.log((cut - 2) / xi)[:, None] * g2
    for ff, form in (("none", "singular"), ("ewald", "singular"), ("ewald", "lubrication")):
        got, nf = pc.pair_correction_table(r, ff, form, cut)
        assert nf == 1
        np.testing.assert_allclose(got, ref, rtol=1e-14, atol=1e-14)


def test_kinematic_correction_equals_the_table_form():
    """The stepping form (fused where in range, two sums elsewhere) gives the kinematic scalars
    of ``far_field_correction_table`` to 1e-13 relative (fused: FIT_ACCURACY; two sums: equal
    operations), on both sides of the fused range and at a floored contact."""
    r = np.concatenate([[2.0, 2.0 + 1e-7, 2.0 + XI_MIN * 1.01], 2.0 + np.geomspace(1e-5, 1.99, 40),
                        [4.0, 7.5, 15.0, 17.0]])
    k = pc.KINEMATIC_SCALARS
    tables = pc.kinematic_tables()
    ref = far_field_correction_table(r, "exact")
    row, inf, inf_all = np.empty(k), np.empty(k), np.empty(22)
    for n, rv in enumerate(r):
        t11, t12 = np.zeros(11), np.zeros(11)
        pc.kinematic_correction_nb(rv, two_sphere.MIN_GAP, *tables, row, inf, inf_all, t11, t12)
        got = np.empty(k)
        got[0::2], got[1::2] = t11[: k // 2], t12[: k // 2]
        scale = np.maximum(1.0, np.abs(ref[n, :k]))
        assert np.max(np.abs(got - ref[n, :k]) / scale) < 1e-13, rv
        assert not np.any(t11[k // 2:]) and not np.any(t12[k // 2:])  # the M letters untouched


def test_kinematic_tables_are_made_once():
    assert pc.kinematic_tables() is pc.kinematic_tables()
    assert pc.kinematic_tables()[-1].shape[-1] == pc.KINEMATIC_SCALARS


def test_far_field_correction_kernel_equals_table_difference():
    r = np.array([2.0 + 1e-6, 2.004, 2.008])
    table = far_field_correction_table(r, "lubrication")
    ref = two_sphere.scalar_table(r, "lubrication") - r2b_inf_table(r)
    # R2B∞ comes from the Chebyshev interpolant there: equal to its documented accuracy
    np.testing.assert_allclose(table, ref, rtol=1e-14, atol=CHEB_ACCURACY)
    out = np.empty(22)
    for k, rv in enumerate(r):
        assert far_field_correction_into(rv, 1, out) == 0
        np.testing.assert_allclose(out, ref[k], rtol=1e-13, atol=CHEB_ACCURACY)


def test_far_field_correction_kernel_floors_overlap():
    out = np.empty(22)
    assert far_field_correction_into(1.9, 1, out) == 1
    ref = two_sphere.scalar_table(np.array([1.9]), "lubrication")[0]  # floored by two_sphere
    ref = ref - r2b_inf_table(np.array([2.0 + two_sphere.MIN_GAP]))[0]
    assert np.all(np.isfinite(out))
    np.testing.assert_allclose(out, ref, rtol=1e-12)


def test_far_field_correction_kernel_rejects_bad_form():
    with pytest.raises(ValueError, match="form_code"):
        far_field_correction_into(2.5, 3, np.empty(22))


def test_far_field_correction_decays_faster_than_functions():
    """R2B − R2B∞ falls off faster than the functions themselves (docs/theory.md §5).

    Exception: Z^M_11 − 1 ~ r⁻⁸ comes from multipoles beyond the FTS far field,
    which R2B∞ does not contain, so there the correction is the whole function;
    it must still not exceed it.
    """
    r = np.array([4.0, 8.0])
    exact = two_sphere.scalar_table(r, "exact")
    d = far_field_correction_table(r, "exact")
    for k, name in enumerate(SCALAR_NAMES):
        f = exact[:, k] - (1.0 if name in ISOLATED_ONE else 0.0)
        if name == "ZM11":
            assert np.all(np.abs(d[:, k]) <= np.abs(f)), name
            continue
        # ratio |d|/|f| shrinks by at least 2x when r doubles
        assert abs(d[1, k]) / abs(f[1]) < 0.5 * abs(d[0, k]) / abs(f[0]), name
    # and the largest correction at r = 4 is small (about 2e-3 in X^A_11, docs/theory.md §5)
    assert np.max(np.abs(d[0])) < 0.05


#: a dyadic gap floor [a] inside near_correction's fused range (XI_MIN = 1.9e-6 <= it < 2):
#: r = 2 + FLOOR is exact in binary
FLOOR = 2.0 ** -13


def test_every_form_floors_at_min_gap_as_at_2_plus_min_gap():
    """With ``min_gap`` = FLOOR every table form gives, for the pairs closer than the floor,
    its own value at r = 2 + FLOOR under the default floor (a distance that floor does not
    reach), and counts them; the far-field difference takes R2B∞ at the floored distance
    too (against the direct 12 x 12 inverse)."""
    r = np.array([1.99, 2.0, 2.0 + 1e-7, 2.0 + 0.5 * FLOOR, 2.0 + 3 * FLOOR, 2.7])
    closer = r < 2.0 + FLOOR
    at = np.array([2.0 + FLOOR])
    cut = 4.0
    for ff, form in (("ewald", "exact"), ("none", "exact"), ("none", "lubrication"),
                     ("none", "singular"), ("ewald", "lubrication")):
        got, nf = pc.pair_correction_table(r, ff, form, cut, FLOOR)
        ref, _ = pc.pair_correction_table(at, ff, form, cut)
        free, _ = pc.pair_correction_table(r[~closer], ff, form, cut)
        assert nf == int(np.count_nonzero(closer)) == 4, (ff, form)
        np.testing.assert_array_equal(got[closer], np.repeat(ref, 4, axis=0), err_msg=f"{ff} {form}")
        np.testing.assert_array_equal(got[~closer], free, err_msg=f"{ff} {form}")
    got, _ = pc.pair_correction_table(r, "ewald", "exact", cut, FLOOR)
    direct = two_sphere.scalar_table(at, "exact") - r2b_inf_table(at)
    np.testing.assert_allclose(got[closer], np.repeat(direct, 4, axis=0), rtol=1e-13,
                               atol=2 * CHEB_ACCURACY)
    out = np.empty(22)
    assert far_field_correction_into(2.0 + 1e-7, 0, out, FLOOR) == 1
    np.testing.assert_array_equal(out, got[0])


def test_kinematic_correction_floors_before_the_fused_table():
    """A floor inside the fused table's range (FLOOR > XI_MIN): a pair closer than the floor
    but still in that range (gap 1e-5, 1e-4) is evaluated at the floor like the table form,
    not at its own gap, and is reported floored (returns 1); beyond the floor it returns 0."""
    assert XI_MIN < 1e-5 < 1e-4 < FLOOR
    k = pc.KINEMATIC_SCALARS
    tables = pc.kinematic_tables()
    row, inf, inf_all = np.empty(k), np.empty(k), np.empty(22)
    r = np.array([1.95, 2.0, 2.0 + 1e-5, 2.0 + 1e-4, 2.0 + 2 * FLOOR, 2.3])
    ref = far_field_correction_table(r, "exact", min_gap=FLOOR)
    for n, rv in enumerate(r):
        t11, t12 = np.zeros(11), np.zeros(11)
        floored = pc.kinematic_correction_nb(rv, FLOOR, *tables, row, inf, inf_all, t11, t12)
        assert floored == int(rv < 2.0 + FLOOR), rv
        got = np.empty(k)
        got[0::2], got[1::2] = t11[: k // 2], t12[: k // 2]
        scale = np.maximum(1.0, np.abs(ref[n, :k]))
        assert np.max(np.abs(got - ref[n, :k]) / scale) < 1e-13, rv


def test_fused_call_is_the_kinematic_correction_where_in_range():
    """``kinematic_correction_fused_nb`` (the pair loops' cheap call) gives bitwise
    ``kinematic_correction_nb``'s scalars and floored flag where the floored gap is in the
    fused table's range, and -1 with nothing written outside it (below XI_MIN, at 2 a and
    beyond), for the default floor and one inside the range; ``kinematic_correction_fused_pair_nb``
    gives bitwise the same for two pairs at once."""
    k = pc.KINEMATIC_SCALARS
    tables = pc.kinematic_tables()
    g, fused = tables[0], tables[6]
    row, inf, inf_all = np.empty(k), np.empty(k), np.empty(22)
    r = np.concatenate([[1.9, 2.0, 2.0 + 1e-9, 2.0 + 0.5 * XI_MIN, 2.0 + XI_MIN, 2.0 + 1e-5, 2.0 + FLOOR, 4.0, 4.5],
                        np.random.default_rng(2).uniform(2.0, 4.2, 40)])
    for floor in (two_sphere.MIN_GAP, FLOOR):
        hits = 0
        for rv in r:
            t11, t12 = np.full(11, np.nan), np.full(11, np.nan)
            f = pc.kinematic_correction_fused_nb(rv, floor, g, fused, row, t11, t12)
            xi = max(rv - 2.0, floor)
            if not (XI_MIN <= xi < 2.0):
                assert f == -1 and np.all(np.isnan(t11)) and np.all(np.isnan(t12)), rv
                continue
            hits += 1
            e11, e12 = np.full(11, np.nan), np.full(11, np.nan)
            assert f == pc.kinematic_correction_nb(rv, floor, *tables, row, inf, inf_all, e11, e12) == int(
                rv - 2.0 < floor), rv
            assert np.array_equal(t11, e11, equal_nan=True) and np.array_equal(t12, e12, equal_nan=True), rv
        assert hits >= 40
        # two pairs at once (the pair loop's interleaved Horner): bitwise one at a time, or -1 and
        # nothing written when either gap is out of range
        for ra, rb in zip(r, np.roll(r, 3)):
            one = []
            for rv in (ra, rb):
                t11, t12 = np.full(11, np.nan), np.full(11, np.nan)
                one.append((pc.kinematic_correction_fused_nb(rv, floor, g, fused, row, t11, t12), t11, t12))
            out = [np.full(11, np.nan) for _ in range(4)]
            fa, fb = pc.kinematic_correction_fused_pair_nb(ra, rb, floor, g, fused, row, np.empty(k), *out)
            if one[0][0] < 0 or one[1][0] < 0:
                assert (fa, fb) == (-1, -1) and all(np.all(np.isnan(o)) for o in out), (ra, rb)
                continue
            assert (fa, fb) == (one[0][0], one[1][0])
            for got, want in zip(out, (one[0][1], one[0][2], one[1][1], one[1][2])):
                assert np.array_equal(got, want, equal_nan=True), (ra, rb)


@pytest.mark.parametrize("bad", [0.0, 1e-13, np.nan, "1e-9"])
def test_bad_gap_floor_is_refused(bad):
    with pytest.raises(ValueError, match=r"^min_gap"):
        pc.pair_correction_table(np.array([2.5]), "ewald", "exact", 4.0, bad)
    with pytest.raises(ValueError, match=r"^min_gap"):
        pc.singular_table(np.array([2.5]), 4.0, bad)
    with pytest.raises(ValueError, match=r"^min_gap"):
        far_field_correction_into(2.5, 0, np.empty(22), bad)
