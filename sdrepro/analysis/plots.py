"""Plotting helpers for the figure scripts (matplotlib; the caller owns the figure).

* :func:`plot_configuration`: a configuration with the Lees–Edwards cell
  replicated ``replicate x replicate`` times (3 x 3 as in figures 5, 7, 15),
  flow left to right, doublet members shaded;
* :func:`plot_g_of_y`: a g(y) panel (figure 4);
* :func:`plot_eta`: an eta(t) panel (figure 6), with the onset marked;
* :func:`plain_log_ticks`: plain numbers (0.1, 1, 10, 20) instead of powers of
  ten on a log axis, for every script's log axes;
* :func:`draw_claim_bands`: each claim's acceptance band on a panel, coloured by
  its verdict (pass / deviation / miss / not run), as in figure 3;
* :func:`draw_ensemble_spread`: the 16-84 % band and median of a quantity over an
  ensemble's histories (figure 3's eta-bar per rate, issue 14);
* :func:`plot_viscosity_curve`: figure 3 (eta-bar vs shear rate, the hard-sphere
  interval, the paper's stated values, the claim bands, the ensemble spread).

Lengths in radii a, time in strain units. Nothing here computes physics.
"""
from __future__ import annotations

import math

import numpy as np

from sdrepro.analysis.microstructure import PairDistribution

__all__ = ["plot_configuration", "plot_g_of_y", "plot_eta", "plain_log_ticks", "draw_claim_bands",
           "extents_from_claims", "draw_ensemble_spread", "plot_viscosity_curve", "VERDICT_COLORS"]

#: Fill colour of a claim band by verdict (colour-blind-safe Okabe–Ito hues; grey = not run).
VERDICT_COLORS = {"pass": "#009E73", "deviation": "#E69F00", "miss": "#D55E00", "not run": "#999999"}


