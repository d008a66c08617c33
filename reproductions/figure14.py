"""Reproduce paper figure 14: eta-bar vs shear rate for N = 25, 36, 81, 100 (claims Z1-Z4).

The system-size protocol of paper section 3.4 (:mod:`sdrepro.protocols.system_size`:
N = 25 from figure 3's runs in ``--runs-from``, N = 36 on every rate, N = 81 up to
10 and N = 100 up to 15 s^-1, repulsion from ``[system_size.repulsion_from]``, the
history runs of Z4) and the verdicts of
:func:`sdrepro.evaluate.evaluate_size_study`: Z1 eta-bar at the highest
rate whose run stays ordered, every N; Z2 eta-bar at >= 20 s^-1, N = 36; Z3 the
critical rate, N = 36; Z4 the history test. A claim whose runs are not in the run
set (Z1 without N = 81 and 100, the default ``make figure14`` sizes) is "not run".

Outputs (``--results DIR`` / ``figure14[-<fidelity>]``, or ``--out``):
``figure14.png``, ``figure14.csv``, ``verdicts.json``. Exit status 1 when a claim
misses.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, busy cores
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from sdrepro import runs as rs  # noqa: E402
from sdrepro.evaluate import evaluate_size_study  # noqa: E402
from sdrepro.io import git_revision  # noqa: E402
from sdrepro.paths import figure_dir  # noqa: E402
from sdrepro.protocols import histories as hs, sequential as sq, system_size as zs  # noqa: E402
from sdrepro.validation import VerdictTable  # noqa: E402


def plot(path: Path, rows: dict, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sdrepro.analysis.plots import plain_log_ticks

    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    for (n, rr), marker in zip(rows.items(), ("o", "s", "+", "x")):
        g = np.array(sorted(rr))
        e = np.array([rr[k]["eta_err"] for k in g])
        ax.errorbar(g, [rr[k]["eta_mean"] for k in g], yerr=np.where(np.isfinite(e), e, 0.0),
                    fmt=marker, mfc="none", capsize=2, label=f"N = {n}")
    ax.set(xscale="log", yscale="log", xlabel=r"$\dot\gamma$ [s$^{-1}$]", ylabel=r"$\bar\eta$")
    plain_log_ticks(ax)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="figure14.py", description=__doc__.splitlines()[0])
    p.add_argument("--fidelity", default="standard", choices=rs.FIDELITY_NAMES)
    p.add_argument("--results", default=None, help="results root (default: sdrepro.paths)")
    p.add_argument("--out", default=None, help="this figure's folder (overrides --results)")
    p.add_argument("--runs-from", default=None, help="figure 3's folder (N = 25 runs)")
    p.add_argument("--sizes", default="25,36,81,100", help="comma-separated N to include")
    p.add_argument("--max-rate", type=float, default=None,
                   help="stop each N's sequence at this rate [1/s] (a partial study; rerun "
                        "without it to complete, finished runs are reused)")
    p.add_argument("--stored-only", action="store_true",
                   help="run nothing: each N's sequence up to its first rate without a "
                        "complete stored run (a report while long runs go on elsewhere)")
    p.add_argument("--quiet", action="store_true")
    hs.add_history_options(p, internal_runs="the sizes' sequences")
    args = p.parse_args(argv)
    z3 = lambda e: hs.add_critical_distribution(  # noqa: E731 - Z3 over the histories
        e, "Z3_critical_N36", [hs.size_study_disorder(h / "figure14.csv") for h in e.history_dirs])
    if (ens := hs.dispatch_or_exit(args, argv, __file__, "figure14", finish=z3)) is not None:
        return ens.exit_code
    t0 = time.perf_counter()
    try:
        spec = zs.SystemSizeSpec(args.fidelity, zs.parse_sizes(args.sizes), args.max_rate,
                                 args.stored_only, args.history or 0)
    except ValueError as exc:
        print(f"figure14.py: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out).resolve() if args.out else figure_dir("figure14", args.fidelity, args.results)
    runs_from = hs.figure3_runs(args)
    try:
        res = zs.run_system_size(spec, out, runs_from, progress=not args.quiet,
                                 cluster=hs.internal_cluster(args))
    except rs.RunFailed as exc:
        print(f"figure14.py: {exc}\nfigure14.py: {exc.advice}.",
              file=sys.stderr)
        return 1
    rows, hist_rows = res.rows, res.history_rows
    meta = {"fidelity": args.fidelity, "sizes": list(spec.sizes), "runs_from_n25": str(runs_from),
            "highest_ordered_rate": {str(n): max((g for g, r in rr.items() if r["ordered"]),
                                                 default=None) for n, rr in rows.items()},
            "wall_s_runs": {f"N={n},gdot={g:g}": r["wall_s"] for n, rr in rows.items()
                            for g, r in rr.items()},
            "wall_s_history": {f"N={k[0]},from={k[1]:g}": r["wall_s"]
                               for k, r in hist_rows.items()},
            "wall_s_total_runs": float(sum(r["wall_s"] for rr in rows.values() for r in rr.values())
                                       + sum(r["wall_s"] for r in hist_rows.values())),
            "wall_s_this_invocation": time.perf_counter() - t0, "git_revision": git_revision()}
    table = VerdictTable("figure14", evaluate_size_study(rows, hist_rows), meta=meta)
    out.mkdir(parents=True, exist_ok=True)
    table_rows = {(n, "sequential", g): r for n, rr in rows.items() for g, r in rr.items()}
    table_rows.update({(n, f"from {s:g}", 10.0): r for (n, s), r in hist_rows.items()})
    sq.write_rows_csv(out / "figure14.csv", table_rows, lead=("N", "start"),
                      lead_values=lambda k: (k[0], k[1], f"{k[2]:g}"))
    plot(out / "figure14.png", rows, f"figure 14, fidelity {args.fidelity}")
    return table.finish(out)


if __name__ == "__main__":
    sys.exit(main())
