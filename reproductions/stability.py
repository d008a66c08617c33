"""Reproduce paper section 3.3: figures 12 and 13 and claims S1-S5 (``make stability``).

Writes under ``results/stability/`` (or ``--out``):

* ``figure12.png`` / ``figure12.csv``: σ_r of the four modes vs gdot [1/s]
  for both rotation readings (the 4 × 4 translational reading of eqs. 15-17,
  the default, and the torque-free one), each critical rate (root-found)
  marked, the paper's ~40 s⁻¹ shown;
* ``figure13.png`` / ``figure13.csv``: the layer perturbed by the unit-norm
  eigenvector of the most unstable mode at 100 s⁻¹ (one panel per reading),
  periodic copies drawn, unperturbed centres dotted, the displacement of each
  particle drawn as an arrow;
* ``summary.json``: :func:`sdrepro.stability.stability_summary`;
* ``verdicts.json``: one verdict per claim S1-S5 (:mod:`sdrepro.validation`).

Exit status: 0 unless a claim is a ``miss`` (a documented deviation in
``reference_data/deviations.toml`` is not a failure). All physics is in
:mod:`sdrepro.stability`; this script only plots and judges.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from sdrepro import stability as st
from sdrepro.cli_stability import dumps
from sdrepro.parameters import paper_values
from sdrepro.paths import figure_dir
from sdrepro.validation import VerdictTable, atomic_write_text, judge, load_claims, load_deviations

#: Displacement scale of figure 13 [a] (the eigenvector has unit norm; the
#: paper does not state the amplitude it drew, so it is a plotting choice).
FIGURE13_AMPLITUDE = 0.3

#: Tolerances of claim S2: "real" means |Im σ| below this, "neutral" |σ| below.
S2_IMAG_TOL = 1e-12
S2_NEUTRAL_TOL = 1e-10


def verdicts(summary: dict) -> VerdictTable:
    """Verdicts on claims S1-S5 of ``reference_data/claims.toml``."""
    claims, deviations = load_claims(), load_deviations()
    table = VerdictTable("stability", meta={"lubrication_model": summary["lubrication_model"]["name"],
                                            "rotation_reading": summary["rotation_reading"]["name"]})

    def add(cid, value, **kw):
        table.add(judge(cid, value, claims=claims, deviations=deviations, **kw))

    add("S1_adjacent_layer_integral", summary["integral_over_R0"],
        reason=f"quad on the analytic integrand derivative; second method (d/dy' of eqs. 12+13) "
               f"gives {summary['integral_over_R0_check']:.10f}")
    rates = np.array(summary["shear_rates"])
    in_paper_range = rates <= 100.0
    ev = np.array(summary["eigenvalues"])[in_paper_range]
    seps = [min(abs(a - b) for i, a in enumerate(row) for b in row[i + 1:]) for row in ev]
    neutral = float(np.max(np.abs(ev[:, 0])))
    s2_ok = summary["max_imag"] <= S2_IMAG_TOL and min(seps) > 0.0 and neutral < S2_NEUTRAL_TOL
    add("S2_modes", {"max_imag": summary["max_imag"], "min_separation": float(min(seps)),
                     "neutral_max_abs": neutral}, passed=s2_ok,
        reason="4 real eigenvalues at every rate of 1..100 1/s, distinct on the grid, "
               "one neutral (uniform x translation)")
    table_text = "; ".join(
        (f"{row['rotation']}/{row['model']}={row['critical_shear_rate']:.2f}" if row["rotation"]
         else f"{row['model']}={row['critical_shear_rate']:.2f}")
        if row["status"] in ("ok", "paper") else f"{row['rotation']}/{row['model']}=n/a"
        for row in summary["sensitivity"])
    add("S3_critical_shear_rate", summary["critical_shear_rate"],
        reason=f"brentq on the least stable sigma, rotation reading "
               f"{summary['rotation_reading']['name']} (the default: eqs. 15-17 are written with "
               f"4-component vectors and a 4 x 4 R, angular positions neglected; README, stability), "
               f"lubrication {summary['lubrication_model']['name']}; sensitivity [1/s]: {table_text}")
    vec = summary["most_unstable_eigenvector_at_100"]
    add("S4_unstable_mode_shape", [round(v, 6) for v in vec], passed=st.sign_pattern_ok(vec),
        reason="(x1, y1, x2, y2), particle 1 upstream; pattern (+a, +b, -a, -b)")
    add("S5_jacobian_check", max(summary["jacobian_check"]["max"].values()),
        reason=f"max over matrix/eigenvalues/eigenvectors at 1, 40, 100 1/s, FD step 1e-4; "
               f"{summary['jacobian_method']}")
    return table


#: Line style per rotation reading in figures 12 and 13.
READING_STYLE = {"translational": "-", "torque_free": "--"}


def figure12(summary: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rates = np.array(summary["shear_rates"])
    readings = summary["readings"]
    keys = ("neutral", "y_translation", "pair_least_stable", "pair_most_stable")
    header = "shear_rate_1_per_s,gdot_star," + ",".join(
        f"sigma_{rot}_{k}" for rot in readings for k in keys)
    ev = {rot: np.array(r["eigenvalues"]) for rot, r in readings.items()}
    rows = [header] + [
        f"{g:.6g},{gs:.6g}," + ",".join(f"{v:.12g}" for rot in readings for v in ev[rot][i])
        for i, (g, gs) in enumerate(zip(rates, summary["gdot_star"]))]
    atomic_write_text(out / "figure12.csv", "\n".join(rows) + "\n")
    fig, ax = plt.subplots(figsize=(7.0, 5.2))
    markers = ["D", "+", "s", "x"]
    default = summary["rotation_reading"]["name"]
    for n, (rot, r) in enumerate(readings.items()):
        for k, label in enumerate(summary["mode_labels"]):
            ax.plot(rates, ev[rot][:, k], marker=markers[k], ms=3, lw=0.9 if rot == default else 0.7,
                    ls=READING_STYLE.get(rot, ":"), color=f"C{k}", markevery=4,
                    label=f"{label} ({rot})")
        gc = r["critical_shear_rate"]
        ax.axvline(gc, color="C3", ls=READING_STYLE.get(rot, ":"), lw=1,
                   label=f"critical, {rot}: {gc:.1f} 1/s" + (" (default)" if rot == default else ""))
    ax.axhline(0.0, color="k", lw=0.5)
    ax.axvline(st.PAPER_CRITICAL_SHEAR_RATE, color="0.5", ls=":", lw=1.5, label="paper: ~40 1/s")
    ax.set_xscale("log")
    ax.set_yscale("symlog", linthresh=0.1)
    ax.set_xlabel(r"$\dot\gamma$ [s$^{-1}$]")
    ax.set_ylabel(r"$\sigma_r$ [$\dot\gamma$]")
    ax.set_title(f"Figure 12: growth rates, both rotation readings "
                 f"({summary['lubrication_model']['name']} lubrication)", fontsize=10)
    ax.legend(fontsize=6, loc="lower right", ncol=2)
    fig.tight_layout()
    fig.savefig(out / "figure12.png", dpi=120)
    plt.close(fig)


def figure13(summary: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    R0 = summary["parameters"]["R0"]
    readings = summary["readings"]
    base = np.array([[0.0, 0.0], [R0, 0.0]])
    rows = ["reading,copy,particle,x_base,y_base,x_perturbed,y_perturbed"]
    fig, axes = plt.subplots(len(readings), 1, figsize=(8.0, 2.4 * len(readings)), squeeze=False)
    for ax, (rot, r) in zip(axes[:, 0], readings.items()):
        v = np.array(r["most_unstable_eigenvector_at_100"])
        shift = FIGURE13_AMPLITUDE * v.reshape(2, 2)
        for copy in range(-1, 3):
            for p in range(2):
                xb = base[p] + np.array([2.0 * R0 * copy, 0.0])
                xp = xb + shift[p]
                rows.append(f"{rot},{copy},{p + 1},{xb[0]:.9g},{xb[1]:.9g},{xp[0]:.9g},{xp[1]:.9g}")
                color = "C0" if p == 0 else "C1"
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
    atomic_write_text(out / "figure13.csv", "\n".join(rows) + "\n")
    fig.tight_layout()
    fig.savefig(out / "figure13.png", dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None,
                        help="output folder (default: sdrepro.paths.figure_dir('stability'))")
    parser.add_argument("--lubrication", default=st.DEFAULT_LUBRICATION,
                        choices=sorted(st.LUBRICATION_MODELS))
    parser.add_argument("--rotation", default=st.DEFAULT_ROTATION, choices=sorted(st.ROTATION_READINGS))
    parser.add_argument("--no-plot", action="store_true", help="skip the PNG files")
    args = parser.parse_args(argv)
    out = Path(args.out) if args.out else figure_dir("stability")
    summary = st.stability_summary(args.lubrication, rotation=args.rotation)
    summary["paper_parameters"] = vars(paper_values())
    atomic_write_text(out / "summary.json", dumps(summary) + "\n")
    if not args.no_plot:
        figure12(summary, out)
        figure13(summary, out)
    table = verdicts(summary)
    table.write_json(out / "verdicts.json")
    print(table.format())
    print(f"outputs in {out}/")
    return 1 if table.misses else 0


if __name__ == "__main__":
    sys.exit(main())
