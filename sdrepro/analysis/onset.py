"""Onset of disorder, return to order, and "ends ordered", from eta(t).

Paper section 3.2 (figure 6): while the layers are ordered, eta "oscillates
about a mean value of approximately 4"; when disordered it "can attain values
in excess of 100". The onset time is read from eta by this stated rule:

1. The ordered reference ``eta_0`` is the median of eta over the first
   ``reference_duration`` (5) strain units of the run (the run starts
   ordered, from a 10 s^-1 configuration; five layer-passing periods of the
   ordered eta oscillation), unless given. Prefer passing the time-averaged
   eta of the ordered run the start was taken from: a run that disorders
   within the reference window otherwise gets a disordered reference.
2. Disordered periods are found by :func:`sdrepro.analysis.timeseries.two_state_periods`
   on eta with hysteresis: enter "disordered" when ``eta > high_factor * eta_0``
   (default 2, i.e. ~8 for eta_0 ~ 4: well above the ordered oscillation),
   return to "ordered" when ``eta < low_factor * eta_0`` (default 1.5, ~6,
   "returning to a value near 4"), periods shorter than ``min_duration``
   (default 5 strain units, about five layer-passing periods) merged away.
3. The onset time is the start of the first disordered period; a return to
   order (claim O6) is an ordered period that follows a disordered one.
4. "Ends ordered" (claim O7): the last period is ordered and lasts at least
   ``final_window`` strain units, and the mean eta over the last
   ``final_window`` units is below ``low_factor * eta_ordered``.

Inputs are strains [-] (time = strain) and the relative viscosity [-].
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sdrepro.analysis.timeseries import Period, two_state_periods

__all__ = [
    "OnsetCriterion",
    "OnsetResult",
    "detect_onset",
    "ends_ordered",
    "ordered_mean_before",
]


@dataclass(frozen=True)
class OnsetCriterion:
    """Parameters of the onset rule (module docstring).

    Attributes:
        high_factor: enter-disorder threshold as a multiple of eta_0.
        low_factor: return-to-order threshold as a multiple of eta_0.
        min_duration: shortest period kept [strain].
        reference_duration: length of the initial window giving eta_0 [strain].
    """

    high_factor: float = 2.0
    low_factor: float = 1.5
    min_duration: float = 5.0
    reference_duration: float = 5.0

    def __post_init__(self):
        if not 1.0 < self.low_factor <= self.high_factor:
            raise ValueError(f"low_factor, high_factor: need 1 < low_factor <= high_factor, got "
                             f"{self.low_factor}, {self.high_factor}")
        if self.min_duration < 0 or self.reference_duration <= 0:
            raise ValueError("min_duration must be >= 0 and reference_duration > 0 [strain]")


@dataclass(frozen=True)
class OnsetResult:
    """Result of :func:`detect_onset`.

    Attributes:
        eta_ordered: the ordered reference eta_0.
        high, low: thresholds used.
        onset: start of the first disordered period [strain], or None.
        reorder: start of the first ordered period after a disordered one, or None.
        periods: the full segmentation (states "ordered"/"disordered").
    """

    eta_ordered: float
    high: float
    low: float
    onset: float | None
    reorder: float | None
    periods: tuple

    @property
    def disordered_periods(self) -> list[tuple[float, float]]:
        """(start, end) of every disordered period [strain]."""
        return [(p[1], p[2]) for p in self.periods if p[0] == "disordered"]

    @property
    def ordered_periods(self) -> list[tuple[float, float]]:
        """(start, end) of every ordered period [strain]."""
        return [(p[1], p[2]) for p in self.periods if p[0] == "ordered"]


def _rename(p: Period) -> tuple[str, float, float]:
    return ("disordered" if p.state == "high" else "ordered", p.t_start, p.t_end)


def detect_onset(t, eta, criterion: OnsetCriterion = OnsetCriterion(),
                 eta_ordered: float | None = None) -> OnsetResult:
    """Onset of disorder from instantaneous eta(t) (module docstring rule).

    Args:
        t: (n,) strains, increasing.
        eta: (n,) instantaneous relative viscosity.
        criterion: thresholds and durations.
        eta_ordered: ordered reference eta_0; default: median of eta over
            ``t <= t[0] + criterion.reference_duration``.

    Returns:
        :class:`OnsetResult`.
    """
    t = np.asarray(t, dtype=np.float64)
    eta = np.asarray(eta, dtype=np.float64)
    if eta_ordered is None:
        ref = eta[t <= t[0] + criterion.reference_duration]
        eta_ordered = float(np.median(ref))
    if not (math.isfinite(eta_ordered) and eta_ordered > 0):
        raise ValueError(f"eta_ordered: must be a positive number, got {eta_ordered}")
    high = criterion.high_factor * eta_ordered
    low = criterion.low_factor * eta_ordered
    periods = two_state_periods(t, eta, high, low, criterion.min_duration, start_state="low")
    named = tuple(_rename(p) for p in periods)
    onset = next((p[1] for p in named if p[0] == "disordered"), None)
    reorder = None
    if onset is not None:
        reorder = next((p[1] for p in named if p[0] == "ordered" and p[1] > onset), None)
    return OnsetResult(eta_ordered, high, low, onset, reorder, named)


def ordered_mean_before(t, eta, onset: float | None, skip: float = 0.0, margin: float = 10.0) -> float:
    """Mean eta over the ordered stretch ``t[0] + skip <= t < onset - margin``.

    With no onset (None) the whole run after ``skip`` is used (claim O1).

    Raises:
        ValueError: no samples in that stretch.
    """
    t = np.asarray(t, dtype=np.float64)
    eta = np.asarray(eta, dtype=np.float64)
    stop = math.inf if onset is None else onset - margin
    sel = (t >= t[0] + skip) & (t < stop)
    if not np.any(sel):
        raise ValueError(f"onset, margin: no samples before onset - margin = {stop}")
    return float(np.mean(eta[sel]))


def ends_ordered(t, eta, eta_ordered: float, final_window: float = 50.0,
                 criterion: OnsetCriterion = OnsetCriterion()) -> tuple[bool, dict]:
    """Whether a run ends ordered (claim O7), by the module docstring's rule.

    Args:
        t: (n,) strains.
        eta: (n,) instantaneous eta.
        eta_ordered: the ordered eta of this state (e.g. from an ordered run at
            the same rate; a random start has no ordered beginning to use).
        final_window: length of the final stretch examined [strain].
        criterion: thresholds (as in :func:`detect_onset`).

    Returns:
        ``(ends_ordered, details)`` with the final mean, thresholds and the
        start of the last ordered period.
    """
    t = np.asarray(t, dtype=np.float64)
    eta = np.asarray(eta, dtype=np.float64)
    if t[-1] - t[0] < final_window:
        raise ValueError(f"final_window: run of {t[-1] - t[0]} strain units is shorter than {final_window}")
    res = detect_onset(t, eta, criterion, eta_ordered=eta_ordered)
    start = "high" if eta[0] > res.high else "low"
    periods = two_state_periods(t, eta, res.high, res.low, criterion.min_duration, start_state=start)
    last = periods[-1]
    final_mean = float(np.mean(eta[t >= t[-1] - final_window]))
    ok = last.state == "low" and last.duration >= final_window and final_mean < res.low
    return ok, {"final_mean_eta": final_mean, "low": res.low, "high": res.high,
                "last_ordered_since": last.t_start if last.state == "low" else None}
