"""Reproduce paper section 3.4, figures 15-16: doublets, N = 25-100, 20 s^-1 (``make figure15``).

Protocol (section 3.4): ordered configurations from "the highest shear rate
for which the sliding layer microstructure was maintained"
(:func:`highest_ordered_rate`; the paper's: 10 s^-1 for N = 25, 81 and
15 s^-1 for N = 36, 100) -- the sequential protocol's runs (figure 3's for N = 25,
figure 14's for N = 36, 81, 100) when they exist, else lattice starts
(:func:`_onset_common.ordered_start`; a perfect square lattice never disorders)
-- are sheared at 20 s^-1 with the overlap repulsion on, until the onset is
observed (:func:`_onset_common.supercritical`).
Figure 15: the configuration at the end of the growth window (or the last
sample), doublet members shaded. Figure 16: Delta y_D(t) of the pair chosen by
:func:`_onset_common.choose_doublet`. Claim Z5 (the rule of
:func:`sdrepro.analysis.evaluate.evaluate_system_size`, with the 5-strain
window floor :data:`_onset_common.MIN_FIT_POINTS`): exponential growth
(R^2 >= 0.95 over >= 1 decade) for every N, initial Delta y_D reported (the
paper: ~1e-10 for N = 25, 81 and ~1e-2 for N = 36, 100). The paper could not
afford supercritical runs at N = 81, 100; this script runs them (costly:
``--sizes`` selects a subset).

Writes ``figure15.png``, ``figure16.png``, ``figure16.csv`` (N, t, Delta y_D),
``figure15.csv`` (N, particle, x, y, in_doublet) and ``verdicts.json`` under
``results/figure15``.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

import _onset_common as oc  # noqa: E402
from sdrepro.analysis import doublets as _doub  # noqa: E402
from sdrepro.analysis.evaluate import MIN_GROWTH_DECADES  # noqa: E402
from sdrepro.validation import VerdictTable, judge, load_claims, load_deviations  # noqa: E402

RATE = 20.0
#: Base length [strain] of the 20 s^-1 runs for N = 81, 100 (None: the
#: :data:`_onset_common.DURATIONS` length, 300). Their disordered phase costs
#: ~10x N = 25's per strain unit and Z5 needs only the growth before the onset;
#: the paper's figure 15 instants for N = 81 and 100 are t = 118 and 41. As for
#: every supercritical run, the run is extended until the onset is observed
#: (onset + POST_ONSET, up to 2x this length).
BASE_LENGTH = {81: 150.0, 100: 150.0}
#: Shear rate of the ordered start for each N (section 3.4).
START_RATE = {25: 10.0, 36: 15.0, 81: 10.0, 100: 15.0}
#: The 20 s^-1 runs are :func:`_onset_common.supercritical`'s: the length of
#: :data:`_onset_common.DURATIONS` (300; figure 16's axis reaches ~300),
#: extended until the onset is observed at paper/standard fidelity; the
#: N = 25 run is figures 6 and 8's 20 s^-1 run.


def _first_nonzero(y) -> float:
    """The first nonzero Delta y_D sample (a layered start can have Delta y_D(0) = 0 exactly)."""
    nz = np.flatnonzero(np.asarray(y) > 0)
    return float(y[nz[0]]) if nz.size else 0.0


def highest_ordered_rate(n: int, fidelity: str) -> float:
    """The start rate for N (section 3.4: "simulations at the highest shear rate for
    which the sliding layer microstructure was maintained"): at paper/standard
    fidelity, the rate just below the order-to-disorder transition of the
    sequential protocol's stored runs (figure 3 / figure 14; the disorder rule of
    ``figure3.analyse``); with no transition among them, the highest ordered stored
    rate (e.g. 10 s^-1 for N = 100 while figure 14 ran with ``--max-rate 10``);
    with no ordered stored run, the paper's :data:`START_RATE` (10 s^-1 for
    N = 25, 81; 15 s^-1 for N = 36, 100)."""
    if oc.store.FIDELITY[fidelity].quick:
        return START_RATE[n]
    from sdrepro.protocols.sequential import analyse_run  # figure 3's per-run rule

    from sdrepro.analysis.evaluate import critical_shear_rate

    dis, kept = {}, {}
    for g in oc.store.PAPER_RATES:
        d = oc.sequential_run(n, g, fidelity)
        if not oc.store.is_complete(d):
            break
        row = analyse_run(oc.store.load_run(d), n=n)
        dis[g], kept[g] = row["disordered"], row["ordered"]
    # with no transition among the stored runs (crit = inf), every stored rate that kept
    # its layers counts (the paper's rate once the protocol reaches it)
    crit = critical_shear_rate(dis, kept)
    below = [g for g in kept if kept[g] and g < crit]
    return max(below) if below else START_RATE[n]


def main(argv: list[str] | None = None) -> int:
    p = oc.base_parser(__doc__.splitlines()[0], "figure15")
    p.add_argument("--sizes", default="25,36,81,100", help="comma-separated N (perfect squares)")
    p.add_argument("--start-rates", default="",
                   help="N=rate[,N=rate]: the ordered start's rate [1/s] for these N instead of "
                        "the section 3.4 rule (highest_ordered_rate), e.g. 100=10")
    p.add_argument("--no-plot", action="store_true")
    args = p.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    bad = [n for n in sizes if n not in START_RATE]
    if bad:
        p.error(f"--sizes: {bad} not among {sorted(START_RATE)}; pick from those")
    try:
        forced = {int(a): float(b) for a, b in
                  (item.split("=") for item in args.start_rates.split(",") if item.strip())}
    except ValueError:
        p.error(f"--start-rates: expected N=rate[,N=rate], got {args.start_rates!r}")
    if set(forced) - set(START_RATE):
        p.error(f"--start-rates: N must be among {sorted(START_RATE)}")
    clock = oc.Clock()
    (out, runs_dir), quiet = oc.output_dirs(args), not args.verbose
    out.mkdir(parents=True, exist_ok=True)
    series, info, snap, fits = {}, {}, {}, {}
    for n in sizes:
        rate0 = forced.get(n) or highest_ordered_rate(n, args.fidelity)
        start = oc.ordered_start(runs_dir, args.fidelity, rate=rate0, n=n, quiet=quiet)
        eta0 = oc.ordered_eta(start)
        base = None if oc.store.FIDELITY[args.fidelity].quick else BASE_LENGTH.get(n)
        run = oc.supercritical(runs_dir, args.fidelity, RATE, start, n=n, quiet=quiet,
                               duration=base, extend=None if base is None else True)
        onset = oc.onset_of(run, eta0)
        track, how, found = oc.choose_doublet(run.traj, onset)
        series[n] = oc.growth_series(track)
        f = oc.fit_growth(*series[n])
        t_show = float(run.traj.t[-1]) if f is None else f.t_stop
        fits[n] = f
        k = int(np.argmin(np.abs(run.traj.t - t_show)))
        shaded = sorted(_doub.doublet_members(found)) if found else list(track.members)
        snap[n] = (run.traj, k, shaded)
        info[n] = {"start": start.name, "start_rate": rate0,
                   "start_rule": "--start-rates" if n in forced else "highest_ordered_rate",
                   "eta0": eta0, "run": run.name,
                   "onset": onset, "pair": list(track.members), "how": how,
                   "doublets_found": len(found), "initial_delta_y": float(track.delta_y[0]),
                   "engine_wall_s": start.wall_s + run.wall_s,
                   "fitted_rate": None if f is None else f.rate}
    claims, deviations = load_claims(), load_deviations()
    # Z5 as in sdrepro.analysis.evaluate.evaluate_system_size, on fits with the
    # window floor of _onset_common.MIN_FIT_POINTS (round-off noise makes short
    # spurious windows)
    z5 = {n: {**(oc.fit_summary(fits[n]) or {}), "initial": float(series[n][1][0]),
              "ok": fits[n] is not None and fits[n].decades >= MIN_GROWTH_DECADES} for n in sizes}
    missing = sorted(set(START_RATE) - set(sizes))
    verdicts = [judge("Z5_doublets_all_N", z5,
                      passed=all(v["ok"] for v in z5.values()) and not missing,
                      claims=claims, deviations=deviations,
                      reason=f"exponential growth (window >= {oc.MIN_FIT_POINTS} samples, "
                             f"R^2 >= 0.95, >= {MIN_GROWTH_DECADES} decade) for every N; initial "
                             f"Delta y_D reported"
                             + "; initial Delta y_D (first nonzero sample) "
                             + ", ".join(f"N = {n}: {_first_nonzero(series[n][1]):.1e}"
                                         for n in sizes)
                             + " (paper: ~1e-10 for N = 25, 81, ~1e-2 for N = 36, 100)"
                             + (f"; not run for N = {', '.join(map(str, missing))} (--sizes), so "
                                "the claim for all N is not shown" if missing else ""))]
    oc.write_csv(out / "figure16.csv", ["N", "t", "delta_y_d"],
                 [(n, t, y) for n in sizes for t, y in zip(*series[n])])
    oc.write_csv(out / "figure15.csv", ["N", "t", "particle", "x", "y", "in_doublet"],
                 [(n, float(tr.t[k]), q, float(tr.positions[k, q, 0]), float(tr.positions[k, q, 1]),
                   int(q in sh)) for n, (tr, k, sh) in snap.items() for q in range(tr.n_particles)])
    if not args.no_plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from sdrepro.analysis.plots import plot_configuration

        fig, axes = plt.subplots(1, len(sizes), figsize=(3.6 * len(sizes), 3.8), squeeze=False)
        for ax, n in zip(axes[0], sizes):
            tr, k, sh = snap[n]
            plot_configuration(ax, tr.positions[k], (tr.hx, tr.hy), float(tr.offsets[k]), shaded=sh,
                               replicate=1, title=f"N = {n}, t = {tr.t[k]:.1f}")
        fig.suptitle(f"Figure 15: 20 1/s, doublet members shaded (fidelity {args.fidelity})",
                     fontsize=9)
        fig.tight_layout()
        fig.savefig(out / "figure15.png", dpi=110)
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(6.4, 4.6))
        for n in sizes:
            t, y = series[n]
            ax.semilogy(t, np.maximum(y, 1e-300), lw=0.8,
                        label=f"N = {n} (from {info[n]['start_rate']:g} 1/s)")
        ax.set_xlabel("t")
        ax.set_ylabel(r"$\Delta y_D$")
        ax.set_title(f"Figure 16: Delta y_D at 20 1/s (fidelity {args.fidelity})", fontsize=9)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "figure16.png", dpi=120)
        plt.close(fig)
    meta = {"fidelity": args.fidelity, "wall_s": clock.seconds, "sizes": sizes,
            "per_size": {str(n): info[n] for n in sizes}}
    table = VerdictTable("figure15_16", verdicts, meta=meta)
    table.write_json(out / "verdicts.json")
    print(table.format())
    print(f"wall {clock.seconds:.1f} s; outputs in {out}/")
    return 1 if table.misses else 0


if __name__ == "__main__":
    sys.exit(oc.run_main(main))
