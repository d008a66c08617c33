"""Microstructure of the monolayer: g(y), layering, intermittency, cluster orientation.

Definitions (paper section 3.1, figures 4 and 5; claims G1-G4):

* ``g(y)`` is "the normalized probability that a particle resides at the
  cross-stream position y_ref + y when another particle is known to reside at
  y_ref". Here: the histogram of the cross-stream separations
  ``dy = y_j - y_i`` (periodic minimum image in y, all pairs,
  all selected samples), normalised so that uniformly random positions give
  ``g = 1``: ``g(y) = hy * P(dy in bin) / bin width``. It is even in y; the
  folded form on ``0 <= y <= hy/2`` is returned by default.
* Between-layer fraction (G1, G2): the fraction of pairs whose ``|dy|`` is
  farther than ``half_width`` (0.5) from every multiple ``k * layer_spacing``
  (``layer_spacing = R0 = (pi/phi_a)^(1/2)`` for the N = 25 square start).
  Ordered sliding layers give 0; uniform random positions give
  ``1 - (number of windows inside [-hy/2, hy/2)) * 2 half_width / hy``.
* L1 distance of two g(y) on the same bins (G2, G3):
  ``L1 = (1/Y) * integral |g_a - g_b| dy`` over the common range Y.
* Layer order parameter (G3): ``psi = |(1/N) sum_j exp(2 pi i n_layers y_j / hy)|``
  per sample; 1 for particles confined to ``n_layers`` equally spaced layers,
  O(N^-1/2) for random positions. Ordered / disordered periods follow from
  :func:`sdrepro.analysis.timeseries.two_state_periods` on ``1 - psi``.
* Cluster orientation (G4): angles of the separation vectors of near-contact
  pairs (surface gap ``r - 2 < 0.01``), axial (mod 180 degrees) from +x. For
  ``u = (y, 0, 0)`` the rate of strain has its compressive axis along
  ``(1, -1)``, i.e. at 135 degrees.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sdrepro.analysis.timeseries import two_state_periods
from sdrepro.analysis.trajectory import Trajectory, pair_separations

__all__ = [
    "COMPRESSIVE_AXIS_DEG",
    "NEAR_CONTACT_GAP",
    "pair_dy",
    "PairDistribution",
    "g_of_y",
    "between_layer_fraction",
    "layer_fraction",
    "l1_distance",
    "layer_order_parameter",
    "OrderIntermittency",
    "order_intermittency",
    "near_contact_angles",
    "Orientation",
    "orientation_histogram",
]

#: Compressive axis of u = (y, 0, 0), degrees from +x (eigenvector (1, -1) of E).
COMPRESSIVE_AXIS_DEG = 135.0
#: Gap [a] below which a pair is "near contact" (claim G4; the one definition,
#: which :mod:`sdrepro.observers` imports).
NEAR_CONTACT_GAP = 0.01


#: Largest number of pair separations held in memory at once (chunking of samples).
_CHUNK_VALUES = 2_000_000


def _pair_dy_chunks(traj: Trajectory, indices=None):
    """Yield 1-D arrays of ``dy = y_j - y_i`` (i < j, periodic minimum image in y) by sample chunks."""
    idx = np.arange(traj.n_samples) if indices is None else np.asarray(indices)
    i, j = np.triu_indices(traj.n_particles, 1)
    if i.size == 0:
        raise ValueError("traj: needs at least two particles for pair separations")
    step = max(1, _CHUNK_VALUES // i.size)
    for a in range(0, idx.size, step):
        y = traj.positions[idx[a: a + step], :, 1]
        dy = y[:, j] - y[:, i]
        dy -= traj.hy * np.floor(dy / traj.hy + 0.5)
        yield dy.reshape(-1)


def pair_dy(traj: Trajectory, indices=None) -> np.ndarray:
    """Cross-stream separations of all pairs, minimum image in y [a].

    Args:
        traj: the trajectory.
        indices: sample indices to use (default: all).

    Returns:
        1-D array of ``dy = y_j - y_i`` (i < j) in ``[-hy/2, hy/2)``,
        ``len(indices) * N (N - 1) / 2`` values (g(y) is even, so the pairs
        j < i add nothing but their sign). Memory grows with samples x N^2:
        for long runs with N = 100 prefer :func:`g_of_y` and
        :func:`layer_fraction`, which work in chunks.
    """
    return np.concatenate(list(_pair_dy_chunks(traj, indices)))


@dataclass(frozen=True)
class PairDistribution:
    """g(y) on bins.

    Attributes:
        edges: (nbins + 1,) bin edges [a].
        centers: (nbins,) bin centres [a].
        g: (nbins,) normalised g(y) (1 for uniform random positions).
        folded: whether y is ``|dy|`` on ``[0, hy/2]``.
        n_pairs: number of pair separations histogrammed.
    """

    edges: np.ndarray
    centers: np.ndarray
    g: np.ndarray
    folded: bool
    n_pairs: int


def g_of_y(traj: Trajectory, indices=None, bin_width: float = 0.05, folded: bool = True,
           y_max: float | None = None) -> PairDistribution:
    """g(y) of paper section 3.1 (module docstring), averaged over samples.

    Args:
        traj: the trajectory.
        indices: sample indices (default all; e.g. those of ``T_e <= t <= T_s``).
        bin_width: bin width [a].
        folded: histogram ``|dy|`` on ``[0, y_max]`` (default) or ``dy`` on
            ``[-y_max, y_max]``.
        y_max: range [a]; default ``hy / 2``. Use a common value to compare
            cells of different size.

    Raises:
        ValueError: non-positive bin width or y_max above hy/2.
    """
    if not bin_width > 0:
        raise ValueError(f"bin_width: must be > 0 [a], got {bin_width}")
    half = traj.hy / 2.0
    y_max = half if y_max is None else float(y_max)
    if not 0 < y_max <= half + 1e-12:
        raise ValueError(f"y_max: must lie in (0, hy/2 = {half}] [a], got {y_max}")
    nb = max(1, int(round(y_max / bin_width)))
    if folded:
        edges = np.linspace(0.0, y_max, nb + 1)
    else:
        edges = np.linspace(-y_max, y_max, 2 * nb + 1)
    counts = np.zeros(edges.size - 1)
    n_pairs = 0
    for dy in _pair_dy_chunks(traj, indices):
        n_pairs += dy.size
        if folded:
            counts += np.histogram(np.abs(dy), bins=edges)[0]
        else:   # each unordered pair stands for dy and -dy
            counts += 0.5 * (np.histogram(dy, bins=edges)[0] + np.histogram(-dy, bins=edges)[0])
    if folded:
        # |dy| uniform on [0, hy/2] has density 2/hy
        g = counts / (n_pairs * np.diff(edges)) * (traj.hy / 2.0)
    else:
        g = counts / (n_pairs * np.diff(edges)) * traj.hy
    return PairDistribution(edges, 0.5 * (edges[1:] + edges[:-1]), g, folded, int(n_pairs))


def between_layer_fraction(dy, layer_spacing: float, half_width: float = 0.5) -> float:
    """Fraction of pair separations lying between the layer peaks (claim G1).

    Args:
        dy: pair separations [a] (e.g. :func:`pair_dy`).
        layer_spacing: distance between layers [a] (R0 for the N = 25 start).
        half_width: half-width of each peak window [a] (0.5 in claim G1).

    Returns:
        The fraction of ``dy`` with ``|dy - k layer_spacing| > half_width`` for
        every integer k.
    """
    dy = np.asarray(dy, dtype=np.float64)
    if dy.size == 0:
        raise ValueError("dy: no pair separations")
    return float(_between_count(dy, layer_spacing, half_width) / dy.size)


def _between_count(dy, layer_spacing: float, half_width: float) -> int:
    if not layer_spacing > 2 * half_width > 0:
        raise ValueError(f"layer_spacing, half_width: need layer_spacing > 2 half_width > 0, got "
                         f"{layer_spacing}, {half_width}")
    dy = np.abs(dy)
    dist = np.abs(dy - layer_spacing * np.round(dy / layer_spacing))
    return int(np.count_nonzero(dist > half_width))


def layer_fraction(traj: Trajectory, layer_spacing: float, indices=None, half_width: float = 0.5) -> float:
    """:func:`between_layer_fraction` of a trajectory's pairs, computed in chunks (claim G1)."""
    between = total = 0
    for dy in _pair_dy_chunks(traj, indices):
        between += _between_count(dy, layer_spacing, half_width)
        total += dy.size
    return float(between / total)


