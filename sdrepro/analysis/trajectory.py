"""Trajectories of the sheared monolayer, as the analysis layer reads them.

Input format (fixed by the engine's observers, issue 6/7 brief):

* ``t``: (T,) sampling strains [-] (time is strain, paper section 2), strictly
  increasing;
* ``positions``: (T, N, 2) particle centres [a], wrapped into the primary
  Lees–Edwards cell ``[0, hx) x [0, hy)``;
* ``box``: ``(hx, hy)`` cell size [a];
* ``offsets``: (T,) Lees–Edwards offset delta(t) [a] of the image layer at
  ``+hy`` (``delta = strain * hy`` wrapped into ``[-hx/2, hx/2)``); computed
  from ``t`` when absent;
* optional ``velocities`` (T, N, 2) [gdot a] and ``eta`` (T,) relative viscosity.

Imposed flow ``u = (y, 0, 0)``: particles at larger y move faster in +x.

Geometry used here (docs/theory.md section 6; defined in :mod:`sdrepro.box`, whose
``lees_edwards_offset`` and ``minimum_image`` this module re-exports):

* minimum image of ``dr = x_j - x_i``: ``n_y = round(dy/hy)``, ``dy -= n_y hy``,
  ``dx -= n_y delta``, then ``dx -= round(dx/hx) hx``;
* unwrapping: a particle that crosses ``y = hy`` upwards reappears at
  ``y - hy`` with ``x - delta``; :func:`unwrap_positions` undoes that, so the
  unwrapped path is continuous (requires each particle to move less than
  ``hy/2`` in y and less than ``hx/2`` in x between samples).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sdrepro.box import lees_edwards_offset, minimum_image

__all__ = [
    "Trajectory",
    "lees_edwards_offset",
    "minimum_image",
    "unwrap_positions",
    "pair_separations",
]


def unwrap_positions(positions, offsets, hx: float, hy: float) -> np.ndarray:
    """Continuous (unwrapped) particle paths from wrapped positions.

    Each step's y displacement is taken as its minimum image; every upward
    crossing of the cell adds ``hy`` to y and ``delta`` to x (the image layer
    above is displaced by ``delta``); x steps are then taken modulo ``hx``.

    Args:
        positions: (T, N, 2) wrapped centres [a].
        offsets: (T,) Lees–Edwards offsets [a] (wrapped or not; whole ``hx``
            shifts drop out).
        hx, hy: cell size [a].

    Returns:
        (T, N, 2) unwrapped centres [a]; sample 0 is unchanged.
    """
    pos = np.asarray(positions, dtype=np.float64)
    off = np.asarray(offsets, dtype=np.float64)
    y = pos[..., 1]
    step_y = np.diff(y, axis=0)
    crossings = -np.floor(step_y / hy + 0.5)            # +1 for an upward crossing
    n_up = np.concatenate([np.zeros((1, pos.shape[1])), np.cumsum(crossings, axis=0)])
    y_un = y + n_up * hy
    x_shift = pos[..., 0] + n_up * off[:, None]
    step_x = np.diff(x_shift, axis=0)
    step_x -= hx * np.floor(step_x / hx + 0.5)
    x_un = np.concatenate([x_shift[:1], x_shift[:1] + np.cumsum(step_x, axis=0)])
    return np.stack([x_un, y_un], axis=-1)


def pair_separations(positions, offset: float, hx: float, hy: float):
    """All ordered minimum-image separations of one configuration.

    Args:
        positions: (N, 2) centres [a].
        offset: Lees–Edwards offset [a].
        hx, hy: cell size [a].

    Returns:
        ``(i, j, dr)`` with i < j index arrays (N(N-1)/2,) and dr (M, 2) the
        minimum image of ``x_j - x_i`` [a].
    """
    x = np.asarray(positions, dtype=np.float64)
    i, j = np.triu_indices(len(x), 1)
    return i, j, minimum_image(x[j] - x[i], hx, hy, offset)


def _array(name: str, value, ndim: int, dtype=np.float64) -> np.ndarray:
    arr = np.asarray(value, dtype=dtype)
    if arr.ndim != ndim:
        raise ValueError(f"{name}: expected a {ndim}-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains nan or inf; drop or repair those samples")
    return arr


@dataclass(frozen=True)
class Trajectory:
    """A sampled run of the sheared monolayer (see the module docstring).

    Attributes:
        t: (T,) strains [-], strictly increasing.
        positions: (T, N, 2) centres [a] wrapped into the primary cell.
        hx, hy: cell size [a].
        offsets: (T,) Lees–Edwards offsets [a].
        velocities: (T, N, 2) velocities [gdot a], or None.
        eta: (T,) relative viscosity [-], or None.
    """

    t: np.ndarray
    positions: np.ndarray
    hx: float
    hy: float
    offsets: np.ndarray
    velocities: np.ndarray | None = None
    eta: np.ndarray | None = None

    @classmethod
    def from_arrays(cls, t, positions, box, offsets=None, velocities=None, eta=None) -> "Trajectory":
        """Build and validate a trajectory.

        Args:
            t: (T,) strains [-], strictly increasing.
            positions: (T, N, 2) centres [a].
            box: ``(hx, hy)`` [a], both > 0.
            offsets: (T,) offsets [a]; default ``lees_edwards_offset(t, hx, hy)``.
            velocities: optional (T, N, 2) [gdot a].
            eta: optional (T,) relative viscosity.

        Raises:
            ValueError: naming the field whose shape or values are wrong.
        """
        t = _array("t", t, 1)
        if t.size == 0:
            raise ValueError("t: needs at least one sample")
        if t.size > 1 and not np.all(np.diff(t) > 0):
            raise ValueError("t: strains must be strictly increasing (sort the samples, drop duplicates)")
        pos = _array("positions", positions, 3)
        if pos.shape[0] != t.size or pos.shape[2] != 2:
            raise ValueError(f"positions: expected shape ({t.size}, N, 2) to match t, got {pos.shape}")
        box_arr = np.asarray(box, dtype=np.float64).reshape(-1)
        if box_arr.size != 2 or not np.all(np.isfinite(box_arr)) or not np.all(box_arr > 0):
            raise ValueError(f"box: expected (hx, hy) with both > 0 [a], got {box!r}")
        hx, hy = float(box_arr[0]), float(box_arr[1])
        if offsets is None:
            off = lees_edwards_offset(t, hx, hy)
        else:
            off = _array("offsets", offsets, 1)
            if off.shape != t.shape:
                raise ValueError(f"offsets: expected shape {t.shape} to match t, got {off.shape}")
        vel = None
        if velocities is not None:
            vel = _array("velocities", velocities, 3)
            if vel.shape != pos.shape:
                raise ValueError(f"velocities: expected shape {pos.shape} like positions, got {vel.shape}")
        eta_arr = None
        if eta is not None:
            eta_arr = _array("eta", eta, 1)
            if eta_arr.shape != t.shape:
                raise ValueError(f"eta: expected shape {t.shape} to match t, got {eta_arr.shape}")
        return cls(t, pos, hx, hy, off, vel, eta_arr)

    @classmethod
    def from_npz(cls, path: str | Path) -> "Trajectory":
        """Read a trajectory ``.npz`` with the keys of the module docstring.

        Raises:
            ValueError: a required key (``t``, ``positions``, ``box``) is missing,
                or a field is malformed.
        """
        with np.load(Path(path)) as data:
            missing = [k for k in ("t", "positions", "box") if k not in data.files]
            if missing:
                raise ValueError(f"{path}: missing field(s) {missing}; the trajectory needs t, positions, box")
            get = lambda k: data[k] if k in data.files else None  # noqa: E731
            return cls.from_arrays(data["t"], data["positions"], data["box"], get("offsets"),
                                   get("velocities"), get("eta"))

    @property
    def n_samples(self) -> int:
        """Number of samples T."""
        return int(self.t.size)

    @property
    def n_particles(self) -> int:
        """Number of particles N."""
        return int(self.positions.shape[1])

    def unwrapped(self) -> np.ndarray:
        """(T, N, 2) continuous particle paths [a] (:func:`unwrap_positions`)."""
        return unwrap_positions(self.positions, self.offsets, self.hx, self.hy)

    def separation(self, i: int, j: int) -> np.ndarray:
        """(T, 2) minimum-image separation ``x_j - x_i`` [a] at every sample."""
        dr = self.positions[:, j, :] - self.positions[:, i, :]
        return minimum_image(dr, self.hx, self.hy, self.offsets)

    def index_range(self, t_start: float | None = None, t_stop: float | None = None) -> np.ndarray:
        """Indices of samples with ``t_start <= t <= t_stop`` (None: unbounded)."""
        lo = -math.inf if t_start is None else t_start
        hi = math.inf if t_stop is None else t_stop
        idx = np.flatnonzero((self.t >= lo) & (self.t <= hi))
        if idx.size == 0:
            raise ValueError(f"t_start/t_stop: no samples in [{lo}, {hi}] (trajectory covers "
                             f"[{self.t[0]}, {self.t[-1]}])")
        return idx
