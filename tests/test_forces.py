"""Tests of sdrepro.forces: eq. (6) of Dratler, Schowalter & Hoffman (1997) and its eq. (7) virial."""
import math

import numpy as np
import pytest

from sdrepro.box import LeesEdwardsBox
from sdrepro.forces import (
    PairForceParams,
    force_magnitude,
    force_range,
    interparticle_forces,
    pair_forces,
)

TAU = 47.656  # paper section 2
GSTAR = 0.6575 * 10.0  # paper section 2, gdot* = 0.6575 gdot at 10 s^-1
PAPER = PairForceParams(tau=TAU, gdot_star=GSTAR, tau1=1e6, gdot1_star=1.0)


def eq6_reference(h, tau, gs, tau1, g1):
    """Eq. (6) magnitude written literally: e^{-tau h}/(1+e^{-tau h}) (valid for h > -700/tau)."""
    def term(t, g):
        if t == 0 or math.isinf(g):
            return 0.0
        return t / g * math.exp(-t * h) / (1 + math.exp(-t * h))
    return term(tau, gs) + term(tau1, g1)


def _mag(h, p=PAPER):
    a0, a1 = p.amplitudes
    return force_magnitude(h, p.tau, a0, force_range(p.tau) if a0 else 0.0, p.tau1, a1,
                           force_range(p.tau1) if a1 else 0.0)


@pytest.mark.parametrize("h", [1e-9, 1e-6, 1e-5, 2e-5, 0.01, 0.05, 0.2, 0.5])
def test_analytic_value(h):
    assert _mag(h) == pytest.approx(eq6_reference(h, TAU, GSTAR, 1e6, 1.0), rel=1e-12)


def test_contact_value_and_half_amplitude():
    # at h = 0 each logistic factor is exactly 1/2
    assert _mag(0.0) == pytest.approx(0.5 * (TAU / GSTAR + 1e6), rel=1e-14)


@pytest.mark.parametrize("h", [-0.1, -1.0, 1e-9, -1e-9])
def test_overflow_safe(h):
    with np.errstate(all="raise"):
        f = _mag(h)
    assert math.isfinite(f)
    # in overlap both factors tend to 1: at most the sum of amplitudes
    assert 0 < f <= TAU / GSTAR + 1e6
    if h <= -0.1:
        assert f == pytest.approx(TAU / GSTAR * (1 / (1 + math.exp(TAU * h))) + 1e6, rel=1e-14)


def test_hard_sphere_limit_switches_electrostatics_off():
    p = PairForceParams(tau=TAU, gdot_star=math.inf, tau1=1e6, gdot1_star=1.0)
    assert p.amplitudes[0] == 0.0
    assert _mag(0.01, p) == 0.0  # overlap term has decayed (h >> 3.7e-5), electrostatics off
    assert _mag(1e-6, p) == pytest.approx(1e6 * math.exp(-1.0) / (1 + math.exp(-1.0)), rel=1e-13)
    assert not PairForceParams().active


def test_cutoff_is_where_force_is_negligible():
    # beyond the documented cutoff the force is below 1e-16 of its contact value
    h0 = force_range(TAU)
    assert h0 == pytest.approx(math.log(2e16) / TAU)
    assert PAPER.cutoff() == pytest.approx(2 + h0)
    p = PairForceParams(tau=TAU, gdot_star=GSTAR)
    just_inside = eq6_reference(h0 * 0.999, TAU, GSTAR, 0, 1)
    assert just_inside / (TAU / GSTAR / 2) == pytest.approx(1e-16, rel=0.05)
    assert _mag(h0 * 1.0001, p) == 0.0


def _random_pairs(n, rng):
    i, j = np.triu_indices(n, 1)
    dr = rng.uniform(-1, 1, (len(i), 2))
    dr *= (2 + rng.uniform(-0.05, 0.3, len(i)))[:, None] / np.linalg.norm(dr, axis=1)[:, None]
    return i, j, dr


def test_newton_third_law_and_zero_sum():
    rng = np.random.default_rng(3)
    n = 12
    i, j, dr = _random_pairs(n, rng)
    res = pair_forces(n, i, j, dr, PAPER)
    np.testing.assert_allclose(res.forces.sum(axis=0), 0.0, atol=1e-9 * np.abs(res.forces).max())
    # single pair: equal and opposite, directed from j to i (repulsive)
    one = pair_forces(2, np.array([0]), np.array([1]), np.array([[2.01, 0.0]]), PAPER)
    np.testing.assert_allclose(one.forces[0], -one.forces[1])
    assert one.forces[0, 0] < 0 < one.forces[1, 0]
    assert one.forces[0, 0] == pytest.approx(-eq6_reference(0.01, TAU, GSTAR, 1e6, 1.0), rel=1e-12)


def test_virial_sign_and_value():
    """docs/theory.md section 5: repulsion along the compressional axis (1,-1) increases eta."""
    d = np.array([[1.0, -1.0]]) / math.sqrt(2) * 2.05
    res = pair_forces(2, np.array([0]), np.array([1]), d, PAPER)
    assert res.virial > 0
    f = eq6_reference(0.05, TAU, GSTAR, 1e6, 1.0)
    # F^{01}_x (y_1 - y_0): force on 0 is along x_0 - x_1 = -d
    assert res.virial == pytest.approx((-f * d[0, 0] / 2.05) * d[0, 1], rel=1e-12)
    # extensional axis (1,1): negative
    d2 = np.array([[1.0, 1.0]]) / math.sqrt(2) * 2.05
    assert pair_forces(2, np.array([0]), np.array([1]), d2, PAPER).virial < 0
    # pair order does not matter (each pair counted once)
    rev = pair_forces(2, np.array([1]), np.array([0]), -d, PAPER)
    assert rev.virial == pytest.approx(res.virial, rel=1e-15)


def test_bad_params():
    with pytest.raises(ValueError, match="tau"):
        PairForceParams(tau=-1.0)
    with pytest.raises(ValueError, match="gdot_star"):
        PairForceParams(tau=1.0, gdot_star=0.0)


def test_interparticle_forces_lees_edwards_minimum_image():
    """Against a brute-force minimum image over 3x3 (sheared) images written here."""
    h = 10.0
    box = LeesEdwardsBox(h, h)
    strain = 0.37
    delta = (strain * h + h / 2) % h - h / 2
    # particle 1 near the top, particle 0 near the bottom: they touch through the sheared image
    pos = np.array([[1.0, 0.2], [1.0 + delta + 0.5, h - 1.75], [5.0, 5.0]])
    res = interparticle_forces(pos, box, strain, PAPER)
    # brute force
    ref = np.zeros((3, 2))
    for a in range(3):
        for b in range(3):
            if a == b:
                continue
            best = None
            for ny in (-1, 0, 1):
                for nx in (-2, -1, 0, 1, 2):
                    img = pos[b] + np.array([nx * h + ny * delta, ny * h])
                    rs = pos[a] - img
                    if best is None or np.linalg.norm(rs) < np.linalg.norm(best):
                        best = rs
            r = np.linalg.norm(best)
            ref[a] += eq6_reference(r - 2, TAU, GSTAR, 1e6, 1.0) * best / r
    # particle 2 is beyond the documented cutoff: its ~1e-26 brute-force force is dropped
    np.testing.assert_allclose(res.forces, ref, rtol=1e-12, atol=1e-20)
    assert np.abs(res.forces[0]).max() > 1.0  # the image pair really interacts
