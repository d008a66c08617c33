"""Tests of sdrepro.analysis.growth on synthetic Delta y_D(t).

Synthetic series: ``Delta y_D = A exp(sigma t)`` with multiplicative
log-normal noise, saturating at a known level (``min(A e^{sigma t}, y_sat)``),
as in figure 8 of the paper (growth from ~1e-10 to O(1), then saturation).
The least-squares standard error is checked for calibration by repetition.
"""
import math

import numpy as np
import pytest

from sdrepro.analysis.growth import (fit_exponential, growth_window, rates_increasing,
                                     relative_difference, saturation)

SIGMA, A, Y_SAT = 0.25, 1e-10, 1.0
T_BREAK = math.log(Y_SAT / A) / SIGMA          # 92.1


def series(rng, noise=0.1, t_max=150.0, dt=0.1, sigma=SIGMA):
    t = np.arange(0.0, t_max, dt)
    y = np.minimum(A * np.exp(sigma * t), Y_SAT) * np.exp(rng.normal(0, noise, t.size))
    return t, y


def test_exact_exponential_fit():
    t = np.linspace(0, 50, 101)
    f = fit_exponential(t, 3e-10 * np.exp(0.3 * t))
    assert f.rate == pytest.approx(0.3, rel=1e-12)
    assert f.log_amplitude == pytest.approx(math.log(3e-10), rel=1e-12)
    assert f.r2 == pytest.approx(1.0, abs=1e-12)
    assert f.decades == pytest.approx(0.3 * 50 / math.log(10))
    np.testing.assert_allclose(f(t), 3e-10 * np.exp(0.3 * t), rtol=1e-10)


def test_stderr_is_calibrated():
    rng = np.random.default_rng(30)
    t = np.linspace(0, 40, 80)
    z = []
    for _ in range(300):
        y = A * np.exp(SIGMA * t) * np.exp(rng.normal(0, 0.2, t.size))
        f = fit_exponential(t, y)
        z.append((f.rate - SIGMA) / f.stderr)
    z = np.array(z)
    assert 0.85 < np.std(z) < 1.15
    assert 0.6 < np.mean(np.abs(z) < 1.0) < 0.76


def test_saturation_level_and_break():
    rng = np.random.default_rng(31)
    t, y = series(rng)
    s = saturation(t, y)
    assert s.saturated
    assert abs(s.t_break - T_BREAK) < 2.0
    assert abs(math.log(s.level / Y_SAT)) < 0.1
    assert s.rate == pytest.approx(SIGMA, rel=0.02)


def test_growth_window_recovers_rate_and_respects_rule():
    rng = np.random.default_rng(32)
    t, y = series(rng)
    f = growth_window(t, y)
    assert abs(f.rate - SIGMA) < 3 * f.stderr
    assert f.r2 >= 0.95
    # the window ends at or before the saturation break, and starts near t = 0 (longest window)
    s = saturation(t, y)
    assert f.t_stop <= s.t_break + 1e-12
    assert f.t_start < 5.0 and f.t_stop > T_BREAK - 5.0
    # with y_stop the window ends before y first exceeds it
    g = growth_window(t, y, y_stop=1e-3)
    assert np.all(y[t <= g.t_stop] <= 1e-3)
    assert g.t_stop < f.t_stop


def test_growth_window_rejects_noise_without_growth():
    rng = np.random.default_rng(33)
    t = np.arange(0.0, 50.0, 0.1)
    y = np.exp(rng.normal(0, 1.0, t.size))
    with pytest.raises(ValueError, match="R\\^2"):
        growth_window(t, y, t_end=50.0)


def test_unsaturated_series_flagged():
    rng = np.random.default_rng(34)
    t = np.arange(0.0, 60.0, 0.1)
    y = A * np.exp(SIGMA * t) * np.exp(rng.normal(0, 0.1, t.size))
    assert not saturation(t, y).saturated
    f = growth_window(t, y)
    assert f.t_stop > 55.0


@pytest.mark.parametrize("rates, errs, expect", [
    ([0.1, 0.2, 0.3], [0.01] * 3, True),
    ([0.1, 0.2, 0.195, 0.4], [0.01] * 4, True),          # a tie within fit error
    ([0.1, 0.3, 0.2, 0.4], [0.01] * 4, False),           # a drop beyond fit error
    ([0.2, 0.2, 0.2], [0.01] * 3, False),                # flat: not increasing
], ids=["increasing", "tie", "drop", "flat"])
def test_rates_increasing(rates, errs, expect):
    ok, notes = rates_increasing(rates, errs)
    assert ok is expect
    assert bool(notes) is (not expect)


def test_relative_difference():
    t = np.linspace(0, 10, 50)
    a = fit_exponential(t, np.exp(0.21 * t))
    b = fit_exponential(t, np.exp(0.20 * t))
    d, err = relative_difference(a, b)
    assert d == pytest.approx(0.05, rel=1e-9)
    assert err >= 0.0


def test_bad_input():
    with pytest.raises(ValueError, match="y:"):
        fit_exponential([0, 1, 2], [1.0, 0.0, 2.0])
    with pytest.raises(ValueError, match="need >= 3"):
        fit_exponential([0, 1, 2], [1.0, 2.0, 3.0], t_start=1.5)


def test_too_short_a_series_has_no_window():
    """A run too short to give min_points samples (an empty Delta y_D series, say) is "no
    window qualifies" (ValueError), as documented, not an IndexError."""
    for n in (0, 3):
        with pytest.raises(ValueError, match="no growth window"):
            growth_window(np.arange(n, dtype=float), np.exp(np.arange(n, dtype=float)), min_points=5)
