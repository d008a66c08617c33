"""Tests of sdrepro.analysis.fourier on synthetic cross-stream trajectories.

Synthetic y(t) as in figures 9-10 of the paper: constant-amplitude
components at f = 1 (layer passing) and f = 2 (its harmonic), and components
at f = 0.2, 0.8, 1.2, 1.8 growing exponentially, sampled at 20 per strain
unit (the analysis resamples to the paper's 10 per unit).
"""
import math

import numpy as np
import pytest

from sdrepro.analysis.fourier import (amplitude_spectrum, cross_stream_trajectory, dominant_frequency,
                                      fourier_windows, growing_peaks, growth_at, match_frequencies,
                                      window_spectra)
from sdrepro.analysis.trajectory import Trajectory

GROWING = (0.2, 0.8, 1.2, 1.8)
FLAT = {1.0: 0.1, 2.0: 0.02}
GROWTH_RATE = 0.03          # per strain: the last window's amplitude is e^{0.03*40} = 3.3x the first's


def synthetic(t, rng, noise=1e-4):
    y = sum(a * np.sin(2 * np.pi * f * t + 0.3) for f, a in FLAT.items())
    for k, f in enumerate(GROWING):
        y = y + 3e-3 * np.exp(GROWTH_RATE * (t - 220.0)) * np.sin(2 * np.pi * f * t + k)
    return y + rng.normal(0, noise, t.size)


@pytest.fixture(scope="module")
def spectra():
    rng = np.random.default_rng(40)
    t = np.arange(0.0, 400.0, 0.05)
    return window_spectra(t, synthetic(t, rng), fourier_windows())


def test_paper_windows_and_relative_placement():
    assert fourier_windows() == [(220.0 + 10 * i, 270.0 + 10 * i) for i in range(5)]
    shifted = fourier_windows(onset=300.0)
    assert shifted[0] == (190.0, 240.0) and shifted[-1] == (230.0, 280.0)


def test_amplitude_calibration_on_bin():
    t = np.arange(0.0, 100.0, 0.1)
    y = 0.7 * np.cos(2 * np.pi * 1.0 * t) + 5.0          # the offset is removed
    f, a = amplitude_spectrum(t, y, 10.0, 50.0)
    assert f[1] == pytest.approx(0.02) and f[-1] == pytest.approx(5.0)   # resolution 1/50, Nyquist 5
    k = int(np.argmin(np.abs(f - 1.0)))
    assert a[k] == pytest.approx(0.7, rel=1e-9)
    assert a[0] < 1e-12


def test_dominant_frequency_is_layer_passing(spectra):
    assert dominant_frequency(spectra.f, spectra.amplitude[0], f_max=2.0) == pytest.approx(1.0, abs=0.01)
    # off-bin frequency refined by the parabola
    t = np.arange(0.0, 60.0, 0.1)
    f, a = amplitude_spectrum(t, np.sin(2 * np.pi * 1.013 * t), 0.0, 50.0)
    assert abs(dominant_frequency(f, a) - 1.013) < 0.004


def test_growing_peaks_found_and_harmonics_flat(spectra):
    peaks = growing_peaks(spectra)
    matched = match_frequencies([p.f for p in peaks], GROWING, halfwidth=0.1)
    assert all(v is not None and abs(v - f0) < 0.03 for f0, v in matched.items())
    assert len(peaks) == 4
    expected_growth = math.exp(GROWTH_RATE * 40.0)
    for p in peaks:
        assert p.growth == pytest.approx(expected_growth, rel=0.1)
        assert np.all(np.diff(p.amplitudes) > 0)
    assert growth_at(spectra, 1.0) == pytest.approx(1.0, abs=0.05)
    assert growth_at(spectra, 2.0) == pytest.approx(1.0, abs=0.05)


def test_no_growing_peaks_when_nothing_grows():
    rng = np.random.default_rng(41)
    t = np.arange(0.0, 400.0, 0.1)
    y = sum(a * np.sin(2 * np.pi * f * t) for f, a in FLAT.items()) + 0.01 * np.sin(2 * np.pi * 0.5 * t)
    sp = window_spectra(t, y + rng.normal(0, 1e-4, t.size), fourier_windows())
    assert growing_peaks(sp) == []


def test_cross_stream_trajectory_removes_mean_motion():
    n = 5
    t = np.arange(0.0, 10.0, 0.1)
    drift = 0.05 * t                                       # the whole configuration drifts in y
    osc = 0.2 * np.sin(2 * np.pi * t)
    y = 2.0 + np.arange(n)[None, :] * 1.5 + drift[:, None]
    y[:, 2] += osc
    x = np.broadcast_to(np.arange(n) * 2.0 + 0.5, y.shape)
    tr = Trajectory.from_arrays(t, np.stack([x, y], axis=-1), (10.0, 10.0))
    _, yy = cross_stream_trajectory(tr, 2)
    np.testing.assert_allclose(yy - yy[0], osc * (1 - 1 / n) - (osc[0] * (1 - 1 / n)), atol=1e-12)


def test_window_not_covered():
    with pytest.raises(ValueError, match="not covered"):
        amplitude_spectrum(np.arange(0.0, 100.0, 0.1), np.zeros(1000), 80.0, 50.0)
    with pytest.raises(ValueError, match="same width"):
        window_spectra(np.arange(0.0, 100.0, 0.1), np.zeros(1000), [(0, 10), (0, 20)])


def test_small_growing_peaks_beside_large_layer_passing_peak():
    # growing components reach only ~3% of the f = 1 amplitude in the last
    # window, above a white-noise background
    rng = np.random.default_rng(42)
    t = np.arange(0.0, 400.0, 0.1)
    y = 1.0 * np.sin(2 * np.pi * t) + 0.2 * np.sin(4 * np.pi * t)
    for k, f in enumerate(GROWING):
        y = y + 0.045 * np.exp(0.03 * (t - 300.0)) * np.sin(2 * np.pi * f * t + k)
    y = y + rng.normal(0, 2e-3, t.size)
    sp = window_spectra(t, y, fourier_windows())
    peaks = growing_peaks(sp)
    matched = match_frequencies([p.f for p in peaks], GROWING, halfwidth=0.1)
    assert all(v is not None for v in matched.values()), [p.f for p in peaks]
    assert len(peaks) == 4