def plot_configuration(ax, positions, box, offset: float, shaded=(), replicate: int = 3,
                       radius: float = 1.0, title: str | None = None):
    """Draw the particles of one configuration and its periodic images.

    Image (n1, n2) of a particle at x is ``x + n1 (hx, 0) + n2 (delta, hy)``
    (the sheared lattice, docs/theory.md section 6).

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
    plain_log_ticks(ax, "y")
    if onset is not None:
        ax.axvline(onset, color="grey", linestyle=":", linewidth=0.8)
    ax.set_xlabel("t")
    ax.set_ylabel(r"$\eta$")
    if title:
        ax.set_title(title)
    return line


def _plain(value: float, _pos=None) -> str:
    return f"{value:g}"


def plain_log_ticks(ax, axis: str = "both") -> None:
    """Label the log-scaled ``axis`` ("x", "y" or "both") of ``ax`` with plain numbers.

    Major ticks (the decades) read 0.1, 1, 10, 100 instead of 10^-1 ... 10^2. When
    the axis spans less than a decade at draw time (so that at most one decade
    is labelled), the minor ticks at 2 and 5 times a decade are labelled too
    (e.g. 4, 5, 10, 20 on an eta axis from 3 to 25). Linear axes are left alone.
    """
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    if axis not in ("x", "y", "both"):
        raise ValueError(f"axis: must be 'x', 'y' or 'both', got {axis!r}")
    for name in ("x", "y") if axis == "both" else (axis,):
        ax_obj = ax.xaxis if name == "x" else ax.yaxis
        if ax_obj.get_scale() != "log":
            continue
        ax_obj.set_major_formatter(FuncFormatter(_plain))
        lo, hi = sorted(ax.get_xlim() if name == "x" else ax.get_ylim())
        if lo > 0 and np.log10(hi / lo) < 1.5:
            ax_obj.set_minor_locator(LogLocator(base=10.0, subs=(2.0, 5.0)))
            ax_obj.set_minor_formatter(FuncFormatter(_plain))
        else:
            ax_obj.set_minor_formatter(NullFormatter())


def _verdict_items(verdicts) -> list[tuple[str, dict]]:
    """(claim id, {"band", "verdict", "value"}) from a VerdictTable, Verdicts or a verdicts.json dict."""
    if hasattr(verdicts, "verdicts") and not isinstance(verdicts, dict):
        verdicts = verdicts.verdicts
    if isinstance(verdicts, dict):
        verdicts = verdicts.get("verdicts", verdicts)
        return [(cid, dict(v)) for cid, v in verdicts.items()]
    return [(v.claim_id, {"band": v.band, "verdict": v.verdict, "value": v.value}) for v in verdicts]


def extents_from_claims(claims: dict, key: str = "gdot", on_x=()) -> dict:
    """:func:`draw_claim_bands`'s ``extents`` from the claims' own abscissae.

    A claim with ``extra[key]`` (claims.toml, e.g. ``gdot = 0.1`` or
    ``gdot = [20.0, 200.0]``) is drawn at that abscissa or over that range; the ids
    in ``on_x`` (claims whose value is itself an abscissa, e.g. a critical shear
    rate) as a strip on x. Other claims are left to the text box.
    """
    out = {}
    for cid, c in claims.items():
        x = c.extra.get(key)
        if isinstance(x, (int, float)) and not isinstance(x, bool):
            out[cid] = float(x)
        elif isinstance(x, (list, tuple)) and len(x) == 2:
            out[cid] = (float(x[0]), float(x[1]))
    for cid in on_x:
        if cid not in claims:
            raise KeyError(f"on_x: unknown claim id {cid!r}; see reference_data/claims.toml")
        out[cid] = "x"
    return out


def draw_claim_bands(ax, verdicts, extents: dict, *, point_width: float = 1.25, box_loc: str = "lower right"):
    """Draw each claim's acceptance band on ``ax``, coloured and labelled by its verdict.

    Args:
        ax: a matplotlib Axes (data coordinates: x the claim's abscissa, y its value).
        verdicts: a :class:`~sdrepro.validation.VerdictTable`, a list of
            :class:`~sdrepro.validation.Verdict`, or a ``verdicts.json`` dict.
        extents: claim id -> where its band goes:
            ``(x0, x1)``: the band is a range of y over x0..x1 (a rectangle);
            a number x: a range of y at one abscissa (a rectangle from
            x / point_width to x * point_width, for a log x axis);
            ``"x"``: the band is a range of x (a vertical strip over the panel), the
            measured value a dotted vertical line in the same colour.
            Claims without an entry (ratios, qualitative rules) or without a band
            are listed with their verdicts in a text box instead.
        point_width: half-width factor of a one-abscissa band.
        box_loc: corner of that text box: "lower right", "lower left", "upper right", "upper left".

    Returns:
        dict claim id -> the artist drawn for it (patch or the text box).

    The band is filled in :data:`VERDICT_COLORS` of the verdict, and its label
    reads "<claim> <verdict>" (the claim's short name: the id up to its first
    underscore). Nothing is computed: the verdicts come from
    :func:`sdrepro.validation.judge`.
    """
    from matplotlib.patches import Rectangle

    drawn = {}
    listed = []
    for cid, v in _verdict_items(verdicts):
        verdict = v.get("verdict", "")
        if verdict not in VERDICT_COLORS:
            raise ValueError(f"claim {cid}: unknown verdict {verdict!r} (expected one of {sorted(VERDICT_COLORS)})")
        color = VERDICT_COLORS[verdict]
        short = cid.split("_")[0]
        band = v.get("band")
        where = extents.get(cid)
        if band is None or where is None:
            value = v.get("value")
            text = f"{short} {verdict}"
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                text += f": {value:.3g}"
                if band is not None:
                    text += f" (band {float(band[0]):g}–{float(band[1]):g})"
            listed.append(text)
            continue
        lo, hi = float(band[0]), float(band[1])
        label = f"{short} {verdict}"
        style = dict(facecolor=color, alpha=0.22, edgecolor=color, linewidth=1.0,
                     hatch="//" if verdict == "not run" else None, zorder=0.5)
        if where == "x":
            patch = ax.axvspan(lo, hi, **style)
            value = v.get("value")
            if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value):
                ax.axvline(float(value), color=color, linestyle=":", linewidth=1.2, zorder=0.6)  # the measured x
            ax.text((lo * hi) ** 0.5 if ax.get_xscale() == "log" else 0.5 * (lo + hi), 0.98, label,
                    transform=ax.get_xaxis_transform(), ha="center", va="top", fontsize=7, color=color)
        else:
            if isinstance(where, (int, float)):
                x0, x1 = float(where) / point_width, float(where) * point_width
            else:
                x0, x1 = float(where[0]), float(where[1])
                if not x0 < x1:
                    raise ValueError(f"extents[{cid!r}]: need x0 < x1, got {where!r}")
            patch = Rectangle((x0, lo), x1 - x0, hi - lo, **style)
            ax.add_patch(patch)
            if isinstance(where, (int, float)):   # a one-abscissa band: label above its left edge
                ax.text(x0, hi, label, ha="left", va="bottom", fontsize=7, color=color)
            else:                                 # a range: label inside its upper right corner
                ax.text(x1, hi, label, ha="right", va="top", fontsize=7, color=color)
        drawn[cid] = patch
    ax.autoscale_view()  # add_patch extends the data limits but does not rescale
    if listed:
        corners = {"lower right": (0.98, 0.02, "right", "bottom"), "lower left": (0.02, 0.02, "left", "bottom"),
                   "upper right": (0.98, 0.98, "right", "top"), "upper left": (0.02, 0.98, "left", "top")}
        if box_loc not in corners:
            raise ValueError(f"box_loc: must be one of {sorted(corners)}, got {box_loc!r}")
        bx, by, ha, va = corners[box_loc]
        drawn["_listed"] = ax.text(bx, by, "\n".join(listed), transform=ax.transAxes,
                                   ha=ha, va=va, fontsize=7,
                                   bbox=dict(boxstyle="round", facecolor="white", alpha=0.8, edgecolor="0.7"))
    return drawn


def save_figure(fig, path, dpi: int = 150) -> None:
    """Lay out, write and close a figure (the end of every figure function)."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def draw_ensemble_spread(ax, spread: dict, percentiles=(16.0, 84.0), *, color: str = "C0",
                         label: str | None = None):
    """Shade the ``percentiles`` band of a quantity over histories and draw its median.

    Args:
        spread: abscissa -> the values of the histories there (non-finite ones dropped;
            an abscissa with none is skipped).
        percentiles: the band's percentiles (``reference_data/ensemble.toml``'s interval).

    Returns the (fill, line) artists, or None when nothing is finite.
    """
    xs, lo, med, hi = [], [], [], []
    for x in sorted(spread):
        v = np.asarray([y for y in spread[x] if y is not None and math.isfinite(y)], dtype=float)
        if v.size:
            xs.append(float(x))
            a, b = np.percentile(v, percentiles)
            lo.append(a), hi.append(b), med.append(float(np.median(v)))
    if not xs:
        return None
    n = max(len(v) for v in spread.values())
    label = label or (f"ensemble of {n} histories: median, "
                      f"{percentiles[0]:g}-{percentiles[1]:g} %")
    fill = ax.fill_between(xs, lo, hi, color=color, alpha=0.25, linewidth=0, zorder=0.8)
    line, = ax.plot(xs, med, "-", color=color, linewidth=1.0, label=label, zorder=0.9)
    return fill, line


