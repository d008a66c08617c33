"""Fourier analysis of a particle's cross-stream trajectory (figures 9, 10; claims F1-F3).

Paper section 3.2, eq. (9): spectra of y(t) of one particle not in a doublet,
"variations due to the average motion of the configuration ... removed", over
the windows ``220 + 10 i <= t < 270 + 10 i``, i = 0..4, "sampled at a rate of
ten points per time unit", with a Hann window; frequencies in cycles per
strain unit. f = 1 is the layer-passing frequency (dominant for t < ~275);
amplitudes at f = 1 and 2 "show little temporal growth", while maxima at
f = 0.2, 0.8, 1.2 and 1.8 grow.

Rules stated here:

* Mean motion removed: ``y_i(t) - (1/N) sum_j y_j(t)`` on unwrapped paths.
* Spectrum of one window: linear interpolation onto ``t_k = t_a + k / rate``
  (k = 0 .. width*rate - 1), window mean subtracted, Hann window
  ``w_k = 0.5 (1 - cos(2 pi k / M))`` (periodic form), amplitude
  ``2 |X(f)| / sum(w)`` (a sinusoid of amplitude A on a bin reads A).
* Dominant frequency (F1): the largest amplitude at f > 0, refined by a
  parabola through the log-amplitudes of the peak bin and its neighbours.
* Growing peaks (F2): local maxima of the last window's spectrum in
  ``0 < f <= f_max`` that stand out, i.e. whose amplitude is at least
  ``background_factor`` (5) times the median amplitude of that spectrum in
  ``0 < f <= f_max`` and at least ``min_relative_amplitude`` (1 %) of its
  largest value, and whose amplitude ratio last/first window at that
  frequency is at least ``min_growth`` (2). The background test keeps random
  fluctuations of a small background out; the growth test removes the
  Hann side lobes of the large f = 1 peak, which do not grow.
* Flat harmonics (F3): the growth ratios at f = 1 and f = 2 (largest amplitude
  within one bin of each) are below the smallest growth ratio of the matched
  growing peaks.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sdrepro.analysis.trajectory import Trajectory

__all__ = [
    "PAPER_WINDOW_START",
    "PAPER_ONSET_12",
    "cross_stream_trajectory",
    "fourier_windows",
    "amplitude_spectrum",
    "Spectra",
    "window_spectra",
    "dominant_frequency",
    "GrowingPeak",
    "growing_peaks",
    "match_frequencies",
    "growth_at",
]

#: First window start of eq. (9) [strain].
PAPER_WINDOW_START = 220.0
#: The paper's onset time at 12 s^-1 (section 3.2, figure 6a) [strain], used to
#: place the windows relative to our own onset.
PAPER_ONSET_12 = 330.0


def cross_stream_trajectory(traj: Trajectory, particle: int) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y_p(t) - mean_j y_j(t))`` on unwrapped paths [strain], [a]."""
    if not 0 <= particle < traj.n_particles:
        raise ValueError(f"particle: index must lie in [0, {traj.n_particles}), got {particle}")
    y = traj.unwrapped()[:, :, 1]
    return traj.t.copy(), y[:, particle] - y.mean(axis=1)


def fourier_windows(start: float = PAPER_WINDOW_START, width: float = 50.0, step: float = 10.0,
                    count: int = 5, onset: float | None = None,
                    paper_onset: float = PAPER_ONSET_12) -> list[tuple[float, float]]:
    """The windows of eq. (9), ``[start + step i, start + width + step i)``.

    With ``onset`` given, every window is shifted by ``onset - paper_onset``
    (same placement relative to the onset as in the paper).
    """
    shift = 0.0 if onset is None else onset - paper_onset
    return [(start + shift + step * i, start + shift + width + step * i) for i in range(count)]


def amplitude_spectrum(t, y, t_start: float, width: float, rate: float = 10.0):
    """Hann-windowed amplitude spectrum of y over ``t_start <= t < t_start + width``.

    Args:
        t, y: samples (t increasing) [strain], [a].
        t_start, width: window [strain].
        rate: resampling rate [samples per strain] (10 in the paper).

    Returns:
        ``(f, amplitude)`` with f in cycles per strain unit.

    Raises:
        ValueError: the window is not covered by the samples.
    """
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    m = int(round(width * rate))
    if m < 4:
        raise ValueError(f"width, rate: need at least 4 samples per window, got {m}")
    tk = t_start + np.arange(m) / rate
    if tk[0] < t[0] - 1e-9 or tk[-1] > t[-1] + 1e-9:
        raise ValueError(f"t_start, width: window [{t_start}, {t_start + width}) not covered by samples "
                         f"[{t[0]}, {t[-1]}]")
    yk = np.interp(tk, t, y)
    yk = yk - yk.mean()
    w = 0.5 * (1.0 - np.cos(2.0 * np.pi * np.arange(m) / m))
    amp = 2.0 * np.abs(np.fft.rfft(yk * w)) / w.sum()
    return np.fft.rfftfreq(m, d=1.0 / rate), amp


