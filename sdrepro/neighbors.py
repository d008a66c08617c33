"""Neighbour pairs within a cutoff in a Lees–Edwards cell.

:func:`pairs_within` returns every unordered pair ``(i, j)``, ``i < j``, whose
minimum-image separation (:mod:`sdrepro.box`, docs/theory.md §6) is shorter
than ``cutoff``. Lengths are in sphere radii ``a``.

Algorithm: a cell list in the sheared frame. Particles are binned in rows of
height ``≥ cutoff`` along y and columns of width ``≥ cutoff`` along x. For a
particle in row ``r``, the rows ``r − 1, r, r + 1`` are searched; a row reached
across the top (bottom) boundary holds images displaced by ``+δ`` (``−δ``) in
x, so the searched columns are those overlapping ``[x − c ∓ δ, x + c ∓ δ]``.
Fewer than three rows or columns, or fewer than :data:`CELL_MIN_N`
particles, use the all-pairs loop. Both paths
use the same minimum-image kernel, so they return the same pairs.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sdrepro.box import LeesEdwardsBox, minimum_image_nb, offset_nb, wrap_nb

__all__ = ["pairs_within", "pairs_within_unchecked", "all_pairs_nb", "all_pairs_buffered_nb", "CELL_MIN_N"]

#: The cell list is used from this many particles on (and with >= 3 rows and
#: columns). Measured on this machine (cutoff 4 a, phi_a = 0.74): all pairs
#: 54 / 71 / 278 us and cells 176 / 185 / 328 us for N = 81 / 100 / 196; cells
#: win at N = 400 (868 vs 1028 us).
CELL_MIN_N = 300


@njit(cache=True)
def all_pairs_nb(pos, hx, hy, delta, cutoff):
    """Every pair ``i < j`` closer than ``cutoff`` (minimum image), in ``(i, j)`` order:
    ``(ii, jj, dr)``; :func:`all_pairs_buffered_nb` with a buffer of its own."""
    n = pos.shape[0]
    return all_pairs_buffered_nb(pos, hx, hy, delta, cutoff, np.empty((n * (n - 1) // 2, 2)))


@njit(cache=True)
def all_pairs_buffered_nb(pos, hx, hy, delta, cutoff, buf):
    """:func:`all_pairs_nb` with the minimum images of all ``N(N−1)/2`` pairs kept in ``buf``
    (at least that many rows, 2 columns; a caller's work array), so that each is made once
    (one pass over the pairs, then the list taken from ``buf``)."""
    n = pos.shape[0]
    c2 = cutoff * cutoff
    m = 0
    for i in range(n):
        for j in range(i + 1, n):
            dx, dy = minimum_image_nb(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], hx, hy, delta)
            buf[m, 0] = dx
            buf[m, 1] = dy
            m += 1
    count = 0
    for k in range(m):
        if buf[k, 0] * buf[k, 0] + buf[k, 1] * buf[k, 1] < c2:
            count += 1
    ii = np.empty(count, np.int64)
    jj = np.empty(count, np.int64)
    dr = np.empty((count, 2))
    k = 0
    m = 0
    for i in range(n):
        for j in range(i + 1, n):
            dx = buf[m, 0]
            dy = buf[m, 1]
            m += 1
            if dx * dx + dy * dy < c2:
                ii[k] = i
                jj[k] = j
                dr[k, 0] = dx
                dr[k, 1] = dy
                k += 1
    return ii, jj, dr


@njit(cache=True)
def _cell_pairs_nb(pos, hx, hy, delta, cutoff, ncx, ncy):
    n = pos.shape[0]
    wx = hx / ncx
    wy = hy / ncy
    ncell = ncx * ncy
    # bin (positions are already wrapped into [0, hx) x [0, hy))
    cell_of = np.empty(n, np.int64)
    counts = np.zeros(ncell + 1, np.int64)
    for k in range(n):
        cx = min(int(pos[k, 0] / wx), ncx - 1)
        cy = min(int(pos[k, 1] / wy), ncy - 1)
        c = cy * ncx + cx
        cell_of[k] = c
        counts[c + 1] += 1
    start = np.cumsum(counts)
    fill = start[:-1].copy()
    members = np.empty(n, np.int64)
    for k in range(n):
        c = cell_of[k]
        members[fill[c]] = k
        fill[c] += 1
    c2 = cutoff * cutoff
    cap = 16 * n + 16
    ii = np.empty(cap, np.int64)
    jj = np.empty(cap, np.int64)
    dr = np.empty((cap, 2))
    m = 0
    for i in range(n):
        cy = cell_of[i] // ncx
        xi = pos[i, 0]
        yi = pos[i, 1]
        for drow in range(-1, 2):
            row = cy + drow
            shift = 0.0
            if row >= ncy:
                row -= ncy
                shift = delta
            elif row < 0:
                row += ncy
                shift = -delta
            lo = math.floor((xi - cutoff - shift) / wx)
            hi = math.floor((xi + cutoff - shift) / wx)
            for col in range(lo, hi + 1):
                cc = col % ncx
                c = row * ncx + cc
                for t in range(start[c], start[c + 1]):
                    j = members[t]
                    if j <= i:
                        continue
                    dx, dy = minimum_image_nb(pos[j, 0] - xi, pos[j, 1] - yi, hx, hy, delta)
                    if dx * dx + dy * dy < c2:
                        if m == cap:
                            cap *= 2
                            ii2 = np.empty(cap, np.int64)
                            jj2 = np.empty(cap, np.int64)
                            dr2 = np.empty((cap, 2))
                            ii2[:m] = ii[:m]
                            jj2[:m] = jj[:m]
                            dr2[:m] = dr[:m]
                            ii, jj, dr = ii2, jj2, dr2
                        ii[m] = i
                        jj[m] = j
                        dr[m, 0] = dx
                        dr[m, 1] = dy
                        m += 1
    return ii[:m].copy(), jj[:m].copy(), dr[:m].copy()


def pairs_within(
    positions: np.ndarray, box: LeesEdwardsBox, strain: float, cutoff: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All pairs closer than ``cutoff`` (minimum image, Lees–Edwards).

    Args:
        positions: ``(N, 2)`` particle centres [a] (any cell; wrapped internally).
        box: the sheared periodic cell.
        strain: shear strain ``γ`` (sets the offset ``δ``, docs/theory.md §6).
        cutoff: centre–centre distance [a]; must satisfy
            ``0 < cutoff ≤ min(hx, hy)/2`` so that each pair has a unique
            minimum image.

    Returns:
        ``(i, j, dr)``: int64 arrays ``(M,)`` with ``i < j``, sorted by
        ``(i, j)``, and ``dr`` ``(M, 2)`` = ``x_j − x_i`` (minimum image) [a],
        with ``|dr| < cutoff``.
    """
    if not isinstance(box, LeesEdwardsBox):
        raise ValueError(f"box must be a sdrepro.box.LeesEdwardsBox; got {type(box).__name__}.")
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] != 2:
        raise ValueError(
            f"positions must have shape (N, 2) (x, y in sphere radii); got {pos.shape}."
        )
    if not np.all(np.isfinite(pos)):
        raise ValueError("positions contains NaN or inf; pass finite coordinates.")
    c = float(cutoff)
    limit = 0.5 * min(box.hx, box.hy)
    if not (math.isfinite(c) and c > 0.0):
        raise ValueError(f"cutoff must be a positive finite distance [a]; got {cutoff!r}.")
    if c > limit:
        raise ValueError(
            f"cutoff={c} exceeds min(hx, hy)/2 = {limit}: the minimum image would not be "
            "unique. Use a smaller cutoff or a larger cell."
        )
    return pairs_within_unchecked(pos, box, strain, c)


def pairs_within_unchecked(pos: np.ndarray, box: LeesEdwardsBox, strain: float, c: float):
    """:func:`pairs_within` without its argument checks, for the engine's hot path
    (float64 ``(N, 2)`` positions, a valid cutoff; the engine checks its results)."""
    delta = offset_nb(float(strain), box.hx, box.hy)
    wrapped = np.empty_like(pos)
    wrap_nb(np.ascontiguousarray(pos), box.hx, box.hy, delta, wrapped)
    ncx = int(box.hx // c)
    ncy = int(box.hy // c)
    if ncx >= 3 and ncy >= 3 and len(pos) >= CELL_MIN_N:
        i, j, dr = _cell_pairs_nb(wrapped, box.hx, box.hy, delta, c, ncx, ncy)
        order = np.lexsort((j, i))
        i, j, dr = i[order], j[order], dr[order]
    else:
        i, j, dr = all_pairs_nb(wrapped, box.hx, box.hy, delta, c)
    return i, j, dr

