"""Doublets: detection, tracking, Delta y_D(t) and the 90-degree rotation strain.

Paper section 3.2 (figure 7): "we define a doublet as a pair of particles in
which the upstream particle in the pair is offset in the positive y-direction
from the downstream particle, and whose centre-to-centre separation vector
exhibits clockwise rotation on average." Flow is left to right (+x), so the
upstream member is the one at smaller x. ``Delta y_D`` is "the distance in the
shear-gradient direction between the centres of the two particles forming a
doublet" (zero when aligned with the flow, about 2 when perpendicular).

Rule implemented (:func:`find_doublets`), over a window of samples:

1. Candidates are in-layer neighbours at the first sample of the window:
   minimum-image distance ``< neighbour_cutoff`` (2.5 a; the in-layer spacing
   is R0 = 2.06 a) and ``|dy| < max_layer_dy`` (1.0 a; adjacent layers are
   R0 apart in y). Particle indices are the stable identities; the pair is
   oriented so that ``i`` is upstream (``dx > 0`` from i to j) at that sample.
2. Each candidate is tracked (:func:`track_pair`): ``d(t) = x_j - x_i`` as the
   Lees–Edwards minimum image at every sample, its angle ``theta(t)`` from +x
   unwrapped in time (clockwise is negative). The track stops at the first
   sample where the pair separates beyond ``break_distance`` (3.0 a).
3. It is a doublet when, over the tracked samples: the mean of ``d_y`` is
   negative (upstream member above the downstream one), the least-squares
   rotation rate ``dtheta/dt`` is negative and, times the tracked duration,
   amounts to at least ``min_rotation_deg`` (10 degrees) of clockwise rotation,
   and the net rotation ``theta(start) - theta(end)`` is also at least
   ``min_rotation_deg``. An oscillating pair has a near-zero average rotation
   and is rejected.

Angles in degrees, lengths in radii a, times in strain units.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sdrepro.analysis.trajectory import Trajectory, pair_separations

__all__ = [
    "SINGLE_PARTICLE_90_DEG_STRAIN",
    "PairTrack",
    "track_pair",
    "DoubletCriterion",
    "find_doublets",
    "select_doublet",
    "delta_y_d",
    "rotation_strain",
    "doublet_members",
    "particles_not_in_doublets",
]

#: Strain for a 90-degree turn of a free sphere in u = (y, 0, 0): it rotates at
#: the fluid's angular velocity Omega_z = -1/2 (SD units), so pi/2 / (1/2) = pi.
SINGLE_PARTICLE_90_DEG_STRAIN = math.pi


@dataclass(frozen=True)
class PairTrack:
    """One pair followed in time.

    Attributes:
        i, j: particle indices, i upstream at the first sample.
        t: (T,) strains of the tracked samples.
        separation: (T, 2) minimum image of ``x_j - x_i`` [a].
        angle_deg: (T,) angle of the separation from +x, unwrapped [deg]
            (clockwise rotation decreases it).
    """

    i: int
    j: int
    t: np.ndarray
    separation: np.ndarray
    angle_deg: np.ndarray

    @property
    def delta_y(self) -> np.ndarray:
        """(T,) Delta y_D = ``|d_y|`` [a]."""
        return np.abs(self.separation[:, 1])

    @property
    def distance(self) -> np.ndarray:
        """(T,) centre-to-centre distance [a]."""
        return np.hypot(self.separation[:, 0], self.separation[:, 1])

    @property
    def rotation_rate(self) -> float:
        """Least-squares ``d theta / dt`` [deg per strain] (negative = clockwise)."""
        if self.t.size < 2:
            return 0.0
        return float(np.polyfit(self.t, self.angle_deg, 1)[0])

    @property
    def net_rotation_deg(self) -> float:
        """Clockwise rotation from the first to the last sample [deg]."""
        return float(self.angle_deg[0] - self.angle_deg[-1])

    @property
    def members(self) -> tuple[int, int]:
        """(upstream, downstream) particle indices."""
        return (self.i, self.j)


def track_pair(traj: Trajectory, i: int, j: int, indices=None, break_distance: float | None = None) -> PairTrack:
    """Follow the pair (i, j) over the given samples.

    The pair is re-ordered so that the first member is upstream (``dx > 0``
    from it to the other) at the first sample.

    Args:
        traj: the trajectory.
        i, j: particle indices (distinct).
        indices: increasing sample indices (default all).
        break_distance: stop at the first sample whose distance exceeds this [a].
    """
    n = traj.n_particles
    if not (0 <= i < n and 0 <= j < n and i != j):
        raise ValueError(f"i, j: need two distinct particle indices in [0, {n}), got {i}, {j}")
    idx = np.arange(traj.n_samples) if indices is None else np.asarray(indices)
    dr = traj.separation(i, j)[idx]
    if dr[0, 0] < 0:
        i, j, dr = j, i, -dr
    if break_distance is not None:
        far = np.flatnonzero(np.hypot(dr[:, 0], dr[:, 1]) > break_distance)
        if far.size:
            stop = max(int(far[0]), 1)
            idx, dr = idx[:stop], dr[:stop]
    angle = np.degrees(np.unwrap(np.arctan2(dr[:, 1], dr[:, 0])))
    return PairTrack(int(i), int(j), traj.t[idx].copy(), dr, angle)


@dataclass(frozen=True)
class DoubletCriterion:
    """Parameters of the doublet rule (module docstring).

    Attributes:
        neighbour_cutoff: candidate distance at the window start [a].
        max_layer_dy: candidate ``|dy|`` at the window start [a].
        break_distance: the track ends when the pair separates beyond this [a].
        min_rotation_deg: least average and net clockwise rotation [deg].
    """

    neighbour_cutoff: float = 2.5
    max_layer_dy: float = 1.0
    break_distance: float = 3.0
    min_rotation_deg: float = 10.0

    def __post_init__(self):
        if not (self.neighbour_cutoff > 0 and self.max_layer_dy > 0 and self.break_distance > 0
                and self.min_rotation_deg > 0):
            raise ValueError("DoubletCriterion: all fields must be > 0 (lengths [a], angle [deg])")


def _is_doublet(track: PairTrack, crit: DoubletCriterion) -> bool:
    if track.t.size < 3:
        return False
    duration = track.t[-1] - track.t[0]
    mean_rotation = -track.rotation_rate * duration
    return bool(np.mean(track.separation[:, 1]) < 0.0
                and mean_rotation >= crit.min_rotation_deg
                and track.net_rotation_deg >= crit.min_rotation_deg)


def find_doublets(traj: Trajectory, t_start: float | None = None, t_stop: float | None = None,
                  criterion: DoubletCriterion = DoubletCriterion()) -> list[PairTrack]:
    """Doublets present in ``t_start <= t <= t_stop`` (module docstring rule).

    Returns:
        The doublets' tracks, most rotated first.
    """
    idx = traj.index_range(t_start, t_stop)
    k0 = idx[0]
    ii, jj, dr = pair_separations(traj.positions[k0], traj.offsets[k0], traj.hx, traj.hy)
    r = np.hypot(dr[:, 0], dr[:, 1])
    cand = np.flatnonzero((r < criterion.neighbour_cutoff) & (np.abs(dr[:, 1]) < criterion.max_layer_dy))
    found = []
    for c in cand:
        track = track_pair(traj, int(ii[c]), int(jj[c]), idx, criterion.break_distance)
        if _is_doublet(track, criterion):
            found.append(track)
    found.sort(key=lambda tr: -tr.net_rotation_deg)
    return found


def select_doublet(doublets: list[PairTrack], rule: str = "most_rotated") -> PairTrack:
    """Choose one doublet: ``"most_rotated"`` (largest net clockwise rotation)
    or ``"largest_delta_y"`` (largest final Delta y_D).

    Raises:
        ValueError: empty list or unknown rule.
    """
    if not doublets:
        raise ValueError("doublets: none found; widen the window or check the criterion")
    if rule == "most_rotated":
        return max(doublets, key=lambda tr: tr.net_rotation_deg)
    if rule == "largest_delta_y":
        return max(doublets, key=lambda tr: tr.delta_y[-1])
    raise ValueError(f"rule: expected 'most_rotated' or 'largest_delta_y', got {rule!r}")


def delta_y_d(traj: Trajectory, doublet: PairTrack, t_start: float | None = None,
              t_stop: float | None = None, break_distance: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(t, Delta y_D(t))`` of a chosen doublet's pair over any time range.

    The pair identity (i, j) found in one window is followed over
    ``[t_start, t_stop]`` (default: the whole run), e.g. from t = 0 for the
    growth fit of figure 8. With ``break_distance`` [a] the series ends when
    the pair first separates beyond it (after that Delta y_D no longer
    describes a doublet; pass e.g. 3.0 before fitting the saturation).
    """
    tr = track_pair(traj, doublet.i, doublet.j, traj.index_range(t_start, t_stop), break_distance)
    return tr.t, tr.delta_y


