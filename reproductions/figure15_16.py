"""Reproduce paper section 3.4, figures 15-16: doublets, N = 25-100, 20 s^-1 (``make figure15``).

Protocol (:func:`sdrepro.protocols.onset.run_sizes`): ordered configurations from "the
highest shear rate for which the sliding layer microstructure was maintained"
(:func:`sdrepro.protocols.onset.highest_ordered_rate` on the sequential protocol's stored
runs, figure 3's for N = 25 and figure 14's for N = 36, 81, 100; the paper's: 10 s^-1
for N = 25, 81 and 15 s^-1 for N = 36, 100; ``--start-rates`` overrides; a missing start
is an error naming the make target, or, with ``--lattice-start``, a recorded lattice
start; quick fidelity: lattice starts) sheared at 20 s^-1 with the overlap repulsion on
until the onset is observed. Figure 15: the configuration at the end of the growth window
(or the last sample), doublet members shaded. Figure 16: Delta y_D(t) of the chosen pair.
Claim Z5 (:func:`sdrepro.evaluate.evaluate_doublets_all_n`): exponential growth
for every N, initial Delta y_D reported (paper: ~1e-10 for N = 25, 81, ~1e-2 for N = 36,
100); "not run" when growth holds for every N run but not all four were run (``--sizes``;
N = 81, 100 are costly).

Writes ``figure15.png``, ``figure16.png``, ``figure16.csv`` (N, t, Delta y_D),
``figure15.csv`` (N, t, particle, x, y, in_doublet) and ``verdicts.json`` under
``<results>/figure15[-<fidelity>]``.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, busy cores
os.environ.setdefault("OMP_NUM_THREADS", "1")

import sys  # noqa: E402

import numpy as np  # noqa: E402

from sdrepro.analysis import doublets as doub  # noqa: E402
from sdrepro.evaluate import evaluate_doublets_all_n  # noqa: E402
from sdrepro.protocols import histories, onset as po  # noqa: E402
from sdrepro.validation import VerdictTable, load_claims, load_deviations  # noqa: E402


def snapshot(sr: po.SizeRun):
    """(trajectory, sample index, shaded members): the end of the growth window."""
    tr = sr.pair.run.traj
    t_show = float(tr.t[-1]) if sr.fit is None else sr.fit.t_stop
    shaded = sorted(doub.doublet_members(sr.pair.found)) if sr.pair.found else \
        list(sr.pair.track.members)
    return tr, int(np.argmin(np.abs(tr.t - t_show))), shaded


def plot(sizes: dict, snap: dict, out, fidelity: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sdrepro.analysis.plots import plain_log_ticks, plot_configuration

    fig, axes = plt.subplots(1, len(sizes), figsize=(3.6 * len(sizes), 3.8), squeeze=False)
    for ax, n in zip(axes[0], sizes):
        tr, k, sh = snap[n]
        plot_configuration(ax, tr.positions[k], (tr.hx, tr.hy), float(tr.offsets[k]), shaded=sh,
                           replicate=1, title=f"N = {n}, t = {tr.t[k]:.1f}")
    fig.suptitle(f"Figure 15: 20 1/s, doublet members shaded (fidelity {fidelity})", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "figure15.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for n, sr in sizes.items():
        ax.semilogy(sr.pair.t, np.maximum(sr.pair.delta_y, 1e-300), lw=0.8,
                    label=f"N = {n} (from {sr.start.rate:g} 1/s)")
    plain_log_ticks(ax)
    ax.set_xlabel("t")
    ax.set_ylabel(r"$\Delta y_D$")
    ax.set_title(f"Figure 16: Delta y_D at 20 1/s (fidelity {fidelity})", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "figure16.png", dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = po.parser(__doc__.splitlines()[0], "figure15", internal_runs="the sizes' runs")
    p.add_argument("--sizes", default="25,36,81,100", help="comma-separated N (perfect squares)")
    p.add_argument("--start-rates", default="",
                   help="N=rate[,N=rate]: the ordered start's rate [1/s] for these N instead of "
                        "the section 3.4 rule (highest_ordered_rate), e.g. 100=10")
    args = p.parse_args(argv)
    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    bad = [n for n in sizes if n not in po.SIZE_START_RATE]
    if bad:
        p.error(f"--sizes: {bad} not among {sorted(po.SIZE_START_RATE)}; pick from those")
    try:
        forced = {int(a): float(b) for a, b in
                  (item.split("=") for item in args.start_rates.split(",") if item.strip())}
    except ValueError:
        p.error(f"--start-rates: expected N=rate[,N=rate], got {args.start_rates!r}")
    if set(forced) - set(po.SIZE_START_RATE):
        p.error(f"--start-rates: N must be among {sorted(po.SIZE_START_RATE)}")
    starts = lambda cfg: po.size_start_rates(cfg, sizes, forced)  # noqa: E731 - checked first
    if (ens := po.dispatch_histories(args, argv, __file__, starts)) is not None:
        return ens.exit_code
    clock, cfg, out = po.Clock(), po.config(args), po.output_dir(args)
    runs = po.run_sizes(cfg, sizes, forced, cluster=histories.internal_cluster(args))
    verdicts = evaluate_doublets_all_n({n: (sr.pair.t, sr.pair.delta_y) for n, sr in runs.items()},
                                       sizes=tuple(po.SIZE_START_RATE), claims=load_claims(),
                                       deviations=load_deviations())
    snap = {n: snapshot(sr) for n, sr in runs.items()}
    po.write_csv(out / "figure16.csv", ["N", "t", "delta_y_d"],
                 [(n, t, y) for n, sr in runs.items() for t, y in zip(sr.pair.t, sr.pair.delta_y)])
    po.write_csv(out / "figure15.csv", ["N", "t", "particle", "x", "y", "in_doublet"],
                 [(n, float(tr.t[k]), q, float(tr.positions[k, q, 0]), float(tr.positions[k, q, 1]),
                   int(q in sh)) for n, (tr, k, sh) in snap.items() for q in range(tr.n_particles)])
    if not args.no_plot:
        plot(runs, snap, out, args.fidelity)
    meta = {"fidelity": args.fidelity, "wall_s": clock.seconds, "sizes": sizes,
            "per_size": {str(n): sr.info() for n, sr in runs.items()}}
    table = VerdictTable("figure15_16", verdicts, meta=meta)
    return table.finish(out, f"wall {clock.seconds:.1f} s; ")


if __name__ == "__main__":
    sys.exit(po.run_main(main))
