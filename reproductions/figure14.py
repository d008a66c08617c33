"""Reproduce paper figure 14: eta-bar vs shear rate for N = 25, 36, 81, 100 (claims Z1-Z4).

Paper section 3.4: the N = 25 simulations "have been repeated with N = 36, 81
and 100 ... all numerical parameters were identical", supercritical rates
only for N = 25 and 36 ("for N = 81 and 100 computational costs precluded
performing simulations at supercritical shear rates"). Overlap repulsion:
gdot >= 12 for every N (:data:`REPULSION_FROM`; the figure 14 caption has
N = 36 only from 20, because the paper's N = 36 runs stayed ordered at 12 and
15 s^-1 -- ours does not, see there).

Runs (all through :mod:`sdrepro.runs`, reused when unchanged):

* N = 25: figure 3's runs (``--runs-from``, default figure 3's folder);
* N = 36: the sequential protocol of figure 3 (random start at the first
  rate), repulsion from 20 1/s;
* N = 81: sequential up to 10 1/s; N = 100: sequential up to 15 1/s (the
  highest rates at which the paper kept sliding layers, section 3.4), no
  repulsion;
* the history test of Z4: N = 36 and 100 at 10 1/s started from the 1 1/s
  final configuration (``n<N>_from1_gdot_10``); the start from 5 1/s is the
  sequential protocol's own 10 1/s run (its predecessor is 5 1/s).

Per run the numbers of :func:`figure3.analyse` (T_e by the running average,
sub-average errors, disorder by the layer order parameter with sqrt(N)
layers). Claims: Z1 eta-bar at the highest rate whose run stays ordered, for
every N; Z2 eta-bar at >= 20 1/s, N = 36; Z3 the lowest disordering rate,
N = 36; Z4 the history test.

``--fidelity quick``: N = 36 on 0.1, 1, 5, 10, 15, 20 1/s from a random start
at 0.1 1/s; N = 81 on 5, 10 and N = 100 on 1, 5, 10 1/s from a lattice start,
short runs; the history runs as above. A perfect square lattice slides
affinely (an exact steady state: every run from it gives the same eta at
every rate and never disorders), so the quick N = 81 / 100 runs check Z1's
plumbing and the ordered eta only, and their Z4 history runs cannot show the
paper's history effect. Outputs (``--out``, default ``results/figure14``):
``figure14.png``, ``figure14.csv``, ``verdicts.json``.
"""
from __future__ import annotations

import os

# One BLAS thread unless the user says otherwise (as `sdrepro` and the Makefile do): the
# matrices are small (6N <= 600) and threaded BLAS is ~5x slower for them on 2 busy cores.
# Must happen before numpy is imported.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import csv
import io
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import figure3  # noqa: E402
import figure4  # noqa: E402

from sdrepro import runs as rs  # noqa: E402
from sdrepro.analysis.evaluate import evaluate_system_size  # noqa: E402
from sdrepro.io import git_revision  # noqa: E402
from sdrepro.validation import VerdictTable, atomic_write_text  # noqa: E402

INF = math.inf
SIZES = (25, 36, 81, 100)
#: Lowest rate with overlap repulsion per N [1/s]; inf: never. The figure 14
#: caption has N = 36 from 20 s^-1 because the paper's N = 36 runs stayed
#: ordered at 12 and 15 s^-1; ours disorders at 12 s^-1 (at strain ~440 of
#: 500), and without the repulsion its pairs then overlap (gaps -6e-4 a) and
#: the run crawls (~50 s per strain unit). The repulsion is the paper's device
#: against overlaps in disordered states (section 2) and negligible while the
#: layers are ordered (gaps > 0.01, section 3.2 on D4), so N = 36 follows the
#: N = 25 rule (gdot > 10 s^-1), as does N = 100 at 12 and 15 s^-1.
REPULSION_FROM = {25: 12.0, 36: 12.0, 81: 12.0, 100: 12.0}
SEEDS = {36: 3601, 81: 8101, 100: 10001}


def plan(fidelity: str) -> dict:
    """{N: (rates, first_init)} for N = 36, 81, 100 at a fidelity level."""
    if rs.FIDELITY[fidelity].quick:
        return {36: ((0.1, 1.0, 5.0, 10.0, 15.0, 20.0), "random"), 81: ((5.0, 10.0), "lattice"),
                100: ((1.0, 5.0, 10.0), "lattice")}
    full = rs.PAPER_RATES
    return {36: (full, "random"), 81: (tuple(g for g in full if g <= 10.0), "random"),
            100: (tuple(g for g in full if g <= 15.0), "random")}


