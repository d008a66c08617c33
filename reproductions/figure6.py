"""Reproduce paper section 3.2, figure 6: onset of disorder from ordered layers (``make figure6``).

Protocol (section 3.2): the ordered N = 25 configuration of a 10 s^-1 run
(figure 3's run ``results/figure3/runs/gdot_10`` when it is complete, else a
lattice start run for the fidelity's length, :mod:`_onset_common`) is sheared
at 12, 15, 20 and 100 s^-1 with the overlap repulsion on
(:func:`sdrepro.runs.paper_scene`). Time is strain since the rate was raised.

Onset rule (:mod:`sdrepro.analysis.onset`, stated there and tested in
``tests/test_analysis_onset.py``): eta_0 = time-averaged eta of the ordered
10 s^-1 start after T_e = 2; the onset is the start of the first period with
eta > 2 eta_0 lasting >= 5 strain units (hysteresis: back to order below
1.5 eta_0). Claims O1-O6; with ``--with-o7`` also O7 (10 s^-1 from a 5 s^-1
ordered start for 6000 strain units, and from a random start for 1500; at
``quick`` fidelity 300 and 150).

Writes ``figure6.png`` (four eta(t) panels), ``figure6.csv`` (rate, t, eta),
``onsets.csv`` and ``verdicts.json`` (VerdictTable; wall time, fidelity,
runs in meta) under ``results/figure6``.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

import _onset_common as oc  # noqa: E402
from sdrepro import runs as store  # noqa: E402
from sdrepro.analysis import onset as _onset  # noqa: E402
from sdrepro.analysis.evaluate import evaluate_onset  # noqa: E402
from sdrepro.validation import VerdictTable, load_claims, load_deviations  # noqa: E402

RATES = (12.0, 15.0, 20.0, 100.0)
#: O7 run lengths [strain] (section 3.2: 6000 from the 5 s^-1 start, 1500 from random).
O7_DURATIONS = {"paper": (6000.0, 1500.0), "standard": (6000.0, 1500.0), "quick": (300.0, 150.0)}
#: Random start of O7 (seed fixed for reproducibility).
O7_SEED = 1997


def o7_runs(runs: Path, fidelity: str, quiet: bool = True, which: str = "both") -> dict:
    """The O7 runs at 10 s^-1: ``{"ordered_start": RunData, "random_start": RunData}``
    (``which = "ordered"``: the first only; the random start at 10 s^-1 without the
    overlap repulsion costs ~16 s per strain unit on 2 cores while it stays jammed)."""
    long_ordered, long_random = O7_DURATIONS[fidelity]
    start5 = oc.ordered_start(runs, fidelity, rate=5.0, quiet=quiet)
    name = f"n25_gdot_10_o7_from_{start5.name}"
    ordered = oc.ensure(runs, name, store.paper_scene(
        10.0, fidelity, init="run", path=str(start5.path.resolve()), duration=long_ordered,
        name=name),
        quiet)
    if which == "ordered":
        return {"ordered_start": ordered}
    # random start with the overlap repulsion on. The paper's rate rule has none at
    # 10 s^-1, but without it our random start jams with overlapping pairs (gaps down
    # to -3.6e-4 a, eta 150-200) at 12-55 s per strain unit; the repulsion is the
    # paper's device against overlaps in disordered states (section 2) and negligible
    # once the layers form (gaps > 0.01, section 3.2 on D4), so it is on here, as for
    # every disordered-regime run, with the disordered numerics.
    name = f"n25_gdot_10_o7_random_repulsion_{fidelity}"
    random = oc.ensure(runs, name, store.paper_scene(
        10.0, fidelity, init="random", seed=O7_SEED, duration=long_random, name=name,
        disordered=True), quiet)
    return {"ordered_start": ordered, "random_start": random}


def plot(runs: dict, results: dict, out: Path, fidelity: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sdrepro.analysis.plots import plot_eta

    fig, axes = plt.subplots(4, 1, figsize=(6.4, 9.0))
    for ax, g, tag in zip(axes, RATES, "abcd"):
        r = runs[g]
        res = results[g]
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
    p = oc.base_parser(__doc__.splitlines()[0], "figure6")
    p.add_argument("--with-o7", action="store_true", help="also the two long O7 runs at 10 1/s")
    p.add_argument("--o7", choices=("none", "ordered", "both"), default=None,
                   help="which O7 runs (default: both with --with-o7, else none)")
    p.add_argument("--no-plot", action="store_true")
    args = p.parse_args(argv)
    clock = oc.Clock()
    (out, runs_dir), quiet = oc.output_dirs(args), not args.verbose
    out.mkdir(parents=True, exist_ok=True)
    start = oc.ordered_start(runs_dir, args.fidelity, quiet=quiet)
    eta0 = oc.ordered_eta(start)
    runs = {g: oc.supercritical(runs_dir, args.fidelity, g, start, quiet=quiet) for g in RATES}
    crit = _onset.OnsetCriterion()
    results = {g: _onset.detect_onset(r.traj.t, r.traj.eta, crit, eta_ordered=eta0)
               for g, r in runs.items()}
    claims, deviations = load_claims(), load_deviations()
    o7 = None
    which = args.o7 or ("both" if args.with_o7 else "none")
    if which != "none":
        o7r = o7_runs(runs_dir, args.fidelity, quiet, which=which)
        o7 = {k: (r.traj.t, r.traj.eta) for k, r in o7r.items()}
        runs.update({f"o7_{k}": r for k, r in o7r.items()})
    verdicts = evaluate_onset({g: (runs[g].traj.t, runs[g].traj.eta) for g in RATES}, o7_runs=o7,
                              o7_eta_ordered=eta0 if o7 else None, criterion=crit,
                              eta_ordered={g: eta0 for g in RATES}, claims=claims,
                              deviations=deviations)
    oc.write_csv(out / "figure6.csv", ["shear_rate_1_per_s", "t", "eta"],
                 [(g, t, e) for g in RATES for t, e in zip(runs[g].traj.t, runs[g].traj.eta)])
    oc.write_csv(out / "onsets.csv",
                 ["shear_rate_1_per_s", "run_length", "eta0", "onset", "reorder", "eta_max"],
                 [(g, float(runs[g].traj.t[-1]), eta0, results[g].onset, results[g].reorder,
                   float(np.max(runs[g].traj.eta))) for g in RATES])
    if not args.no_plot:
        plot(runs, results, out, args.fidelity)
    meta = {"fidelity": args.fidelity, "wall_s": clock.seconds,
            "ordered_start": {"run": start.name, "eta0": eta0, "length": float(start.traj.t[-1])},
            "onset_rule": "eta > 2 eta0 for >= 5 strain (analysis.onset.OnsetCriterion defaults)",
            "runs": {str(k): {"name": r.name, "length": float(r.traj.t[-1]),
                              "engine_wall_s": r.wall_s, "reused": r.reused}
                     for k, r in runs.items()},
            "onsets": {str(g): results[g].onset for g in RATES}}
    table = VerdictTable("figure6", verdicts, meta=meta)
    table.write_json(out / "verdicts.json")
    print(table.format())
    print(f"wall {clock.seconds:.1f} s; outputs in {out}/")
    return 1 if table.misses else 0


if __name__ == "__main__":
    sys.exit(oc.run_main(main))