def l1_distance(a: PairDistribution, b: PairDistribution) -> float:
    """Mean absolute difference of two g(y) on identical bins (module docstring)."""
    if a.edges.shape != b.edges.shape or not np.allclose(a.edges, b.edges):
        raise ValueError("a, b: g(y) must share bins; pass the same bin_width and y_max to g_of_y")
    width = np.diff(a.edges)
    return float(np.sum(np.abs(a.g - b.g) * width) / np.sum(width))


def layer_order_parameter(traj: Trajectory, n_layers: int) -> np.ndarray:
    """(T,) layering order parameter psi(t) (module docstring).

    Args:
        traj: the trajectory.
        n_layers: number of layers the cell holds (5 for N = 25 on a square start).
    """
    if n_layers < 1:
        raise ValueError(f"n_layers: must be >= 1, got {n_layers}")
    phase = 2.0 * np.pi * n_layers * traj.positions[:, :, 1] / traj.hy
    return np.abs(np.mean(np.exp(1j * phase), axis=1))


@dataclass(frozen=True)
class OrderIntermittency:
    """Ordered / disordered periods of a run (claim G3).

    Attributes:
        psi: (T,) order parameter.
        ordered: list of (start, end) strains of ordered periods.
        disordered: list of (start, end) of disordered periods.
        intervals: durations of the disordered gaps between consecutive
            ordered periods [strain] ("the time interval between periods of order").
        alternates: at least one return to order after a disordered period.
    """

    psi: np.ndarray
    ordered: list
    disordered: list
    intervals: list
    alternates: bool


