"""Tests of sdrepro.analysis.onset on synthetic eta(t) with known onset times.

The synthetic series mimic figure 6(a) of the paper: eta oscillating about 4
(period 1, the layer-passing period) while ordered, a jump to values of
order 20-100 at the onset, and at 12 s^-1 a return to ~4 about 30 units later.
"""
import math

import numpy as np
import pytest

from sdrepro.analysis.onset import OnsetCriterion, detect_onset, ends_ordered, ordered_mean_before

DT = 0.1


def eta_series(t, disordered_intervals, rng):
    """Ordered eta ~ 4 + 0.3 sin(2 pi t); inside the intervals, eta ~ 25 +- noise."""
    eta = 4.0 + 0.3 * np.sin(2 * np.pi * t) + rng.normal(0, 0.1, t.size)
    for a, b in disordered_intervals:
        sel = (t >= a) & (t < b)
        eta[sel] = 25.0 * np.exp(rng.normal(0, 0.4, np.count_nonzero(sel)))
    return eta


def test_step_onset_and_reordering_recovered():
    rng = np.random.default_rng(10)
    t = np.arange(0, 500, DT)
    eta = eta_series(t, [(330.0, 360.0)], rng)
    res = detect_onset(t, eta)
    assert abs(res.eta_ordered - 4.0) < 0.1
    assert res.onset is not None and abs(res.onset - 330.0) <= 2 * DT
    assert res.reorder is not None and abs(res.reorder - 360.0) <= 2 * DT
    assert len(res.disordered_periods) == 1
    assert abs(ordered_mean_before(t, eta, res.onset) - 4.0) < 0.05


def test_short_spike_is_not_an_onset():
    rng = np.random.default_rng(11)
    t = np.arange(0, 300, DT)
    eta = eta_series(t, [(100.0, 101.0), (200.0, 300.0)], rng)
    res = detect_onset(t, eta)
    assert abs(res.onset - 200.0) <= 2 * DT
    assert res.reorder is None


def test_early_onset_found_with_default_reference():
    # disorder after 8 strain units (as in a 100 s^-1 run from a perturbed lattice)
    rng = np.random.default_rng(14)
    t = np.arange(0, 60, DT)
    eta = eta_series(t, [(8.0, 60.0)], rng)
    res = detect_onset(t, eta)
    assert abs(res.onset - 8.0) <= 2 * DT
    assert abs(detect_onset(t, eta, eta_ordered=4.0).onset - 8.0) <= 2 * DT


def test_no_onset_in_ordered_run():
    rng = np.random.default_rng(12)
    t = np.arange(0, 200, DT)
    res = detect_onset(t, eta_series(t, [], rng))
    assert res.onset is None and res.reorder is None


def test_threshold_rule_is_relative_to_ordered_reference():
    # eta rising to 7 (< 2 x 4) is not disorder; to 9 (> 8) is.
    t = np.arange(0, 100, DT)
    eta = np.where(t < 50, 4.0, 7.0)
    assert detect_onset(t, eta).onset is None
    eta = np.where(t < 50, 4.0, 9.0)
    assert math.isclose(detect_onset(t, eta).onset, 50.0, abs_tol=1e-9)
    crit = OnsetCriterion(high_factor=1.5, low_factor=1.2)
    assert math.isclose(detect_onset(t, np.where(t < 50, 4.0, 7.0), crit).onset, 50.0, abs_tol=1e-9)


def test_ends_ordered_random_start_and_late_disorder():
    rng = np.random.default_rng(13)
    t = np.arange(0, 1500, DT)
    random_start = eta_series(t, [(0.0, 300.0)], rng)
    ok, info = ends_ordered(t, random_start, eta_ordered=4.0)
    assert ok and info["last_ordered_since"] == pytest.approx(300.0, abs=2 * DT)
    late = eta_series(t, [(1480.0, 1500.0)], rng)
    ok, _ = ends_ordered(t, late, eta_ordered=4.0)
    assert not ok


def test_bad_criterion_and_reference():
    with pytest.raises(ValueError, match="low_factor"):
        OnsetCriterion(high_factor=1.2, low_factor=1.5)
    with pytest.raises(ValueError, match="eta_ordered"):
        detect_onset([0.0, 1.0], [4.0, 4.0], eta_ordered=-1.0)
    with pytest.raises(ValueError, match="final_window"):
        ends_ordered([0.0, 1.0], [4.0, 4.0], eta_ordered=4.0)
