"""Lees–Edwards (sheared periodic) geometry of the monolayer cell.

Conventions (docs/theory.md §6; paper §2, figure 2):

* Lengths in sphere radii ``a``. The cell is ``hx × hy`` in the (x, y) plane;
  flow along x, gradient along y, imposed flow ``u∞ = (y, 0, 0)``.
* At strain ``γ`` the image layer at ``+hy`` is shifted in x by
  ``δ = γ·hy``. Because shifting by a whole ``hx`` gives the same lattice,
  :meth:`LeesEdwardsBox.offset` returns ``δ`` wrapped into ``[−hx/2, hx/2)``
  (the least skewed lattice); ``δ`` and ``δ ± hx`` give identical results in
  every function here.
* Lattice vectors: ``ℓ₁ = (hx, 0)``, ``ℓ₂ = (δ, hy)``.

The minimum-image rule is the one of docs/theory.md §6:
``n_y = round(Δy/hy); Δy −= n_y·hy; Δx −= n_y·δ; Δx −= round(Δx/hx)·hx``
(``round`` is ``floor(· + 1/2)``, so components land in ``[−h/2, h/2)``).
It returns the shortest image whenever one shorter than ``min(hx, hy)/2``
exists, which is all that pair searches with ``cutoff ≤ min(hx, hy)/2`` need
(:func:`sdrepro.neighbors.pairs_within` enforces that bound). For longer
separations in a strongly skewed cell it returns a lattice-equivalent vector
with ``|Δx| ≤ hx/2, |Δy| ≤ hy/2`` that need not be the globally shortest one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

__all__ = ["LeesEdwardsBox", "lees_edwards_offset", "minimum_image", "minimum_image_nb", "wrap_nb", "offset_nb"]


def lees_edwards_offset(strain, hx: float, hy: float):
    """Lees–Edwards offset ``δ = strain·hy`` wrapped into ``[−hx/2, hx/2)`` [a] (docs/theory.md §6).

    The one definition of the offset; :func:`offset_nb` is its numba kernel (the same
    operations). Vectorised: ``strain`` a scalar (returns a float) or an array of strains.

    Args:
        strain: accumulated shear strain(s) γ [-].
        hx, hy: cell lengths [a].
    """
    s = np.asarray(strain, dtype=np.float64) * hy
    d = s - hx * np.floor(s / hx + 0.5)
    return float(d) if d.ndim == 0 else d


def minimum_image(dr, hx: float, hy: float, delta) -> np.ndarray:
    """Lees–Edwards minimum image of separations ``dr = x_j − x_i`` (docs/theory.md §6), vectorised.

    ``n_y = round(dy/hy)``, ``dy −= n_y hy``, ``dx −= n_y δ``, then ``dx −= round(dx/hx) hx``:
    the operations of :func:`minimum_image_nb`, with ``delta`` a scalar or broadcastable to
    ``dr.shape[:-1]`` (one offset per sample of a trajectory).

    Args:
        dr: (..., 2) separations [a].
        hx, hy: cell size [a].
        delta: offset [a].

    Returns:
        (..., 2) minimum-image separations [a], components in ``[−h/2, h/2)``.
    """
    dr = np.asarray(dr, dtype=np.float64)
    delta = np.asarray(delta, dtype=np.float64)
    dx = dr[..., 0]
    dy = dr[..., 1]
    ny = np.floor(dy / hy + 0.5)
    dy = dy - ny * hy
    dx = dx - ny * delta
    dx = dx - hx * np.floor(dx / hx + 0.5)
    return np.stack([dx, dy], axis=-1)


@njit(cache=True)
def offset_nb(strain, hx, hy):
    """Lees–Edwards offset ``δ = strain·hy`` wrapped into ``[−hx/2, hx/2)`` [a]."""
    s = strain * hy
    return s - hx * math.floor(s / hx + 0.5)


@njit(cache=True)
def minimum_image_nb(dx, dy, hx, hy, delta):
    """Minimum-image separation of one pair (docs/theory.md §6).

    Args:
        dx, dy: separation ``x_j − x_i`` [a].
        hx, hy: cell size [a].
        delta: Lees–Edwards offset of the layer at ``+hy`` [a].

    Returns:
        ``(dx, dy)`` of the minimum image [a].
    """
    ny = math.floor(dy / hy + 0.5)
    dy = dy - ny * hy
    dx = dx - ny * delta
    dx = dx - hx * math.floor(dx / hx + 0.5)
    return dx, dy


@njit(cache=True)
def _minimum_image_array_nb(dr, hx, hy, delta, out):
    for k in range(dr.shape[0]):
        x, y = minimum_image_nb(dr[k, 0], dr[k, 1], hx, hy, delta)
        out[k, 0] = x
        out[k, 1] = y


@njit(cache=True)
def wrap_nb(positions, hx, hy, delta, out):
    """Map positions into the primary cell ``[0, hx) × [0, hy)``.

    Crossing the top (bottom) boundary moves x by ``−δ`` (``+δ``) per layer
    crossed, so every image keeps its place in the sheared lattice.

    Args:
        positions: ``(N, 2)`` centres [a].
        hx, hy: cell size [a].
        delta: Lees–Edwards offset [a].
        out: ``(N, 2)`` output array (may be ``positions`` itself).
    """
    for k in range(positions.shape[0]):
        x = positions[k, 0]
        y = positions[k, 1]
        ny = math.floor(y / hy)
        y = y - ny * hy
        x = x - ny * delta
        x = x - hx * math.floor(x / hx)
        # floor can leave y == hy (or x == hx) after rounding of tiny negatives
        if y >= hy:
            y -= hy
            x -= delta
            x = x - hx * math.floor(x / hx)
        if x >= hx:
            x -= hx
        out[k, 0] = x
        out[k, 1] = y


def _as_xy(a: object, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim < 1 or arr.shape[-1] != 2:
        raise ValueError(
            f"{name} must have shape (..., 2) (in-plane x, y in sphere radii); got shape "
            f"{arr.shape}. Drop the z column for a monolayer."
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or inf; pass finite coordinates.")
    return arr


@dataclass(frozen=True)
class LeesEdwardsBox:
    """Sheared periodic cell of size ``hx × hy`` [a].

    Attributes:
        hx: cell length along the flow direction x [a]; positive, finite.
        hy: cell length along the gradient direction y [a]; positive, finite.

    Example:
        >>> box = LeesEdwardsBox(10.0, 10.0)
        >>> box.offset(0.3)
        3.0
    """

    hx: float
    hy: float

    def __post_init__(self) -> None:
        for name in ("hx", "hy"):
            value = getattr(self, name)
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"{name} must be a positive finite number [a]; got {value!r}.")
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"{name} must be a positive finite number [a]; got {value!r}.")
            object.__setattr__(self, name, v)

    def offset(self, strain: float) -> float:
        """Lees–Edwards offset ``δ`` [a] at ``strain``, wrapped into ``[−hx/2, hx/2)``.

        Args:
            strain: accumulated shear strain ``γ`` (dimensionless).
        """
        s = float(strain)
        if not math.isfinite(s):
            raise ValueError(f"strain must be finite; got {strain!r}.")
        return float(offset_nb(s, self.hx, self.hy))

    def minimum_image(self, dr: np.ndarray, strain: float) -> np.ndarray:
        """Minimum-image separations (docs/theory.md §6); vectorised.

        Args:
            dr: ``(..., 2)`` separations ``x_j − x_i`` [a].
            strain: shear strain ``γ``.

        Returns:
            ``(..., 2)`` array of minimum-image separations [a] (a new array).
        """
        return self._apply(_minimum_image_array_nb, _as_xy(dr, "dr"), strain)

    def wrap(self, positions: np.ndarray, strain: float) -> np.ndarray:
        """Positions mapped into ``[0, hx) × [0, hy)`` with Lees–Edwards shifts.

        Args:
            positions: ``(..., 2)`` centres [a].
            strain: shear strain ``γ``.

        Returns:
            ``(..., 2)`` wrapped positions [a] (a new array; the input is unchanged).
        """
        return self._apply(wrap_nb, _as_xy(positions, "positions"), strain)

    def _apply(self, kernel, arr: np.ndarray, strain: float) -> np.ndarray:
        """``kernel(flat, hx, hy, delta, out)`` over the rows of ``arr`` (..., 2); a new array."""
        delta = self.offset(strain)
        flat = np.ascontiguousarray(arr.reshape(-1, 2))
        out = np.empty_like(flat)
        kernel(flat, self.hx, self.hy, delta, out)
        return out.reshape(arr.shape)

    @property
    def area(self) -> float:
        """Cell area ``hx·hy`` [a²]."""
        return self.hx * self.hy