def order_intermittency(traj: Trajectory, n_layers: int, psi_ordered: float = 0.8,
                        psi_disordered: float = 0.6, min_duration: float = 5.0) -> OrderIntermittency:
    """Order/disorder intermittency from the layering order parameter.

    Rule: a sample is entered as disordered when ``psi < psi_disordered`` and
    returns to ordered when ``psi > psi_ordered``; periods shorter than
    ``min_duration`` strain units are merged (hysteresis segmentation of
    :func:`sdrepro.analysis.timeseries.two_state_periods` on ``1 - psi``).
    The intervals between ordered periods are the durations of the
    disordered gaps that separate two ordered periods (a final open
    disordered period is not an interval).
    """
    if not 0 < psi_disordered <= psi_ordered < 1:
        raise ValueError(f"psi_disordered, psi_ordered: need 0 < psi_disordered <= psi_ordered < 1, got "
                         f"{psi_disordered}, {psi_ordered}")
    psi = layer_order_parameter(traj, n_layers)
    periods = two_state_periods(traj.t, 1.0 - psi, high=1.0 - psi_disordered, low=1.0 - psi_ordered,
                                min_duration=min_duration)
    ordered = [(p.t_start, p.t_end) for p in periods if p.state == "low"]
    disordered = [(p.t_start, p.t_end) for p in periods if p.state == "high"]
    intervals = []
    for k in range(1, len(periods) - 1):
        p = periods[k]
        if p.state == "high" and periods[k - 1].state == "low" and periods[k + 1].state == "low":
            intervals.append(periods[k + 1].t_start - periods[k - 1].t_end)
    alternates = any(periods[k].state == "low" and periods[k - 1].state == "high"
                     for k in range(1, len(periods)))
    return OrderIntermittency(psi, ordered, disordered, intervals, alternates)


def near_contact_angles(traj: Trajectory, indices=None, max_gap: float = NEAR_CONTACT_GAP) -> np.ndarray:
    """Axial angles [deg, in [0, 180)] of near-contact pair separations.

    Args:
        traj: the trajectory.
        indices: sample indices (default all).
        max_gap: surface gap ``r - 2`` [a] below which a pair counts.
    """
    idx = np.arange(traj.n_samples) if indices is None else np.asarray(indices)
    out = []
    for k in idx:
        _, _, dr = pair_separations(traj.positions[k], traj.offsets[k], traj.hx, traj.hy)
        r = np.hypot(dr[:, 0], dr[:, 1])
        sel = r - 2.0 < max_gap
        out.append(np.degrees(np.arctan2(dr[sel, 1], dr[sel, 0])) % 180.0)
    return np.concatenate(out) if out else np.zeros(0)


@dataclass(frozen=True)
class Orientation:
    """Orientation histogram of near-contact pairs (claim G4).

    Attributes:
        edges: (nbins + 1,) bin edges [deg] on [0, 180].
        counts: (nbins,) pairs per bin.
        peak_deg: centre of the most populated bin [deg].
        axial_mean_deg: axial mean direction ``arg(sum exp(2 i theta)) / 2`` [deg, 0..180).
        alignment: mean resultant length of the doubled angles (0 isotropic, 1 aligned).
        n_pairs: number of near-contact pair samples.
    """

    edges: np.ndarray
    counts: np.ndarray
    peak_deg: float
    axial_mean_deg: float
    alignment: float
    n_pairs: int

    def peaks_near(self, axis_deg: float = COMPRESSIVE_AXIS_DEG, tolerance_deg: float = 22.5) -> bool:
        """Both the histogram peak and the axial mean lie within ``tolerance_deg`` of ``axis_deg``."""
        def axial_diff(a):
            d = (a - axis_deg) % 180.0
            return min(d, 180.0 - d)
        return (self.n_pairs > 0 and axial_diff(self.peak_deg) <= tolerance_deg
                and axial_diff(self.axial_mean_deg) <= tolerance_deg)


def orientation_histogram(angles_deg, n_bins: int = 12) -> Orientation:
    """Histogram and axial statistics of pair angles [deg] (mod 180)."""
    a = np.asarray(angles_deg, dtype=np.float64) % 180.0
    edges = np.linspace(0.0, 180.0, n_bins + 1)
    counts, _ = np.histogram(a, bins=edges)
    if a.size == 0:
        return Orientation(edges, counts, math.nan, math.nan, 0.0, 0)
    z = np.mean(np.exp(2j * np.radians(a)))
    mean = (np.degrees(np.angle(z)) / 2.0) % 180.0
    k = int(np.argmax(counts))
    return Orientation(edges, counts, float(0.5 * (edges[k] + edges[k + 1])), float(mean),
                       float(abs(z)), int(a.size))
