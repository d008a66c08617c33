"""Reproduce paper section 3.3: figures 12 and 13 and claims S1-S5 (``make stability``).

Writes under ``results/stability/`` (or ``--out``):

* ``figure12.png`` / ``figure12.csv``: σ_r of the four modes vs gdot [1/s],
  the critical rate (root-found) marked, the paper's ~40 s⁻¹ shown;
* ``figure13.png`` / ``figure13.csv``: the layer perturbed by the unit-norm
  eigenvector of the most unstable mode at 100 s⁻¹, periodic copies drawn,
  unperturbed centres dotted;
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
    table = VerdictTable("stability", meta={"lubrication_model": summary["lubrication_model"]["name"]})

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
        f"{row['model']}={row['critical_shear_rate']:.2f}" if row["status"] in ("ok", "paper")
        else f"{row['model']}=n/a" for row in summary["sensitivity"])
    add("S3_critical_shear_rate", summary["critical_shear_rate"],
        reason=f"brentq on the least stable sigma, model {summary['lubrication_model']['name']}; "
               f"sensitivity [1/s]: {table_text}")
    vec = summary["most_unstable_eigenvector_at_100"]
    add("S4_unstable_mode_shape", [round(v, 6) for v in vec], passed=st.sign_pattern_ok(vec),
        reason="(x1, y1, x2, y2), particle 1 upstream; pattern (+a, +b, -a, -b)")
    add("S5_jacobian_check", max(summary["jacobian_check"]["max"].values()),
        reason=f"max over matrix/eigenvalues/eigenvectors at 1, 40, 100 1/s, FD step 1e-4; "
               f"{summary['jacobian_method']}")
    return table


def figure12(summary: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rates = np.array(summary["shear_rates"])
    ev = np.array(summary["eigenvalues"])
    header = "shear_rate_1_per_s,gdot_star," + ",".join(
        f"sigma_{k}" for k in ("neutral", "y_translation", "pair_least_stable", "pair_most_stable"))
    rows = [header] + [
        f"{g:.6g},{gs:.6g}," + ",".join(f"{v:.12g}" for v in row)
        for g, gs, row in zip(rates, summary["gdot_star"], ev)]
    atomic_write_text(out / "figure12.csv", "\n".join(rows) + "\n")
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    markers = ["D", "+", "s", "x"]
    for k, label in enumerate(summary["mode_labels"]):
        ax.plot(rates, ev[:, k], marker=markers[k], ms=3, lw=0.8, label=label, markevery=4)
    gc = summary["critical_shear_rate"]
    ax.axhline(0.0, color="k", lw=0.5)
    ax.axvline(gc, color="C3", ls="--", lw=1, label=f"critical, this model: {gc:.1f} 1/s")
    ax.axvline(st.PAPER_CRITICAL_SHEAR_RATE, color="0.5", ls=":", lw=1.5, label="paper: ~40 1/s")
    ax.set_xscale("log")
    ax.set_yscale("symlog", linthresh=0.1)
    ax.set_xlabel(r"$\dot\gamma$ [s$^{-1}$]")
    ax.set_ylabel(r"$\sigma_r$ [$\dot\gamma$]")
    ax.set_title(f"Figure 12: growth rates ({summary['lubrication_model']['name']} lubrication)",
                 fontsize=10)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(out / "figure12.png", dpi=120)
    plt.close(fig)


def figure13(summary: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle

    R0 = summary["parameters"]["R0"]
    v = np.array(summary["most_unstable_eigenvector_at_100"])
    base = np.array([[0.0, 0.0], [R0, 0.0]])
    shift = FIGURE13_AMPLITUDE * v.reshape(2, 2)
    rows = ["copy,particle,x_base,y_base,x_perturbed,y_perturbed"]
    fig, ax = plt.subplots(figsize=(8.0, 2.6))
    for copy in range(-1, 3):
        for p in range(2):
            xb = base[p] + np.array([2.0 * R0 * copy, 0.0])
            xp = xb + shift[p]
            rows.append(f"{copy},{p + 1},{xb[0]:.9g},{xb[1]:.9g},{xp[0]:.9g},{xp[1]:.9g}")
            ax.add_patch(Circle(tuple(xp), 1.0, fill=False, color="C0" if p == 0 else "C1", lw=1.2))
            ax.plot(*xb, "k.", ms=4)
    atomic_write_text(out / "figure13.csv", "\n".join(rows) + "\n")
    ax.set_aspect("equal")
    ax.set_xlim(-2.0 * R0 - 0.5, 5.0 * R0 + 0.5)
    ax.set_ylim(-1.8, 1.8)
    ax.set_xlabel("x [a]")
    ax.set_ylabel("y [a]")
    ax.set_title(f"Figure 13: most unstable mode at 100 1/s, eigenvector "
                 f"{np.round(v, 3).tolist()} x {FIGURE13_AMPLITUDE} (particle 1 blue, 2 orange)",
                 fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "figure13.png", dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="results/stability", help="output folder")
    parser.add_argument("--lubrication", default=st.DEFAULT_LUBRICATION,
                        choices=sorted(st.LUBRICATION_MODELS))
    parser.add_argument("--no-plot", action="store_true", help="skip the PNG files")
    args = parser.parse_args(argv)
    out = Path(args.out)
    summary = st.stability_summary(args.lubrication)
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
