"""Tests of sdrepro.hydro.near_correction (the fused R2B − R2B∞ table of the engine).

References:

* an independent published pair: Wilson's Lamb's-method two-sphere resistance
  (H. Wilson 2013, J. Comput. Phys. 245, 302, via Townsend's
  scalars_general_resistance.txt, Pecnut/stokesian-dynamics, MIT) minus the
  R2B∞ table of docs/theory.md §5 (equal to Townsend's general minus _d files),
  both K&K normalisation, λ = 1, printed to ~6 digits; rows copied from
  tests/test_two_sphere.py and tests/test_two_body_far.py;
* the functions the table is fitted to, each validated elsewhere against exact
  series: the exact two-sphere tables (``two_sphere.scalar_table``) minus the
  *direct* R2B∞ (the 12 × 12 inverse, ``two_body_far.r2b_inf_table``).
"""

import math

import numpy as np
import pytest

from sdrepro.hydro import near_correction as nc
from sdrepro.hydro.two_body_far import r2b_inf_cheb_table, r2b_inf_table
from sdrepro.hydro.two_sphere import SCALAR_NAMES, scalar_table

# Wilson 2013 (11 and 12 rows), the first 8 letters XA YA YB XC YC XG YG YH.
_WILSON = {
    2.5: ("1.72267 1.16486 -0.124149 1.00702 1.05274 0.784088 0.0457145 -0.00325291",
          "-1.04975 -0.401079 0.297031 -0.0648468 0.0417154 -1.02308 -0.067786 0.0901033"),
    3.0: ("1.36848 1.09210 -0.0567465 1.00196 1.01799 0.325938 0.0162044 -0.00156236",
          "-0.670175 -0.297176 0.185388 -0.0371454 0.0216647 -0.530278 -0.0289983 0.0481558"),
}
# docs/theory.md §5 R2B∞ (11 and 12 rows), same letters.
_R2B_INF = {
    2.5: ((1.592077, 1.156922, -0.116629, 1.004113, 1.040817, 0.573820, 0.038201, 0.001719),
          (-0.921661, -0.394993, 0.288728, -0.064263, 0.042966, -0.823815, -0.065582, 0.085122)),
    3.0: ((1.346696, 1.090332, -0.055959, 1.001374, 1.015925, 0.290711, 0.014136, -0.000305),
          (-0.650029, -0.296162, 0.184329, -0.037088, 0.021888, -0.500847, -0.028669, 0.047512)),
}  # fmt: skip


def _reference(r):
    """Exact tables minus the direct R2B∞, the 16 kinematic scalars."""
    return scalar_table(r, "exact")[:, :nc.N_SCALARS] - r2b_inf_table(r)[:, :nc.N_SCALARS]


@pytest.mark.parametrize("s", sorted(_WILSON))
def test_matches_wilson_minus_published_r2b_inf(s):
    got = nc.near_correction_table(np.array([s]))[0]
    for k, name in enumerate(SCALAR_NAMES[:nc.N_SCALARS]):
        letter, block = name[:2], name[2:]
        col = ("XA", "YA", "YB", "XC", "YC", "XG", "YG", "YH").index(letter)
        row = 0 if block == "11" else 1
        text = _WILSON[s][row].split()[col]
        ref = float(text) - _R2B_INF[s][row][col]
        # both tables printed to 6 significant digits: half a unit in the last place of each
        last = 10.0 ** (math.floor(math.log10(abs(float(text)))) - 5)
        assert got[k] == pytest.approx(ref, abs=0.5 * last + 0.5e-6 + 1e-7), name


def test_fit_accuracy_over_the_whole_range():
    """|fused − (exact − direct R2B∞)| <= FIT_ACCURACY * max(1, |value|) on random gaps of
    every dyadic level and at the panel and sub-panel edges."""
    rng = np.random.default_rng(7)
    xi = np.exp(rng.uniform(math.log(nc.XI_MIN), math.log(nc.XI_MAX), 20000))
    edges = [2.0 ** (-p) * (1 + s / nc.SUBPANELS) for p in range(nc.LEVELS) for s in range(nc.SUBPANELS)]
    xi = np.concatenate([xi, edges, np.nextafter(edges, 0.0), [nc.XI_MIN, np.nextafter(nc.XI_MAX, 0.0)]])
    r = 2.0 + xi
    xi = r - 2.0  # the gaps the engine sees (r - 2 is exact)
    xi = xi[(xi >= nc.XI_MIN) & (xi < nc.XI_MAX)]
    r = 2.0 + xi
    got = nc.near_correction_table(r)
    ref = _reference(r)
    rel = np.abs(got - ref) / np.maximum(1.0, np.abs(ref))
    assert rel.max() <= nc.FIT_ACCURACY
    # the two-sum path it replaces in the engine is within the R2B∞ interpolant's 1e-12
    two_sum = scalar_table(r, "exact")[:, :nc.N_SCALARS] - r2b_inf_cheb_table(r)[:, :nc.N_SCALARS]
    assert np.max(np.abs(got - two_sum) / np.maximum(1.0, np.abs(ref))) < 2e-12
    # and the singular part is there: the near-contact values grow like 1/xi
    assert np.max(np.abs(got[:, 0])) > 1e4


def test_powers_and_chebyshev_forms_agree():
    """The Horner (power) form evaluated by the kernel is the fitted Chebyshev series."""
    t = np.linspace(-1.0, 1.0, 41)
    for q in range(0, nc.COEFFS.shape[0], 7):
        for c in range(nc.N_SCALARS):
            cheb = np.polynomial.chebyshev.chebval(t, nc.COEFFS[q, :, c])
            powers = np.polyval(nc.POWERS[q, :, c], t)
            np.testing.assert_allclose(powers, cheb, rtol=0, atol=1e-15 * max(1.0, np.max(np.abs(cheb))))


def test_out_of_range_gaps_are_refused():
    out = np.full(nc.N_SCALARS, 7.0)
    for xi in (nc.XI_MAX, 2.5, np.nextafter(nc.XI_MIN, 0.0), 1e-9, 0.0, -1e-3, math.nan, math.inf):
        assert not nc.near_correction_into(xi, nc.POWERS, nc.SINGULAR, out)
        assert np.all(out == 7.0)  # untouched
    assert nc.near_correction_into(1.0, nc.POWERS, nc.SINGULAR, out)
    with pytest.raises(ValueError, match="outside the fused table"):
        nc.near_correction_table(np.array([2.5, 4.5]))


def test_importing_the_engine_fits_nothing():
    """Issue 16 item 3: the fused table is fitted on first use, not at import, and the lazy
    fit gives the same coefficients as a fresh one (the legacy COEFFS/POWERS names too)."""
    import subprocess
    import sys

    code = ("import sdrepro.engine, sdrepro.hydro.resistance; from sdrepro.hydro import near_correction as nc; "
            "print(nc.fitted())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
    np.testing.assert_array_equal(nc.COEFFS, nc._fit())
    assert nc.POWERS is nc.powers() and nc.fitted()

