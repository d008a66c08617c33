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
* ``summary.json``: :func:`sdrepro.stability.paper_summary`;
* ``verdicts.json``: one verdict per claim S1-S5
  (:func:`sdrepro.evaluate_stability.stability_verdicts`).

Exit status: 0 unless a claim is a ``miss`` (a documented deviation in
``reference_data/deviations.toml`` is not a failure). All physics is in
:mod:`sdrepro.stability`, the figures in :mod:`sdrepro.analysis.stability_plots`;
this script only wires them together.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, busy cores
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from sdrepro import stability as st  # noqa: E402
from sdrepro.analysis import stability_plots as plots  # noqa: E402
from sdrepro.cli_stability import dumps  # noqa: E402
from sdrepro.evaluate_stability import stability_verdicts  # noqa: E402
from sdrepro.paths import figure_dir  # noqa: E402
from sdrepro.validation import atomic_write_text  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None,
                        help="output folder (default: sdrepro.paths.figure_dir('stability'))")
    parser.add_argument("--lubrication", default=st.DEFAULT_LUBRICATION,
                        choices=sorted(st.LUBRICATION_MODELS))
    parser.add_argument("--rotation", default=st.DEFAULT_ROTATION, choices=sorted(st.ROTATION_READINGS))
    parser.add_argument("--no-plot", action="store_true", help="skip the figures (PNG and CSV files)")
    args = parser.parse_args(argv)
    out = Path(args.out) if args.out else figure_dir("stability")
    summary = st.paper_summary(args.lubrication, rotation=args.rotation)
    atomic_write_text(out / "summary.json", dumps(summary) + "\n")
    if not args.no_plot:
        atomic_write_text(out / "figure12.csv", plots.figure12_csv(summary))
        plots.plot_figure12(summary, out / "figure12.png")
        atomic_write_text(out / "figure13.csv", plots.figure13_csv(summary))
        plots.plot_figure13(summary, out / "figure13.png")
    table = stability_verdicts(summary)
    return table.finish(out)


if __name__ == "__main__":
    sys.exit(main())