@dataclass(frozen=True)
class Spectra:
    """Spectra over a set of windows.

    Attributes:
        f: (nf,) frequencies [cycles per strain].
        amplitude: (n_windows, nf) amplitudes [a].
        windows: the (start, stop) strains.
    """

    f: np.ndarray
    amplitude: np.ndarray
    windows: list


def window_spectra(t, y, windows, rate: float = 10.0) -> Spectra:
    """:func:`amplitude_spectrum` over each window (all of one width)."""
    widths = {round(b - a, 9) for a, b in windows}
    if len(widths) != 1:
        raise ValueError("windows: all windows must have the same width")
    width = widths.pop()
    amps, f = [], None
    for a, _ in windows:
        f, amp = amplitude_spectrum(t, y, a, width, rate)
        amps.append(amp)
    return Spectra(f, np.array(amps), list(windows))


def dominant_frequency(f, amplitude, f_max: float | None = None) -> float:
    """Frequency of the largest amplitude at f > 0 (parabolic refinement)."""
    f = np.asarray(f, dtype=np.float64)
    a = np.asarray(amplitude, dtype=np.float64)
    sel = f > 0 if f_max is None else (f > 0) & (f <= f_max)
    idx = np.flatnonzero(sel)
    k = int(idx[np.argmax(a[idx])])
    if 0 < k < f.size - 1 and np.all(a[k - 1: k + 2] > 0):
        la, lb, lc = np.log(a[k - 1: k + 2])
        den = la - 2 * lb + lc
        if den < 0:
            return float(f[k] + 0.5 * (la - lc) / den * (f[1] - f[0]))
    return float(f[k])


@dataclass(frozen=True)
class GrowingPeak:
    """A spectral maximum that grows across the windows.

    Attributes:
        f: frequency [cycles per strain].
        growth: amplitude ratio last / first window.
        amplitudes: (n_windows,) amplitudes at f.
    """

    f: float
    growth: float
    amplitudes: np.ndarray


def growth_at(spectra: Spectra, f0: float) -> float:
    """Last/first amplitude ratio at the largest-amplitude bin within one bin of f0."""
    df = spectra.f[1] - spectra.f[0]
    near = np.flatnonzero(np.abs(spectra.f - f0) <= df * 1.000001)
    k = int(near[np.argmax(spectra.amplitude[-1, near])])
    first = spectra.amplitude[0, k]
    return float(spectra.amplitude[-1, k] / first) if first > 0 else math.inf


def growing_peaks(spectra: Spectra, f_max: float = 2.0, min_growth: float = 2.0,
                  min_relative_amplitude: float = 0.01, background_factor: float = 5.0) -> list[GrowingPeak]:
    """Maxima of the last window's spectrum that grow (module docstring rule)."""
    f, amp = spectra.f, spectra.amplitude
    last = amp[-1]
    idx = np.flatnonzero((f > 0) & (f <= f_max))
    floor = max(min_relative_amplitude * last[idx].max(), background_factor * float(np.median(last[idx])))
    out = []
    for k in idx:
        if k == 0 or k == f.size - 1:
            continue
        if last[k] > last[k - 1] and last[k] >= last[k + 1] and last[k] >= floor:
            g = last[k] / amp[0, k] if amp[0, k] > 0 else math.inf
            if g >= min_growth:
                out.append(GrowingPeak(float(f[k]), float(g), amp[:, k].copy()))
    return out


def match_frequencies(found, targets, halfwidth: float = 0.1) -> dict:
    """For each target frequency, the nearest found frequency within ``halfwidth`` (or None)."""
    found = np.asarray(list(found), dtype=np.float64)
    out = {}
    for f0 in targets:
        if found.size == 0:
            out[float(f0)] = None
            continue
        k = int(np.argmin(np.abs(found - f0)))
        out[float(f0)] = float(found[k]) if abs(found[k] - f0) <= halfwidth else None
    return out
