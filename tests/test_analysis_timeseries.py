"""Tests of sdrepro.analysis.timeseries (equilibration, time averages, segmentation).

References: series with a transient of known end; white noise and AR(1)
noise, whose standard error of the mean is known in closed form
(AR(1) with coefficient phi: var(mean) = var(x) (1 + phi) / (1 - phi) / n
asymptotically; e.g. Allen & Tildesley 1987, section 6.4, statistical
inefficiency).
"""
import math

import numpy as np
import pytest

from sdrepro.analysis.timeseries import (equilibration_time, running_average, time_average,
                                         two_state_periods, uniform_spacing)


def test_running_average_is_cumulative_mean():
    x = np.array([1.0, 3.0, 2.0, 6.0])
    np.testing.assert_allclose(running_average(x), [1.0, 2.0, 2.0, 3.0])


def test_mser_finds_end_of_step_transient():
    rng = np.random.default_rng(4)
    t = np.arange(5000) * 0.1                      # 500 strain units
    x = np.where(t < 100.0, 20.0, 4.0) + rng.normal(0, 0.5, t.size)
    eq = equilibration_time(t, x)
    assert eq.equilibrated
    assert 100.0 <= eq.t_e <= 101.0


def test_long_transient_is_flagged_by_running_average_rule():
    # eta ordered (4) for 80% of the run, then disordered (20): the running
    # average from t = 0 drifts to the end, so T_e is not reached in time.
    rng = np.random.default_rng(5)
    t = np.arange(1000) * 0.1
    x = np.where(t < 80.0, 4.0, 20.0) + rng.normal(0, 0.5, t.size)
    assert not equilibration_time(t, x, method="running_average").equilibrated


def test_running_average_rule_definition():
    rng = np.random.default_rng(6)
    t = np.arange(10000) * 0.1
    x = 4.0 + 6.0 * np.exp(-t / 5.0) + rng.normal(0, 0.2, t.size)
    eq = equilibration_time(t, x, method="running_average", rel_tol=0.02)
    r = running_average(x)
    k = eq.index
    assert eq.equilibrated and k > 0
    assert np.all(np.abs(r[k:] - r[-1]) <= 0.02 * abs(r[-1]))
    assert abs(r[k - 1] - r[-1]) > 0.02 * abs(r[-1])


def test_time_average_white_noise_error():
    rng = np.random.default_rng(7)
    n = 20000
    t = np.arange(n) * 0.1
    x = 4.0 + rng.normal(0, 1.0, n)
    ta = time_average(t, x, t_e=0.0)
    assert ta.n_samples == n
    assert abs(ta.std_error - 1.0 / math.sqrt(n)) < 0.25 / math.sqrt(n)
    assert abs(ta.mean - 4.0) < 4 * ta.std_error


def test_time_average_correlated_noise_error_matches_ar1_theory():
    rng = np.random.default_rng(8)
    n, phi = 200000, 0.9
    e = rng.normal(0, 1.0, n)
    x = np.empty(n)
    x[0] = e[0]
    for k in range(1, n):
        x[k] = phi * x[k - 1] + e[k]
    var_x = 1.0 / (1.0 - phi ** 2)
    exact = math.sqrt(var_x * (1 + phi) / (1 - phi) / n)
    ta = time_average(np.arange(n) * 0.1, x, t_e=0.0)
    assert abs(ta.std_error / exact - 1.0) < 0.25
    # the naive error ignoring correlation is ~4.4x too small
    assert ta.std_error > 3.0 * math.sqrt(var_x / n)


def test_time_average_window_and_spacing_checks():
    t = np.arange(100) * 0.5
    x = np.where(t < 10, 100.0, 1.0)
    ta = time_average(t, x, t_e=10.0, t_s=40.0)
    assert ta.mean == 1.0 and ta.n_samples == 61
    with pytest.raises(ValueError, match="equally spaced"):
        uniform_spacing(np.array([0.0, 1.0, 3.0]))
    with pytest.raises(ValueError, match="t_e, t_s"):
        time_average(t, x, t_e=60.0)


def test_two_state_periods_hysteresis_and_min_duration():
    t = np.arange(0, 100, 0.1)
    x = np.full(t.size, 4.0)
    x[(t >= 20) & (t < 20.5)] = 50.0          # a 0.5-unit spike: merged away
    x[(t >= 40) & (t < 70)] = 30.0            # a 30-unit disordered period
    x[(t >= 55) & (t < 56)] = 7.0             # dip between low and high: hysteresis keeps "high"
    periods = two_state_periods(t, x, high=8.0, low=6.0, min_duration=5.0)
    assert [p.state for p in periods] == ["low", "high", "low"]
    assert math.isclose(periods[1].t_start, 40.0, abs_tol=1e-9)
    assert math.isclose(periods[2].t_start, 70.0, abs_tol=1e-9)
    assert periods[-1].open_end and not periods[0].open_end


def test_two_state_periods_without_merging_keeps_spike():
    t = np.arange(0, 10, 1.0)
    x = np.array([0, 0, 9, 0, 0, 0, 9, 9, 9, 0], dtype=float)
    periods = two_state_periods(t, x, high=5.0, low=5.0)
    assert [p.state for p in periods] == ["low", "high", "low", "high", "low"]


def test_bad_arguments():
    with pytest.raises(ValueError, match="method"):
        equilibration_time([0, 1, 2], [1, 2, 3], method="guess")
    with pytest.raises(ValueError, match="low, high"):
        two_state_periods([0, 1], [0, 1], high=1.0, low=2.0)
    with pytest.raises(ValueError, match="t, x"):
        equilibration_time([0, 1, 2], [1, 2])
