"""Reproduce paper section 3.2, figure 6: onset of disorder from ordered layers (``make figure6``).

Protocol (:func:`sdrepro.protocols.onset.run_onset`): the ordered N = 25 state of figure
3's 10 s^-1 run (``make figure3`` first; quick fidelity: a lattice start;
``--lattice-start``: a lattice start when figure 3's run is missing, recorded) sheared at
12, 15, 20 and 100 s^-1 with the overlap repulsion on. Time is strain since the rate was
raised. Onset rule: :mod:`sdrepro.analysis.onset` with the thresholds of
``reference_data/rules.toml`` ``[onset]`` (eta > 2 eta_0 for >= 5 strain; back to order
below 1.5 eta_0). Claims O1-O6; O7 (10 s^-1 from a 5 s^-1 ordered start for 6000 strain
units and from a random start for 1500; quick: 300 and 150) with ``--o7 both`` (41 + 37
min at standard), else judged from the stored O7 runs when present, else "not run".

Writes ``figure6.png``, ``figure6.csv`` (rate, t, eta), ``onsets.csv`` and
``verdicts.json`` under ``<results>/figure6[-<fidelity>]``.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, busy cores
os.environ.setdefault("OMP_NUM_THREADS", "1")

import sys  # noqa: E402

import numpy as np  # noqa: E402

from sdrepro.evaluate import evaluate_onset  # noqa: E402
from sdrepro.protocols import histories, onset as po  # noqa: E402
from sdrepro.validation import VerdictTable, load_claims, load_deviations  # noqa: E402


def plot(runs: po.OnsetRuns, out, fidelity: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sdrepro.analysis.plots import plot_eta

    fig, axes = plt.subplots(4, 1, figsize=(6.4, 9.0))
    for ax, g, tag in zip(axes, po.ONSET_RATES, "abcd"):
        r, res = runs.runs[g], runs.detection[g]
        when = "not reached" if res.onset is None else f"{res.onset:.1f}"
        plot_eta(ax, r.traj.t, r.traj.eta, onset=res.onset,
                 title=f"({tag}) {g:g} 1/s: onset {when}")
        ax.axhline(res.high, color="C3", lw=0.5, ls="--")
        ax.title.set_fontsize(9)
    fig.suptitle(f"Figure 6: eta(t) from the ordered 10 1/s state (fidelity {fidelity})",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "figure6.png", dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = po.parser(__doc__.splitlines()[0], "figure6", internal_runs="the four rates")
    p.add_argument("--with-o7", action="store_true", help="also the two long O7 runs at 10 1/s")
    p.add_argument("--o7", choices=("none", "ordered", "both"), default=None,
                   help="which O7 runs to run (default: both with --with-o7, else none: O7 is "
                        "judged from stored runs when both are present)")
    args = p.parse_args(argv)
    if (ens := po.dispatch_histories(args, argv, __file__)) is not None:
        return ens.exit_code
    clock, cfg, out = po.Clock(), po.config(args), po.output_dir(args)
    onset = po.run_onset(cfg, cluster=histories.internal_cluster(args))
    start, runs, eta0 = onset.start, dict(onset.runs), onset.start.eta0
    which = args.o7 or ("both" if args.with_o7 else "none")
    o7r, o7_note = (po.run_o7(cfg, which), "") if which != "none" else po.stored_o7(cfg)
    if o7_note:
        o7_note += f"; run `{po.O7_COMMAND}` (41-78 min at standard) to judge O7"
    runs.update({f"o7_{k}": r for k, r in o7r.items()})
    o7 = {k: (r.traj.t, r.traj.eta) for k, r in o7r.items()} or None
    verdicts = evaluate_onset({g: (runs[g].traj.t, runs[g].traj.eta) for g in po.ONSET_RATES},
                              o7_runs=o7, o7_eta_ordered=eta0 if o7 else None,
                              criterion=po.rules().criterion, o7_not_run=o7_note or None,
                              eta_ordered={g: eta0 for g in po.ONSET_RATES},
                              claims=load_claims(), deviations=load_deviations())
    det = onset.detection
    po.write_csv(out / "figure6.csv", ["shear_rate_1_per_s", "t", "eta"],
                 [(g, t, e) for g in po.ONSET_RATES
                  for t, e in zip(runs[g].traj.t, runs[g].traj.eta)])
    po.write_csv(out / "onsets.csv",
                 ["shear_rate_1_per_s", "run_length", "eta0", "onset", "reorder", "eta_max"],
                 [(g, float(runs[g].traj.t[-1]), eta0, det[g].onset, det[g].reorder,
                   float(np.max(runs[g].traj.eta))) for g in po.ONSET_RATES])
    if not args.no_plot:
        plot(onset, out, args.fidelity)
    crit = po.rules().criterion
    meta = {"fidelity": args.fidelity, "wall_s": clock.seconds, "ordered_start": start.record(),
            "onset_rule": f"eta > {crit.high_factor:g} eta0 for >= {crit.min_duration:g} strain "
                          "(reference_data/rules.toml [onset])",
            "runs": {str(k): {"name": r.name, "length": float(r.traj.t[-1]),
                              "engine_wall_s": r.wall_s, "reused": r.reused}
                     for k, r in runs.items()},
            "onsets": {str(g): det[g].onset for g in po.ONSET_RATES}}
    table = VerdictTable("figure6", verdicts, meta=meta)
    return table.finish(out, f"wall {clock.seconds:.1f} s; ")


if __name__ == "__main__":
    sys.exit(po.run_main(main))
