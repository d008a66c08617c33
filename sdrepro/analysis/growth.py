"""Exponential growth of Delta y_D: fits, growth window, saturation, rate comparisons.

Paper section 3.2 (figure 8): "Delta y_D grows exponentially at small times
with a growth rate that is an increasing function of the shear rate. For
gdot = 20, 30 and 100 s^-1, exponential growth ceases when Delta y_D attains an
O(1) value". Claims D1-D4, Z5, S6.

Rules stated here:

* Saturation (:func:`saturation`, claim D3): ``ln Delta y_D`` is fitted by a
  continuous two-segment model, a rising line up to a break time ``t_s`` and a
  constant after it (``ln y = c + sigma * (min(t, t_s) - t_s)``), by least
  squares over every sample time as candidate break. The saturation level is
  ``exp(c)``, the fitted value at the break, where growth stops. If fewer
  than ``min_points`` samples lie after the best break the series has not
  saturated (``saturated = False``).
* Growth window (:func:`growth_window`): among all windows of consecutive
  samples ``[t_a, t_b]`` with at least ``min_points`` samples ending at or
  before the break ``t_s`` (or before ``Delta y_D`` first exceeds
  ``y_stop`` when that is given), the longest in strain whose log-linear fit
  has ``R^2 >= r2_min`` (0.95) and a positive slope; ties go to the higher R^2.
  The rate is the fitted slope, with its ordinary least-squares standard error.
  Series longer than ``max_points`` are evaluated on an evenly thinned grid of
  window ends (the fit itself always uses every sample in the window).
* Rates increasing (:func:`rates_increasing`, claim D2): consecutive rates
  (ordered by shear rate) may not drop by more than ``n_sigma`` combined
  standard errors ("allowing ties within fit error"), and the last must exceed
  the first by more than ``n_sigma`` combined standard errors (so a flat set
  of rates does not pass).
* Relative difference (:func:`relative_difference`, claim D4):
  ``|sigma_a - sigma_b| / |sigma_b|`` with ``b`` the reference fit, and its
  propagated standard error.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "ExponentialFit",
    "fit_exponential",
    "Saturation",
    "saturation",
    "growth_window",
    "rates_increasing",
    "relative_difference",
]


def _positive_series(t, y):
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if t.ndim != 1 or y.shape != t.shape:
        raise ValueError(f"t, y: expected equal-length 1-D arrays, got {t.shape} and {y.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ValueError("t, y: contain nan or inf")
    if np.any(y <= 0):
        raise ValueError("y: Delta y_D must be > 0 for a log-linear fit (drop exact zeros)")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise ValueError("t: must be strictly increasing")
    return t, y


@dataclass(frozen=True)
class ExponentialFit:
    """Log-linear least-squares fit ``ln y = ln A + rate * t``.

    Attributes:
        rate: growth rate sigma [1/strain].
        stderr: its standard error.
        log_amplitude: ln A.
        r2: coefficient of determination of the log-linear fit.
        t_start, t_stop: window [strain].
        n_points: samples in the window.
    """

    rate: float
    stderr: float
    log_amplitude: float
    r2: float
    t_start: float
    t_stop: float
    n_points: int

    @property
    def decades(self) -> float:
        """Growth over the window in decades, ``rate (t_stop - t_start) / ln 10``."""
        return self.rate * (self.t_stop - self.t_start) / math.log(10.0)

    def __call__(self, t):
        """Fitted ``y(t)``."""
        return np.exp(self.log_amplitude + self.rate * np.asarray(t, dtype=np.float64))


def fit_exponential(t, y, t_start: float | None = None, t_stop: float | None = None) -> ExponentialFit:
    """Fit ``y = A exp(rate t)`` over ``t_start <= t <= t_stop`` by least squares on ln y.

    Raises:
        ValueError: fewer than 3 samples in the window, or non-positive y.
    """
    t, y = _positive_series(t, y)
    lo = -math.inf if t_start is None else t_start
    hi = math.inf if t_stop is None else t_stop
    sel = (t >= lo) & (t <= hi)
    n = int(np.count_nonzero(sel))
    if n < 3:
        raise ValueError(f"t_start, t_stop: need >= 3 samples in [{lo}, {hi}], got {n}")
    tt, ly = t[sel], np.log(y[sel])
    tm, lm = tt.mean(), ly.mean()
    sxx = float(np.sum((tt - tm) ** 2))
    slope = float(np.sum((tt - tm) * (ly - lm)) / sxx)
    icept = float(lm - slope * tm)
    resid = ly - (icept + slope * tt)
    sse = float(np.sum(resid ** 2))
    sst = float(np.sum((ly - lm) ** 2))
    r2 = 1.0 - sse / sst if sst > 0 else 0.0
    stderr = math.sqrt(sse / (n - 2) / sxx)
    return ExponentialFit(slope, stderr, icept, r2, float(tt[0]), float(tt[-1]), n)


@dataclass(frozen=True)
class Saturation:
    """Two-segment (growth, then plateau) fit of ln Delta y_D.

    Attributes:
        level: Delta y_D where growth stops, ``exp(c)`` [a].
        t_break: break time t_s [strain].
        rate: slope of the rising segment [1/strain].
        saturated: at least ``min_points`` samples lie after the break.
    """

    level: float
    t_break: float
    rate: float
    saturated: bool


def saturation(t, y, min_points: int = 5) -> Saturation:
    """Where exponential growth stops (module docstring rule, claim D3)."""
    t, y = _positive_series(t, y)
    n = t.size
    if n < 2 * min_points:
        raise ValueError(f"t, y: need >= {2 * min_points} samples, got {n}")
    ly = np.log(y)
    # closed-form least squares for every break k, regressor x = min(t, t_k) - t_k
    p1 = np.cumsum(t)
    p2 = np.cumsum(t * t)
    py = np.cumsum(ly)
    pty = np.cumsum(t * ly)
    cnt = np.arange(1, n + 1, dtype=np.float64)
    sx = p1 - cnt * t
    sxx_raw = p2 - 2.0 * t * p1 + cnt * t * t
    sxy_raw = pty - t * py
    sy, syy = float(ly.sum()), float(np.sum(ly * ly))
    sxx = sxx_raw - sx * sx / n
    sxy = sxy_raw - sx * sy / n
    syy_c = syy - sy * sy / n
    ks = np.arange(min_points - 1, n)
    with np.errstate(divide="ignore", invalid="ignore"):
        sse = np.where(sxx[ks] > 0, syy_c - sxy[ks] ** 2 / sxx[ks], np.inf)
    k = int(ks[np.argmin(sse)])
    slope = float(sxy[k] / sxx[k])
    coef = (sy / n - slope * sx[k] / n, slope)
    return Saturation(float(math.exp(coef[0])), float(t[k]), float(coef[1]), n - 1 - k >= min_points)


def growth_window(t, y, r2_min: float = 0.95, min_points: int = 5, y_stop: float | None = None,
                  t_end: float | None = None, max_points: int = 400) -> ExponentialFit:
    """Longest exponential growth window (module docstring rule).

    Args:
        t, y: strains and Delta y_D (> 0).
        r2_min: least R^2 of the log-linear fit.
        min_points: fewest samples in a window.
        y_stop: the window must end before y first exceeds this [a] (optional).
        t_end: the window must end at or before this strain (e.g. the break
            of :func:`saturation`); default: the saturation break when the
            series saturates, else the last sample.
        max_points: thinning of the candidate window ends/starts.

    Raises:
        ValueError: no window qualifies.
    """
    t, y = _positive_series(t, y)
    if t.size < min_points:
        raise ValueError(f"no growth window: {t.size} positive samples, fewer than "
                         f"min_points = {min_points}")
    if t_end is None:
        if t.size >= 2 * min_points:
            sat = saturation(t, y, min_points)
            t_end = sat.t_break if sat.saturated else float(t[-1])
        else:
            t_end = float(t[-1])
    last = int(np.searchsorted(t, t_end, side="right")) - 1
    if y_stop is not None:
        over = np.flatnonzero(y > y_stop)
        if over.size:
            last = min(last, int(over[0]) - 1)
    if last + 1 < min_points:
        raise ValueError(f"y_stop/t_end: fewer than min_points = {min_points} samples before the window end")
    tt, ly = t[: last + 1], np.log(y[: last + 1])
    # prefix sums for O(1) window regressions
    c1 = np.concatenate([[0.0], np.cumsum(tt)])
    c2 = np.concatenate([[0.0], np.cumsum(tt * tt)])
    cy = np.concatenate([[0.0], np.cumsum(ly)])
    cyy = np.concatenate([[0.0], np.cumsum(ly * ly)])
    cty = np.concatenate([[0.0], np.cumsum(tt * ly)])
    m = tt.size
    grid = np.unique(np.linspace(0, m - 1, min(m, max_points)).round().astype(int))
    a_idx, b_idx = np.meshgrid(grid, grid, indexing="ij")
    ok = b_idx - a_idx + 1 >= min_points
    a_idx, b_idx = a_idx[ok], b_idx[ok]
    n = (b_idx - a_idx + 1).astype(np.float64)
    s1 = c1[b_idx + 1] - c1[a_idx]
    s2 = c2[b_idx + 1] - c2[a_idx]
    sy = cy[b_idx + 1] - cy[a_idx]
    syy = cyy[b_idx + 1] - cyy[a_idx]
    sty = cty[b_idx + 1] - cty[a_idx]
    sxx = s2 - s1 * s1 / n
    sxy = sty - s1 * sy / n
    syy_c = syy - sy * sy / n
    with np.errstate(divide="ignore", invalid="ignore"):
        slope = sxy / sxx
        r2 = np.where(syy_c > 0, sxy * sxy / (sxx * syy_c), 0.0)
    good = (slope > 0) & (r2 >= r2_min) & np.isfinite(r2)
    if not np.any(good):
        raise ValueError(f"t, y: no window of >= {min_points} samples has R^2 >= {r2_min} with positive slope")
    length = tt[b_idx] - tt[a_idx]
    key = np.where(good, length, -np.inf)
    best_len = key.max()
    cands = np.flatnonzero(good & (length >= best_len - 1e-12 * max(1.0, best_len)))
    k = cands[np.argmax(r2[cands])]
    return fit_exponential(tt, np.exp(ly), float(tt[a_idx[k]]), float(tt[b_idx[k]]))


def rates_increasing(rates, stderrs, n_sigma: float = 1.0) -> tuple[bool, list[str]]:
    """Whether rates ordered by shear rate increase, ties within fit error allowed.

    Args:
        rates: fitted growth rates, in increasing order of shear rate.
        stderrs: their standard errors.
        n_sigma: tolerance in combined standard errors.

    Returns:
        ``(passed, notes)``; notes list each offending step.
    """
    r = np.asarray(rates, dtype=np.float64)
    s = np.asarray(stderrs, dtype=np.float64)
    if r.ndim != 1 or r.shape != s.shape or r.size < 2:
        raise ValueError("rates, stderrs: need equal-length 1-D arrays of >= 2 values")
    notes = []
    for k in range(r.size - 1):
        tol = n_sigma * math.hypot(s[k], s[k + 1])
        if r[k + 1] < r[k] - tol:
            notes.append(f"rate {k + 1} ({r[k + 1]:.4g}) below rate {k} ({r[k]:.4g}) by more than {tol:.3g}")
    overall = r[-1] - r[0] > n_sigma * math.hypot(s[0], s[-1])
    if not overall:
        notes.append(f"last rate {r[-1]:.4g} does not exceed the first {r[0]:.4g} beyond the fit error")
    return (not notes), notes


def relative_difference(fit: ExponentialFit, reference: ExponentialFit) -> tuple[float, float]:
    """``|rate - rate_ref| / |rate_ref|`` and its propagated standard error (claim D4)."""
    if reference.rate == 0:
        raise ValueError("reference: rate is zero; relative difference undefined")
    d = abs(fit.rate - reference.rate) / abs(reference.rate)
    q = fit.rate / reference.rate
    err = abs(q) * math.hypot(fit.stderr / fit.rate if fit.rate else math.inf,
                              reference.stderr / reference.rate)
    return float(d), float(err)