def rotation_strain(track: PairTrack, angle_deg: float = 90.0, start_deg: float = 10.0) -> float:
    """Strain the doublet takes to rotate clockwise by ``angle_deg`` (claim O8).

    The clockwise angle is measured from the flow direction (+x), where an
    aligned pair starts. Rule: from the first time the pair has turned
    ``start_deg`` (it is then visibly a doublet) to the first time it has
    turned ``start_deg + angle_deg``; crossing times are linearly
    interpolated between samples.

    Returns:
        The strain [-], or nan when the rotation is not completed in the track.
    """
    rot = -track.angle_deg

    def crossing(level):
        k = np.flatnonzero(rot >= level)
        if k.size == 0:
            return math.nan
        k = int(k[0])
        if k == 0:
            return float(track.t[0])
        f = (level - rot[k - 1]) / (rot[k] - rot[k - 1])
        return float(track.t[k - 1] + f * (track.t[k] - track.t[k - 1]))

    return crossing(start_deg + angle_deg) - crossing(start_deg)


def doublet_members(doublets: list[PairTrack]) -> set[int]:
    """All particle indices belonging to any of the doublets (for shading)."""
    return {m for tr in doublets for m in tr.members}


def particles_not_in_doublets(n_particles: int, doublets: list[PairTrack]) -> list[int]:
    """Indices of particles in none of the doublets, ascending (figure 9 picks one of these)."""
    members = doublet_members(doublets)
    return [k for k in range(n_particles) if k not in members]
