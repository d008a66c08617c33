"""Figures 12 and 13 (paper section 3.3) and the Floquet figure (issue 15): tables and plots.

Pure presentation of summaries computed elsewhere: :func:`sdrepro.stability.paper_summary`
(figures 12, 13) and the Floquet protocol (:mod:`sdrepro.protocols.floquet`). The
``*_csv`` functions return the figure's data table as text (the caller writes it);
the ``plot_*`` functions write a PNG. Units: shear rates γ̇ [1/s], σ_r [γ̇] in
figure 12, σ [1/strain] in the Floquet figure, lengths [a] in figure 13.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from sdrepro.analysis.plots import plain_log_ticks
from sdrepro.stability import PAPER_CRITICAL_SHEAR_RATE

#: Displacement scale of figure 13 [a] (the eigenvector has unit norm; the
#: paper does not state the amplitude it drew, so it is a plotting choice).
FIGURE13_AMPLITUDE = 0.3

#: Line style per rotation reading in figures 12 and 13.
READING_STYLE = {"translational": "-", "torque_free": "--"}

#: Colour per N in the Floquet figure.
SIZE_COLORS = {25: "C0", 36: "C1", 81: "C2", 100: "C3"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def figure12_csv(summary: dict) -> str:
    """σ_r of the four modes per rate and rotation reading (``figure12.csv``)."""
    rates = np.array(summary["shear_rates"])
    readings = summary["readings"]
    keys = ("neutral", "y_translation", "pair_least_stable", "pair_most_stable")
    header = "shear_rate_1_per_s,gdot_star," + ",".join(
        f"sigma_{rot}_{k}" for rot in readings for k in keys)
    ev = {rot: np.array(r["eigenvalues"]) for rot, r in readings.items()}
    rows = [header] + [
        f"{g:.6g},{gs:.6g}," + ",".join(f"{v:.12g}" for rot in readings for v in ev[rot][i])
        for i, (g, gs) in enumerate(zip(rates, summary["gdot_star"]))]
    return "\n".join(rows) + "\n"


def plot_figure12(summary: dict, path: Path) -> None:
    """Figure 12: σ_r vs γ̇ for both rotation readings, critical rates marked."""
    plt = _pyplot()
    rates = np.array(summary["shear_rates"])
    readings = summary["readings"]
    ev = {rot: np.array(r["eigenvalues"]) for rot, r in readings.items()}
    fig, ax = plt.subplots(figsize=(7.0, 5.2))
    markers = ["D", "+", "s", "x"]
    default = summary["rotation_reading"]["name"]
    for rot, r in readings.items():
        for k, label in enumerate(summary["mode_labels"]):
            ax.plot(rates, ev[rot][:, k], marker=markers[k], ms=3, lw=0.9 if rot == default else 0.7,
                    ls=READING_STYLE.get(rot, ":"), color=f"C{k}", markevery=4,
                    label=f"{label} ({rot})")
        gc = r["critical_shear_rate"]
        ax.axvline(gc, color="C3", ls=READING_STYLE.get(rot, ":"), lw=1,
                   label=f"critical, {rot}: {gc:.1f} 1/s" + (" (default)" if rot == default else ""))
    ax.axhline(0.0, color="k", lw=0.5)
    ax.axvline(PAPER_CRITICAL_SHEAR_RATE, color="0.5", ls=":", lw=1.5, label="paper: ~40 1/s")
    ax.set_xscale("log")
    ax.set_yscale("symlog", linthresh=0.1)
    plain_log_ticks(ax)  # the symlog y axis is left alone
    ax.set_xlabel(r"$\dot\gamma$ [s$^{-1}$]")
    ax.set_ylabel(r"$\sigma_r$ [$\dot\gamma$]")
    ax.set_title(f"Figure 12: growth rates, both rotation readings "
                 f"({summary['lubrication_model']['name']} lubrication)", fontsize=10)
    ax.legend(fontsize=6, loc="lower right", ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def figure13_points(summary: dict) -> list[tuple[str, int, int, np.ndarray, np.ndarray]]:
    """(reading, periodic copy, particle 1|2, base centre, perturbed centre) [a] of figure 13.

    The layer perturbed by :data:`FIGURE13_AMPLITUDE` times the unit-norm
    eigenvector of the most unstable mode at 100 1/s; copies -1..2 of the
    two-particle cell (period 2 R0).
    """
    R0 = summary["parameters"]["R0"]
    base = np.array([[0.0, 0.0], [R0, 0.0]])
    out = []
    for rot, r in summary["readings"].items():
        shift = FIGURE13_AMPLITUDE * np.array(r["most_unstable_eigenvector_at_100"]).reshape(2, 2)
        for copy in range(-1, 3):
            for p in range(2):
                xb = base[p] + np.array([2.0 * R0 * copy, 0.0])
                out.append((rot, copy, p + 1, xb, xb + shift[p]))
    return out


def figure13_csv(summary: dict) -> str:
    """Base and perturbed centres of figure 13 (``figure13.csv``)."""
    rows = ["reading,copy,particle,x_base,y_base,x_perturbed,y_perturbed"]
    rows += [f"{rot},{copy},{p},{xb[0]:.9g},{xb[1]:.9g},{xp[0]:.9g},{xp[1]:.9g}"
             for rot, copy, p, xb, xp in figure13_points(summary)]
    return "\n".join(rows) + "\n"


def plot_figure13(summary: dict, path: Path) -> None:
    """Figure 13: the most unstable mode at 100 1/s, one panel per rotation reading."""
    plt = _pyplot()
    from matplotlib.patches import Circle

    R0 = summary["parameters"]["R0"]
    readings = summary["readings"]
    points = figure13_points(summary)
    fig, axes = plt.subplots(len(readings), 1, figsize=(8.0, 2.4 * len(readings)), squeeze=False)
    for ax, (rot, r) in zip(axes[:, 0], readings.items()):
        v = np.array(r["most_unstable_eigenvector_at_100"])
        for _, _, p, xb, xp in (pt for pt in points if pt[0] == rot):
            color = "C0" if p == 1 else "C1"
            ax.add_patch(Circle(tuple(xp), 1.0, fill=False, color=color, lw=1.2))
            ax.plot(*xb, "k.", ms=4)
            ax.annotate("", xy=tuple(xp), xytext=tuple(xb),
                        arrowprops=dict(arrowstyle="-|>", color=color, lw=1.2,
                                        shrinkA=0, shrinkB=0, mutation_scale=8))
        ax.set_aspect("equal")
        ax.set_xlim(-2.0 * R0 - 0.5, 5.0 * R0 + 0.5)
        ax.set_ylim(-1.8, 1.8)
        ax.set_ylabel("y [a]")
        ax.set_title(f"{rot}: sigma = {r['most_unstable_eigenvalue_at_100']:.4f}, eigenvector "
                     f"{np.round(v, 3).tolist()} x {FIGURE13_AMPLITUDE} (arrows: displacement)",
                     fontsize=8)
    axes[-1, 0].set_xlabel("x [a] (flow left to right; particle 1 blue, 2 orange)")
    fig.suptitle("Figure 13: most unstable mode at 100 1/s", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_floquet(summaries: dict, model: dict, model_rates, measured: dict, path: Path) -> None:
    """Floquet exponents [1/strain] vs γ̇ [1/s]: string model, lattice, layered FTLE, measured growth.

    ``summaries``: ``(base, n) -> sdrepro.floquet.summarise(...)``; ``model``: the string
    model per rotation reading (``sigma``, ``critical_shear_rate``) on ``model_rates``;
    ``measured``: :func:`sdrepro.protocols.floquet.measured_growth`.
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7.6, 5.4))
    for rot, ls in (("translational", "-"), ("torque_free", "--")):
        ax.plot(model_rates, model[rot]["sigma"], color="k", ls=ls, lw=1,
                label=f"string model, {rot} ({model[rot]['critical_shear_rate']:.1f} 1/s)")
    for (kind, n), s in sorted(summaries.items(), key=lambda kv: (kv[0][0], kv[0][1])):
        c = SIZE_COLORS.get(n, "C4")
        if kind == "lattice":
            ax.plot(s["rates"], s["leading_exponent"], "o-", color=c, ms=4, lw=1,
                    label=f"lattice N = {n}, in-layer (crit. {s['critical_rate']['rate']:.3g} 1/s)")
            ax.plot(s["rates"], s["sectors"]["p=0"], "^:", color=c, ms=3, lw=0.8,
                    label=f"lattice N = {n}, layer modes p = 0")
        else:
            ax.errorbar(s["rates"], s["leading_exponent"], yerr=s["error"], fmt="s", color=c, ms=6,
                        mfc="none", capsize=3, label=f"layered state N = {n}, FTLE")
    f8 = measured["figure8"]
    if f8:
        ax.plot(list(f8), list(f8.values()), "k*", ms=9, label="measured Δy_D growth, fig. 8 (N = 25)")
    for n, v in measured["figure16"].items():
        ax.plot([20.0], [v], "D", color=SIZE_COLORS.get(n, "C4"), mec="k", ms=6,
                label=f"measured Δy_D growth, fig. 16 (N = {n})")
    absent = [k for k in ("figure8", "figure16") if measured["sources"][k].startswith("absent")]
    ax.axhline(0.0, color="0.4", lw=0.6)
    ax.set_xscale("log")
    ax.set_ylim(-1.5, 1.0)
    plain_log_ticks(ax)
    ax.set_xlabel(r"$\dot\gamma$ [s$^{-1}$]")
    ax.set_ylabel(r"$\sigma$ [per strain]")
    title = "Floquet exponents of layered states (full SD) vs the string model"
    if absent:
        title += "\nmeasured growth rates absent: " + ", ".join(absent) + " not in results/"
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=6, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