def stored_prefix(out: Path, rates, prefix: str) -> tuple:
    """The leading ``rates`` whose runs (``out/runs/<prefix>_<rate>``) are complete."""
    done = []
    for g in rates:
        if not rs.is_complete(out / "runs" / rs.rate_label(g, prefix)):
            break
        done.append(g)
    return tuple(done)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="figure14.py", description=__doc__.splitlines()[0])
    p.add_argument("--fidelity", default="standard", choices=rs.FIDELITY_NAMES)
    p.add_argument("--out", default=None,
                   help="output folder (default results/figure14[-<fidelity>])")
    p.add_argument("--runs-from", default=None, help="figure 3's output folder (N = 25 runs)")
    p.add_argument("--sizes", default="25,36,81,100", help="comma-separated N to include")
    p.add_argument("--max-rate", type=float, default=None,
                   help="stop each N's sequential protocol at this rate [1/s] (a partial "
                        "study; rerun without it to complete, finished runs are reused)")
    p.add_argument("--stored-only", action="store_true",
                   help="run nothing: each N's protocol up to its first rate without a "
                        "complete stored run (a report while long runs go on elsewhere)")
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    try:
        sizes = tuple(int(x) for x in args.sizes.split(","))
    except ValueError:
        print(f"figure14.py: error: --sizes: expected integers, got {args.sizes!r}",
              file=sys.stderr)
        return 2
    if not set(sizes) <= set(SIZES):
        print(f"figure14.py: error: --sizes: choose from {SIZES}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else figure3.default_out("figure14", args.fidelity)
    runs_from = Path(args.runs_from) if args.runs_from else figure4.default_runs_dir(args.fidelity)
    progress = not args.quiet
    results: dict[int, dict] = {}
    history: dict[tuple, object] = {}
    try:
        if 25 in sizes:
            res = figure3.run_protocol(runs_from, args.fidelity, figure3.rates_for(args.fidelity),
                                       hard_spheres=False, progress=progress)
            results[25] = res
        for n, (rates, first) in plan(args.fidelity).items():
            if n not in sizes:
                continue
            if args.max_rate is not None:
                rates = tuple(g for g in rates if g <= args.max_rate)
            if args.stored_only:
                rates = stored_prefix(out, rates, f"n{n}_gdot")
                if not rates:
                    continue
            dis = (lambda g, lim=REPULSION_FROM[n]: g >= lim)
            results[n] = figure3.run_protocol(out, args.fidelity, rates, n=n, hard_spheres=False,
                                              disordered=dis, seed=SEEDS[n], first_init=first,
                                              progress=progress, label_prefix=f"n{n}_gdot")
            if n in (36, 100) and 1.0 in results[n] and 10.0 in rates:
                src = results[n][1.0].run_dir
                label = f"n{n}_from1_gdot_10"
                if args.stored_only and not rs.is_complete(out / "runs" / label):
                    continue
                d = rs.paper_scene(10.0, args.fidelity, n=n, init="run", path=f"../{src.name}",
                                   disordered=dis(10.0), name=f"figure14-{label}")
                history[(n, 1.0)] = rs.ensure_run(d, out / "runs" / label, progress=progress)
                if 5.0 in results[n]:
                    history[(n, 5.0)] = results[n][10.0]
    except rs.RunFailed as exc:
        print(f"figure14.py: {exc}\nfigure14.py: rerun the same command to resume.",
              file=sys.stderr)
        return 1
    rows = {n: {g: figure3.analyse(r, n=n) for g, r in res.items()} for n, res in results.items()}
    hist_rows = {k: figure3.analyse(r, n=k[0]) for k, r in history.items()}
    before, before_rate = {}, {}
    for n, rr in rows.items():
        ordered = [g for g, r in rr.items() if r["ordered"]]
        if ordered:
            g0 = max(ordered)
            before[n] = rr[g0]["eta_mean"]
            before_rate[n] = (g0, any(r["disordered"] for g, r in rr.items() if g > g0))
    high36 = {g: r["eta_mean"] for g, r in rows.get(36, {}).items() if g >= 20.0}
    dis36 = {g: r["disordered"] for g, r in rows.get(36, {}).items()}
    kept36 = {g: r["ordered"] for g, r in rows.get(36, {}).items()}
    verdict_list = evaluate_system_size(
        eta_before_thickening=before or None, eta_high_n36=high36 or None,
        disorders_n36=dis36 or None, ordered_n36=kept36 or None,
        history={k: r["disordered"] for k, r in hist_rows.items()} or None,
        rate_before_thickening=before_rate or None)
    meta = {"fidelity": args.fidelity, "sizes": list(sizes), "runs_from_n25": str(runs_from),
            "highest_ordered_rate": {str(n): max((g for g, r in rr.items() if r["ordered"]),
                                                 default=None) for n, rr in rows.items()},
            "wall_s_runs": {f"N={n},gdot={g:g}": r["wall_s"] for n, rr in rows.items()
                            for g, r in rr.items()},
            "wall_s_history": {f"N={k[0]},from={k[1]:g}": r["wall_s"]
                               for k, r in hist_rows.items()},
            "wall_s_total_runs": float(sum(r["wall_s"] for rr in rows.values() for r in rr.values())
                                       + sum(r["wall_s"] for r in hist_rows.values())),
            "wall_s_this_invocation": time.perf_counter() - t0, "git_revision": git_revision()}
    table = VerdictTable("figure14", verdict_list, meta=meta)
    out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["N", "start"] + list(figure3.CSV_COLUMNS))
    for n, rr in rows.items():
        for g, r in rr.items():
            w.writerow([n, "sequential", f"{g:g}"] + [r[c] for c in figure3.CSV_COLUMNS[1:]])
    for (n, s), r in hist_rows.items():
        w.writerow([n, f"from {s:g}", "10"] + [r[c] for c in figure3.CSV_COLUMNS[1:]])
    atomic_write_text(out / "figure14.csv", buf.getvalue())
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    for (n, rr), marker in zip(rows.items(), ("o", "s", "+", "x")):
        g = np.array(sorted(rr))
        m = np.array([rr[k]["eta_mean"] for k in g])
        e = np.array([rr[k]["eta_err"] for k in g])
        ax.errorbar(g, m, yerr=np.where(np.isfinite(e), e, 0.0), fmt=marker, mfc="none",
                    capsize=2, label=f"N = {n}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(r"$\dot\gamma$ [s$^{-1}$]")
    ax.set_ylabel(r"$\bar\eta$")
    ax.set_title(f"figure 14, fidelity {args.fidelity}", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "figure14.png", dpi=150)
    plt.close(fig)
    table.write_json(out / "verdicts.json")
    print(table.format())
    print(f"outputs in {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
