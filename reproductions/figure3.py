"""Reproduce paper figure 3: time-averaged relative viscosity vs shear rate, N = 25 (claims V1-V8).

The sequential protocol of paper section 3.1 (:mod:`sdrepro.protocols.sequential`:
rates, starts, the disorder, T_s, extension and T_e rules, gdot* = inf) and the
verdicts of :func:`sdrepro.evaluate.evaluate_viscosity`; every rule
parameter is in ``reference_data/rules.toml``. Numerics follow ``--fidelity``
(:data:`sdrepro.runs.FIDELITY`).

Outputs in ``--results DIR`` (default :func:`sdrepro.paths.results_root`) under
``figure3`` (standard) or ``figure3-<fidelity>``, or in ``--out``: ``figure3.png``
(log-log eta-bar vs gdot with error bars, the hard-sphere 95 % interval as two
dashed lines, the paper's stated values as markers), ``figure3.csv`` (one row per
rate), ``verdicts.json`` (claims V1-V8), the runs under ``runs/`` (reused when
unchanged; an interrupted script resumes: rerun the same command). ``--accuracy-cost``
and ``--accuracy-sweep`` run only :mod:`sdrepro.protocols.accuracy`. Exit status 1
when a claim misses (a documented deviation or a claim not run is not a miss).
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, busy cores
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from sdrepro import runs as rs  # noqa: E402
from sdrepro.analysis.plots import plot_viscosity_curve  # noqa: E402
from sdrepro.ensemble import load_ensemble_rule  # noqa: E402
from sdrepro.evaluate import evaluate_viscosity  # noqa: E402
from sdrepro.io import git_revision  # noqa: E402
from sdrepro.paths import figure_dir  # noqa: E402
from sdrepro.protocols import accuracy, histories as hs, sequential as sq  # noqa: E402
from sdrepro.validation import VerdictTable, load_claims  # noqa: E402

INF = math.inf


def plot(path: Path, rows: dict, title: str, table=None, spread: dict | None = None) -> None:
    plot_viscosity_curve(path, rows, title, load_claims(), table, spread,
                         load_ensemble_rule().interval_percentiles)


def finish_ensemble(ens, args) -> None:
    """The ensemble's eta-bar spread, V4's distribution and its figure (ensemble folder)."""
    spread = hs.sequential_ensemble_entries(ens)
    if not args.no_plot:
        plot(ens.folder / "figure3.png", hs.read_rows_csv(ens.history_dirs[0] / "figure3.csv"),
             f"figure 3, N = 25, fidelity {args.fidelity}, {len(ens.history_dirs)} histories",
             ens.table, spread)


def build_parser(prog: str = "figure3.py") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    p.add_argument("--fidelity", default="standard", choices=rs.FIDELITY_NAMES)
    p.add_argument("--results", default=None, help="results root (default: sdrepro.paths)")
    p.add_argument("--out", default=None, help="this figure's folder (overrides --results)")
    p.add_argument("--rates", default=None, help="comma-separated rates [1/s] (default: the level's)")
    p.add_argument("--no-hard-spheres", action="store_true", help="skip gdot* = inf")
    p.add_argument("--duration-ordered", type=float, default=None, help="T_s ordered [strain]")
    p.add_argument("--duration-disordered", type=float, default=None, help="T_s disordered [strain]")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                   help=">= 2: gdot* = inf in a second process (default: 2 where 2 cores)")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG")
    p.add_argument("--accuracy-cost", action="store_true",
                   help="only the paper-vs-standard comparison -> OUT/accuracy_cost.json")
    p.add_argument("--accuracy-sweep", action="store_true",
                   help="only the (atol, dt_max) sweep -> OUT/accuracy_sweep.json, .png")
    p.add_argument("--refine-critical", action="store_true",
                   help="insert 10..15 1/s in steps of 1 (V4 on a refined grid; folder figure3-refined)")
    hs.add_history_options(p)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    figure = "figure3-refined" if args.refine_critical else "figure3"
    try:
        rates = sq.parse_rates(args.rates, args.fidelity)
        spec = sq.SequentialSpec(args.fidelity, hs.refine_critical(rates) if args.refine_critical else rates,
                                 hard_spheres=not args.no_hard_spheres,
                                 duration_ordered=args.duration_ordered,
                                 duration_disordered=args.duration_disordered)
        ens = hs.dispatch(args, argv, script=__file__, figure=figure, extra_argv=("--jobs", "1"),
                          finish=lambda e: finish_ensemble(e, args))
    except ValueError as exc:
        print(f"figure3.py: error: {exc}", file=sys.stderr)
        return 2
    if ens is not None:
        return ens.exit_code
    spec = hs.sequential_history_spec(spec, args.history or 0)
    out = Path(args.out).resolve() if args.out else figure_dir(figure, args.fidelity, args.results)
    t0 = time.perf_counter()
    try:
        if args.accuracy_sweep:
            accuracy.accuracy_sweep(out, progress=not args.quiet)
            print(f"outputs in {out}/accuracy_sweep.json, accuracy_sweep.png")
            return 0
        if args.accuracy_cost:
            for g, r in accuracy.accuracy_vs_cost(out, progress=not args.quiet).items():
                print(f"  gdot = {g:>4s}: eta-bar paper {r['paper']['eta_mean']:.5g} "
                      f"({r['paper']['wall_s']:.0f} s), standard {r['standard']['eta_mean']:.5g} "
                      f"({r['standard']['wall_s']:.0f} s), rel. diff {r['rel_diff_eta_mean']:+.2e}, "
                      f"max sample diff {r['max_rel_sample_diff']:.2e}")
            return 0
        result = sq.run_sequential(spec, out, progress=not args.quiet, jobs=args.jobs)
    except rs.RunFailed as exc:
        print(f"figure3.py: {exc}\nfigure3.py: {exc.advice}.", file=sys.stderr)
        return 1
    rows = result.rows
    verdicts, missing = evaluate_viscosity(rows)
    meta = {"fidelity": args.fidelity, "rates": list(spec.all_rates),
            "durations": {"ordered": spec.t_s(False), "disordered": spec.t_s(True)},
            "wall_s_runs": {f"{g:g}": r["wall_s"] for g, r in rows.items()},
            "wall_s_total_runs": float(sum(r["wall_s"] for r in rows.values())),
            "wall_s_this_invocation": time.perf_counter() - t0, "git_revision": git_revision(),
            "rules": sq.rules_in_use(), "not_evaluated": missing, "history": args.history or 0,
            "seeds": [spec.seed, spec.hs_seed]}
    table = VerdictTable("figure3", verdicts, meta=meta)
    out.mkdir(parents=True, exist_ok=True)
    sq.write_rows_csv(out / "figure3.csv", rows)
    if not args.no_plot:
        plot(out / "figure3.png", rows, f"figure 3, N = 25, fidelity {args.fidelity}", table,
             None if args.history is not None else hs.stored_spread(figure, args.fidelity, args.results))
    table.write_json(out / "verdicts.json")
    for g, r in rows.items():
        print(f"  gdot = {g:>6g}: eta-bar = {r['eta_mean']:.4g} +- {r['eta_err']:.2g} "
              f"(T_e = {r['t_e']:.3g}, T_s = {r['t_s']:.3g}), disordered = {r['disordered']}")
    print(table.format())
    print(f"outputs in {out}/ (runs wall time {meta['wall_s_total_runs']:.0f} s)")
    return table.exit_code


if __name__ == "__main__":
    sys.exit(main())