def plot_viscosity_curve(path, rows: dict, title: str, claims: dict, table=None,
                         spread: dict | None = None, percentiles=(16.0, 84.0)) -> None:
    """Figure 3 as a PNG: eta-bar vs gdot (log-log) with error bars, the gdot* = inf
    95 % interval (dashed), the paper's stated values of claims V1, V2, V3, V6 (red
    crosses), each claim's band coloured by its verdict (``table``: a VerdictTable or
    a verdicts.json dict, ensemble ones included) and, with ``spread`` (rate -> eta-bar
    of each history), the ensemble's band (:func:`draw_ensemble_spread`).

    ``rows``: rate [1/s] (inf: hard spheres) -> {"eta_mean", "eta_err"}; empty with an
    ensemble-only plot.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    c = claims
    pm = [(c["V1_eta_0p1"].extra["gdot"], c["V1_eta_0p1"].paper),
          (c["V2_eta_1"].extra["gdot"], c["V2_eta_1"].paper)]
    pm += [(g, c["V3_eta_plateau"].paper) for g in (2.0, 5.0, 10.0)]
    pm += [(g, c["V6_eta_high"].paper) for g in (20.0, 30.0, 50.0, 100.0, 200.0)]
    fig, ax = plt.subplots(figsize=(7.2, 4.2))
    g = np.array([k for k in rows if k != math.inf])
    if g.size:
        e = np.array([rows[k]["eta_err"] for k in g], dtype=float)
        ax.errorbar(g, [rows[k]["eta_mean"] for k in g], yerr=np.where(np.isfinite(e), e, 0.0),
                    fmt="s", mfc="none", color="k", capsize=2, label="sdrepro (history 0)"
                    if spread else "sdrepro")
    if math.inf in rows:
        hs, err = rows[math.inf]["eta_mean"], rows[math.inf]["eta_err"]
        err = err if math.isfinite(err) else 0.0
        for y in (hs - 1.96 * err, hs + 1.96 * err):
            ax.axhline(y, color="k", linestyle="--", linewidth=0.8)
        ax.plot([], [], "k--", linewidth=0.8, label=r"$\dot\gamma^*=\infty$ (95% interval)")
    if spread:
        draw_ensemble_spread(ax, {x: v for x, v in spread.items() if math.isfinite(x)}, percentiles)
    ax.plot([p[0] for p in pm], [p[1] for p in pm], "r+", markersize=9, label="paper (stated)")
    ax.set(xscale="log", yscale="log", xlabel=r"$\dot\gamma$ [s$^{-1}$]", ylabel=r"$\bar\eta$")
    if table is not None:
        draw_claim_bands(ax, table, extents_from_claims(claims, on_x=("V4_critical_shear_rate_N25",)))
    plain_log_ticks(ax)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    save_figure(fig, path, dpi=150)
