"""The engine's hot assembly path equals the public resistance builder.

``sdrepro.engine._assemble_ewald_exact`` (far field + exact two-sphere pairs,
R2B∞ from the Chebyshev interpolant, no argument checks) must give the matrix of
``sdrepro.hydro.resistance.build_resistance(far_field="ewald",
lubrication="exact")`` built with the *direct* R2B∞ (the 12 × 12 inverse), up to
the interpolant's documented accuracy.
"""

import numpy as np

from sdrepro.box import LeesEdwardsBox
from sdrepro.engine import _assemble_ewald_exact
from sdrepro.hydro import resistance as res_mod
from sdrepro.hydro.two_body_far import CHEB_ACCURACY, r2b_inf_table


def test_fast_assembly_equals_build_resistance_with_direct_r2b_inf(monkeypatch):
    rng = np.random.default_rng(3)
    box = LeesEdwardsBox(12.0, 12.0)
    # a jittered 5 x 5 lattice: gaps from ~0.05 a to beyond the cutoff, one pair at contact
    g = (np.arange(5) + 0.5) * 12.0 / 5
    x = np.column_stack([np.tile(g, 5), np.repeat(g, 5)]) + rng.uniform(-0.15, 0.15, (25, 2))
    x[1] = x[0] + np.array([2.0, 0.0])  # exact contact: floored pair
    strain = 0.37
    n = len(x)
    a = rng.normal(size=(6 * n, 6 * n))
    r_inf = a @ a.T / (6 * n) + np.eye(6 * n)  # any SPD stand-in for (M∞)⁻¹
    # the reference: the public builder with the direct (inverse) R2B∞
    monkeypatch.setattr(res_mod, "r2b_inf_cheb_table", r2b_inf_table)
    ref = res_mod.build_resistance(x, box, strain, far_field="ewald", lubrication="exact",
                                   cutoff=4.0, r_inf=r_inf)
    R, (i, j, dr) = _assemble_ewald_exact(x, box, strain, r_inf, 4.0)
    assert ref.n_floored == 1 and len(i) == len(ref.i) > 40
    np.testing.assert_array_equal(i, ref.i)
    np.testing.assert_array_equal(dr, ref.dr)
    # each pair touches 4 blocks; the interpolant error enters with SD factors <= 4/3
    np.testing.assert_allclose(R, ref.matrix, rtol=0, atol=8 * CHEB_ACCURACY)
    assert np.max(np.abs(R - r_inf)) > 1.0  # the pair terms are really there
