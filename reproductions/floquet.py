"""Floquet exponents of layered states beside the string model and the simulations (``make floquet``).

Beyond the paper (issue 15): the sheared square lattice of N = 25, 36, 81, 100
(monodromy over one period, :func:`sdrepro.floquet.lattice_floquet`) and a
layered state relaxed at the rate under study (finite-time Lyapunov exponent,
:func:`sdrepro.floquet.layered_ftle`), with the simulations' full SD model.
The protocol is :func:`sdrepro.protocols.floquet.run_floquet`, the verdicts
:func:`sdrepro.evaluate_stability.floquet_verdicts`, the figure
:func:`sdrepro.analysis.stability_plots.plot_floquet`.

Writes under ``results/floquet/`` (:func:`sdrepro.paths.figure_dir`):

* ``floquet.png``: σ [1/strain] vs γ̇ [1/s]: the string model of section 3.3
  (least stable pair mode, both rotation readings), the lattice's leading
  in-layer exponent and its layer-mode sector (p = 0) per N, the layered
  state's FTLE with its error, and the measured Δy_D growth rates of
  figures 8 (N = 25) and 16 (20 1/s, each N) read from ``results/`` (marked
  absent when those results are not there; never retyped);
* ``floquet.csv`` (one row per base, N, rate) and ``floquet.json`` (all of it,
  the ``sdrepro floquet --json`` summaries per base and N, the measured rates
  and where they came from, the cost);
* ``verdicts.json``: the extension claims X1-X3 of ``reference_data/claims.toml``
  (not the paper's).

Every finished point is cached in ``results/floquet/points/`` (atomic JSON),
so an interrupted run resumes; points run in ``--jobs`` processes.
"""
from __future__ import annotations

import argparse
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

from sdrepro.analysis.stability_plots import plot_floquet  # noqa: E402
from sdrepro.cli_stability import dumps  # noqa: E402
from sdrepro.evaluate_stability import floquet_verdicts  # noqa: E402
from sdrepro.protocols import floquet as protocol  # noqa: E402
from sdrepro.validation import atomic_write_text  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", default=None, help="results root (default: sdrepro.paths rule)")
    parser.add_argument("--sizes", default="25,36,81,100", help="lattice N to analyse")
    parser.add_argument("--layered-sizes", default="25,36", help="N of the layered-state FTLE")
    parser.add_argument("--jobs", type=int, default=2, help="processes")
    parser.add_argument("--no-plot", action="store_true")
    args = parser.parse_args(argv)
    try:
        sizes = [int(v) for v in args.sizes.split(",") if v]
        lsizes = [int(v) for v in args.layered_sizes.split(",") if v]
    except ValueError:
        print("floquet: --sizes/--layered-sizes: comma-separated integers expected", file=sys.stderr)
        return 2
    try:
        protocol.check_request(sizes, lsizes, args.jobs)
    except ValueError as exc:
        print(f"floquet: {exc}", file=sys.stderr)
        return 2
    run = protocol.run_floquet(sizes, lsizes, results=args.results, jobs=args.jobs)
    table = floquet_verdicts(run.summaries, run.measured, run.sim_crit)
    out = run.out
    atomic_write_text(out / "floquet.csv", protocol.csv_text(run))
    atomic_write_text(out / "floquet.json", dumps(protocol.document(run, table)) + "\n")
    if not args.no_plot:
        plot_floquet(run.summaries, run.model, protocol.MODEL_RATES, run.measured, out / "floquet.png")
    table.write_json(out / "verdicts.json")
    print(table.format())
    print("\n".join(protocol.report_lines(run)))
    print(f"outputs in {out}/ ({run.wall_s:.0f} s)")
    return 1 if table.misses else 0


if __name__ == "__main__":
    sys.exit(main())
