"""Time series of a run: equilibration time, time averages, two-state segmentation.

The paper (section 2, last paragraph) averages eta over ``T_e <= t <= T_s``,
``T_e`` being "the time at which the running average of eta ceases to vary
significantly", with errors "determined using the sub-average method outlined
in Allen & Tildesley (1987)". The sub-average error estimate,
:func:`block_average_detail`, is defined here; the engine's observers
(:mod:`sdrepro.observers`) use it and re-export it.

Rules stated here (each tested in ``tests/test_analysis_timeseries.py``):

* :func:`equilibration_time`, ``method="running_average"`` (the paper's words):
  with ``R(t)`` the running average of x from the first sample, ``T_e`` is the
  earliest sample time after which ``R`` stays within ``rel_tol * |R(T_s)|`` of
  its final value ``R(T_s)``; only samples up to ``max_fraction`` of the run are
  eligible (a later ``T_e`` leaves too little to average and is reported as not
  equilibrated).
* ``method="mser"`` (default): the marginal standard error rule (White 1997,
  Simulation 69, 323): ``T_e`` minimises ``var(x[k:]) / (n - k)`` over
  ``k <= max_fraction * n``; it is insensitive to how long the run is after the
  transient, which the running average from t = 0 is not (a step of eta at
  t = 330 in a 500-unit run keeps ``R`` drifting to the end). Limitation:
  MSER needs the transient to be the minority of the run (shorter than
  about a third of it); a longer one is taken for the signal and ``T_e = 0``
  results, so check ``T_e`` against the run's eta(t) (or the onset of
  :mod:`sdrepro.analysis.onset`) when a run disorders late.
* :func:`two_state_periods`: hysteresis segmentation of a signal into "low" and
  "high" periods (enter "high" above ``high``, return to "low" below ``low``),
  then periods shorter than ``min_duration`` are merged into their neighbours.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "BlockAverage",
    "block_average",
    "block_average_detail",
    "running_average",
    "Equilibration",
    "equilibration_time",
    "TimeAverage",
    "time_average",
    "Period",
    "two_state_periods",
    "uniform_spacing",
]


# ---------------------------------------------------------------------------
# statistics: sub-average (block-average) error of a time average
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class BlockAverage:
    """Result of :func:`block_average_detail`.

    Attributes:
        mean: sample mean of the series.
        std_error: standard error of the mean at the chosen block size.
        block_size: chosen block length (samples).
        converged: True if the error estimate reached a plateau.
        block_sizes: all block lengths tried.
        std_errors: standard error estimate at each block length.
        std_error_errors: statistical uncertainty of each estimate.
    """

    mean: float
    std_error: float
    block_size: int
    converged: bool
    block_sizes: np.ndarray
    std_errors: np.ndarray
    std_error_errors: np.ndarray


def block_average_detail(series, min_blocks: int = 16) -> BlockAverage:
    """Sub-average (block-average) estimate of the error of a time average.

    Allen & Tildesley (1987), *Computer Simulation of Liquids*, section 6.4:
    the series is cut into n_b blocks of b samples; for uncorrelated block
    means the standard error is sigma_b = std(block means) / sqrt(n_b), which
    grows with b and levels off once b exceeds the correlation time (the
    statistical inefficiency s = b var(block means) / var(x) reaches its
    limit). Block sizes b = 1, 2, 4, ... with at least ``min_blocks`` blocks are
    tried (Flyvbjerg & Petersen 1989, J. Chem. Phys. 91, 461); each estimate
    has the uncertainty sigma_b / sqrt(2 (n_b - 1)).
    The chosen b is the smallest with b^3 > 2 n (sigma_b / sigma_1)^4, the
    optimal block length of Lee et al. (2011, Phys. Rev. E 83, 066706, eq. 14;
    Wolff 2004): with 2 n_corr ~ (sigma_b/sigma_1)^2 it balances the bias of
    too-short blocks against the noise of too few. If no b qualifies, the
    largest is used and ``converged`` is False (the run is too short for its
    correlation time).

    Args:
        series: 1-D samples at equal strain spacing (e.g. eta after T_e).
        min_blocks: fewest blocks an estimate may use (>= 2).

    Returns:
        The :class:`BlockAverage`. For fewer than ``2 * min_blocks`` samples only
        b = 1 is used (``converged`` False); for one sample the error is nan.

    Raises:
        ValueError: empty or non-1-D series, non-finite samples, min_blocks < 2.
    """
    x = np.asarray(series, dtype=np.float64)
    if x.ndim != 1 or x.size == 0:
        raise ValueError(f"series: expected a non-empty 1-D array, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("series: contains nan or inf; drop those samples first")
    if min_blocks < 2:
        raise ValueError(f"min_blocks: must be >= 2, got {min_blocks}")
    n = x.size
    mean = float(x.mean())
    if n == 1:
        return BlockAverage(mean, math.nan, 1, False, np.array([1]), np.array([math.nan]),
                            np.array([math.nan]))
    sizes, ses, errs = [], [], []
    b = 1
    while n // b >= min_blocks or b == 1:
        nb = n // b
        means = x[: nb * b].reshape(nb, b).mean(axis=1)
        se = float(np.std(means, ddof=1) / math.sqrt(nb))
        sizes.append(b)
        ses.append(se)
        errs.append(se / math.sqrt(2.0 * (nb - 1)))
        b *= 2
    ses_a, errs_a = np.array(ses), np.array(errs)
    chosen, converged = len(sizes) - 1, False
    if ses_a[0] > 0.0:
        for k, b in enumerate(sizes):
            if float(b) ** 3 > 2.0 * n * (ses_a[k] / ses_a[0]) ** 4:
                chosen, converged = k, True
                break
    else:  # a constant series: no fluctuation at any block size
        chosen, converged = 0, True
    return BlockAverage(mean, float(ses_a[chosen]), int(sizes[chosen]), converged,
                        np.array(sizes), ses_a, errs_a)


def block_average(series, min_blocks: int = 16) -> tuple[float, float]:
    """``(mean, std_error)`` of a time series by the sub-average method.

    See :func:`block_average_detail` for the method and its arguments.
    """
    res = block_average_detail(series, min_blocks)
    return res.mean, res.std_error


def _series(t, x):
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    if t.ndim != 1 or x.shape != t.shape or t.size == 0:
        raise ValueError(f"t, x: expected equal-length non-empty 1-D arrays, got {t.shape} and {x.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
        raise ValueError("t, x: contain nan or inf; drop those samples first")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise ValueError("t: must be strictly increasing")
    return t, x


def uniform_spacing(t, rtol: float = 1e-6) -> float:
    """The common sample spacing of ``t`` [strain].

    Raises:
        ValueError: spacings differ by more than ``rtol`` (resample first).
    """
    t = np.asarray(t, dtype=np.float64)
    if t.size < 2:
        raise ValueError("t: need at least two samples for a spacing")
    d = np.diff(t)
    h = float(np.mean(d))
    if np.max(np.abs(d - h)) > rtol * h:
        raise ValueError("t: samples are not equally spaced; the sub-average method needs equal spacing "
                         "(resample onto a uniform grid first)")
    return h


def running_average(x) -> np.ndarray:
    """Cumulative mean ``R_k = mean(x[0..k])``."""
    x = np.asarray(x, dtype=np.float64)
    return np.cumsum(x) / np.arange(1, x.size + 1)


@dataclass(frozen=True)
class Equilibration:
    """Result of :func:`equilibration_time`.

    Attributes:
        t_e: equilibration time T_e [strain].
        index: first sample index of the averaging interval.
        method: rule used (``"mser"`` or ``"running_average"``).
        equilibrated: False when the rule's T_e is beyond ``max_fraction`` of
            the run (then ``t_e`` is the latest eligible sample, a lower bound).
    """

    t_e: float
    index: int
    method: str
    equilibrated: bool


def equilibration_time(t, x, method: str = "mser", rel_tol: float = 0.02,
                       max_fraction: float = 0.5) -> Equilibration:
    """Equilibration time T_e of a series by a stated rule (module docstring).

    Args:
        t: (n,) sample strains, increasing.
        x: (n,) samples (e.g. instantaneous eta).
        method: ``"mser"`` or ``"running_average"``.
        rel_tol: relative band of the running-average rule.
        max_fraction: latest eligible T_e as a fraction of the samples (0, 1).

    Raises:
        ValueError: bad arrays, unknown method, max_fraction outside (0, 1).
    """
    t, x = _series(t, x)
    if not 0.0 < max_fraction < 1.0:
        raise ValueError(f"max_fraction: must lie in (0, 1), got {max_fraction}")
    n = x.size
    k_max = max(0, int(math.floor(max_fraction * (n - 1))))
    if method == "mser":
        # var(x[k:]) / (n - k) for every k, from suffix sums.
        s1 = np.cumsum(x[::-1])[::-1]
        s2 = np.cumsum((x * x)[::-1])[::-1]
        m = n - np.arange(n)
        var = s2 / m - (s1 / m) ** 2
        stat = var[: k_max + 1] / m[: k_max + 1]
        k = int(np.argmin(stat))
        # MSER's known failure mode: a minimum at the eligibility edge means
        # the transient may continue beyond it.
        return Equilibration(float(t[k]), k, method, k < k_max or k == 0)
    if method == "running_average":
        if rel_tol <= 0:
            raise ValueError(f"rel_tol: must be > 0, got {rel_tol}")
        r = running_average(x)
        band = rel_tol * abs(r[-1]) if r[-1] != 0 else rel_tol
        outside = np.flatnonzero(np.abs(r - r[-1]) > band)
        k = 0 if outside.size == 0 else int(outside[-1]) + 1
        k = min(k, n - 1)
        ok = k <= k_max
        k = min(k, k_max)
        return Equilibration(float(t[k]), k, method, ok)
    raise ValueError(f"method: expected 'mser' or 'running_average', got {method!r}")


@dataclass(frozen=True)
class TimeAverage:
    """Time average over ``[t_e, t_s]`` with its sub-average error.

    Attributes:
        mean: time average of the samples in the interval.
        std_error: sub-average (block) standard error.
        t_e, t_s: interval [strain].
        n_samples: samples averaged.
        blocks: the full :class:`BlockAverage`.
    """

    mean: float
    std_error: float
    t_e: float
    t_s: float
    n_samples: int
    blocks: BlockAverage


def time_average(t, x, t_e: float | None = None, t_s: float | None = None,
                 min_blocks: int = 16, method: str = "mser") -> TimeAverage:
    """Time average of x over ``t_e <= t <= t_s`` with the sub-average error.

    Args:
        t: (n,) equally spaced strains.
        x: (n,) samples.
        t_e: start of the average [strain]; None: :func:`equilibration_time`
            with ``method``.
        t_s: end [strain]; None: the last sample.
        min_blocks: passed to :func:`block_average_detail`.
        method: equilibration rule when ``t_e`` is None.

    Raises:
        ValueError: unequal spacing, or fewer than 2 samples in the interval.
    """
    t, x = _series(t, x)
    if t_e is None:
        t_e = equilibration_time(t, x, method=method).t_e
    t_s = float(t[-1]) if t_s is None else float(t_s)
    sel = (t >= t_e) & (t <= t_s)
    if np.count_nonzero(sel) < 2:
        raise ValueError(f"t_e, t_s: fewer than 2 samples in [{t_e}, {t_s}]")
    uniform_spacing(t[sel])
    blocks = block_average_detail(x[sel], min_blocks=min_blocks)
    return TimeAverage(blocks.mean, blocks.std_error, float(t_e), t_s, int(np.count_nonzero(sel)), blocks)


@dataclass(frozen=True)
class Period:
    """One period of a two-state segmentation.

    Attributes:
        state: ``"low"`` or ``"high"``.
        t_start, t_end: first and last sample strains of the period.
        i_start, i_end: their sample indices (inclusive).
        open_end: True for the last period (the run ended during it).
    """

    state: str
    t_start: float
    t_end: float
    i_start: int
    i_end: int
    open_end: bool

    @property
    def duration(self) -> float:
        """``t_end - t_start`` [strain]."""
        return self.t_end - self.t_start


def two_state_periods(t, x, high: float, low: float, min_duration: float = 0.0,
                      start_state: str | None = None) -> list[Period]:
    """Segment a signal into low/high periods with hysteresis.

    Rule: the state turns "high" at the first sample with ``x > high`` and
    back to "low" at the first later sample with ``x < low``. Then, repeatedly,
    the shortest closed period shorter than ``min_duration`` is merged into
    its neighbours (so brief spikes and dips do not count); the final, open
    period is kept whatever its length.

    Args:
        t: (n,) strains, increasing.
        x: (n,) signal.
        high: entry threshold of the high state.
        low: exit threshold (``low <= high``).
        min_duration: shortest period that is kept [strain].
        start_state: state at the first sample; default "high" if
            ``x[0] > high`` else "low".

    Returns:
        Periods in time order, alternating states, covering every sample.
    """
    t, x = _series(t, x)
    if not low <= high:
        raise ValueError(f"low, high: need low <= high, got low={low}, high={high}")
    if min_duration < 0:
        raise ValueError(f"min_duration: must be >= 0, got {min_duration}")
    if start_state is None:
        state = "high" if x[0] > high else "low"
    elif start_state in ("low", "high"):
        state = start_state
    else:
        raise ValueError(f"start_state: expected 'low', 'high' or None, got {start_state!r}")
    labels = np.empty(x.size, dtype=bool)   # True = high
    cur = state == "high"
    for k, v in enumerate(x):
        if cur and v < low:
            cur = False
        elif not cur and v > high:
            cur = True
        labels[k] = cur
    # runs of equal labels: [start, end] index pairs
    change = np.flatnonzero(np.diff(labels.astype(np.int8))) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change - 1, [x.size - 1]])
    runs = [[int(a), int(b), bool(labels[a])] for a, b in zip(starts, ends)]

    def dur(r):
        # a period lasts until the next one begins
        b = r[1] + 1 if r[1] + 1 < x.size else r[1]
        return t[b] - t[r[0]]

    while len(runs) > 1:
        closed = [(dur(r), k) for k, r in enumerate(runs[:-1]) if dur(r) < min_duration]
        if not closed:
            break
        _, k = min(closed)
        # merge run k into its neighbours (which share the opposite state)
        if k == 0:
            runs[1][0] = runs[0][0]
            del runs[0]
        else:
            prev = runs[k - 1]
            prev[1] = runs[k + 1][1] if k + 1 < len(runs) else runs[k][1]
            del runs[k: k + 2]
    out = []
    for n, (a, b, hi) in enumerate(runs):
        out.append(Period("high" if hi else "low", float(t[a]), float(t[b]), a, b, n == len(runs) - 1))
    return out
