"""Table 1 of the paper and the derived dimensionless groups (paper section 2)."""
import math

import pytest

from sdrepro import parameters as p
from sdrepro.validation import judge, load_claims

CLAIMS = load_claims()


def test_table1_tau_is_a_kappa():
    # a = 0.805 um, 1/kappa = 16.9 nm (Table 1): 0.805/0.0169.
    assert p.TABLE1.tau == pytest.approx(0.805 / 0.0169, rel=1e-12)
    assert p.TABLE1.tau == pytest.approx(47.633, abs=5e-4)


def test_gdot_star_ratio_from_si_inputs():
    # 6 pi eta a^2 / (2 pi eps eps0 psi0^2) = 3 eta a^2 / (eps eps0 psi0^2), by hand.
    expected = 3 * 0.140 * (0.805e-6) ** 2 / (48.65 * 8.8541878128e-12 * 0.031**2)
    assert p.TABLE1.gdot_star_per_gdot == pytest.approx(expected, rel=1e-12)


@pytest.mark.reproduction
@pytest.mark.parametrize(
    "claim_id, value",
    [
        ("tau", p.paper_values().tau),
        ("gdot_star_per_gdot", p.TABLE1.gdot_star_per_gdot),
        ("phi_a", p.TABLE1.phi_a),
        ("R0", p.paper_values().R0),
        ("peclet_critical", p.TABLE1.peclet(10.0)),
    ],
)
def test_parameter_claims(claim_id, value):
    verdict = judge(claim_id, value, claims=CLAIMS, deviations={})
    assert verdict.verdict == "pass", verdict


def test_table1_tau_also_in_band():
    # The Table-1 value 47.633 is inside the band as well; the paper's 47.656 is used.
    assert judge("tau", p.TABLE1.tau, claims=CLAIMS, deviations={}).verdict == "pass"


def test_paper_values_consistent():
    v = p.paper_values()
    assert v.R0 == pytest.approx(math.sqrt(math.pi / 0.74), rel=1e-15)
    assert v.R0 - 2 == pytest.approx(0.06, abs=0.001)  # "a gap of about 0.06" (3.3)
    assert (v.tau1, v.gdot1_star) == (1.0e6, 1.0)


def test_cell_size_holds_n_particles_at_phi_a():
    for n in (25, 36, 81, 100):
        h = p.cell_size(n, 0.74)
        assert n * math.pi / h**2 == pytest.approx(0.74, rel=1e-14)
    assert p.cell_size(25, 0.74) == pytest.approx(10.3022, abs=1e-4)  # issue 4's N=25 cell


@pytest.mark.parametrize("phi", [0.0, -0.1, 0.95, float("nan")])
def test_bad_phi_a_named(phi):
    with pytest.raises(ValueError, match="phi_a"):
        p.lattice_spacing(phi)


def test_bad_suspension_field_named():
    with pytest.raises(ValueError, match="radius"):
        p.SuspensionParameters(radius=-1.0)
    with pytest.raises(ValueError, match="n_particles"):
        p.cell_size(0, 0.74)


def test_gdot_star_roundtrip():
    s = p.TABLE1
    assert s.gdot_from_star(s.gdot_star(12.0)) == pytest.approx(12.0, rel=1e-14)
