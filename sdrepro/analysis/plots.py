"""Plotting helpers for the figure scripts (matplotlib; the caller owns the figure).

* :func:`plot_configuration`: a configuration with the Lees–Edwards cell
  replicated ``replicate x replicate`` times (3 x 3 as in figures 5, 7, 15),
  flow left to right, doublet members shaded;
* :func:`plot_g_of_y`: a g(y) panel (figure 4);
* :func:`plot_eta`: an eta(t) panel (figure 6), with the onset marked.

Lengths in radii a, time in strain units. Nothing here computes physics.
"""
from __future__ import annotations

import numpy as np

from sdrepro.analysis.microstructure import PairDistribution

__all__ = ["plot_configuration", "plot_g_of_y", "plot_eta"]


def plot_configuration(ax, positions, box, offset: float, shaded=(), replicate: int = 3,
                       radius: float = 1.0, title: str | None = None):
    """Draw the particles of one configuration and its periodic images.

    Image (n1, n2) of a particle at x is ``x + n1 (hx, 0) + n2 (delta, hy)``
    (the sheared lattice, REFERENCE.md section 6).

    Args:
        ax: a matplotlib Axes.
        positions: (N, 2) centres [a] in the primary cell.
        box: (hx, hy) [a].
        offset: Lees–Edwards offset delta [a].
        shaded: particle indices drawn black (doublet members); others white.
        replicate: odd number of cells per direction.
        radius: drawn radius [a].
        title: optional panel title.

    Returns:
        The list of circle patches added.
    """
    from matplotlib.patches import Circle, Polygon

    if replicate < 1 or replicate % 2 == 0:
        raise ValueError(f"replicate: must be an odd number >= 1, got {replicate}")
    hx, hy = float(box[0]), float(box[1])
    pos = np.asarray(positions, dtype=np.float64)
    shaded = set(int(k) for k in shaded)
    half = replicate // 2
    patches = []
    for n2 in range(-half, half + 1):
        for n1 in range(-half, half + 1):
            shift = np.array([n1 * hx + n2 * offset, n2 * hy])
            for k, p in enumerate(pos):
                c = Circle(tuple(p + shift), radius, facecolor="black" if k in shaded else "white",
                           edgecolor="black", linewidth=0.5)
                ax.add_patch(c)
                patches.append(c)
    # the primary (sheared) cell outline
    corners = np.array([[0.0, 0.0], [hx, 0.0], [hx + offset, hy], [offset, hy]])
    ax.add_patch(Polygon(corners, closed=True, fill=False, linestyle="--", linewidth=0.8, edgecolor="grey"))
    ext_x, ext_y = (half + 0.5) * hx + abs(offset) * half, (half + 0.5) * hy
    ax.set_xlim(hx / 2 - ext_x - radius, hx / 2 + ext_x + radius)
    ax.set_ylim(hy / 2 - ext_y - radius, hy / 2 + ext_y + radius)
    ax.set_aspect("equal")
    ax.annotate("", xy=(0.95, 1.02), xytext=(0.75, 1.02), xycoords="axes fraction",
                arrowprops=dict(arrowstyle="->"))   # flow is left to right
    ax.set_xticks([])
    ax.set_yticks([])
    if title:
        ax.set_title(title)
    return patches


def plot_g_of_y(ax, dist: PairDistribution, label: str | None = None, title: str | None = None):
    """Step plot of g(y) against y [a]."""
    line = ax.step(dist.centers, dist.g, where="mid", label=label)
    ax.set_xlabel("y")
    ax.set_ylabel("g(y)")
    ax.set_xlim(dist.edges[0], dist.edges[-1])
    if title:
        ax.set_title(title)
    return line


def plot_eta(ax, t, eta, onset: float | None = None, label: str | None = None, title: str | None = None):
    """eta(t) on a log axis, with an optional vertical line at the onset."""
    line = ax.semilogy(t, eta, linewidth=0.7, label=label)
    if onset is not None:
        ax.axvline(onset, color="grey", linestyle=":", linewidth=0.8)
    ax.set_xlabel("t")
    ax.set_ylabel(r"$\eta$")
    if title:
        ax.set_title(title)
    return line
