"""Reproduce paper figure 5: configurations at 10 s^-1 (t = T_s) and at max eta at 15 s^-1 (G4).

Uses figure 3's runs through the run store, as figure 4 does
(:func:`sdrepro.protocols.sequential.figure3_spec` up to 15 s^-1). Panel (a): the
last sample of the 10 s^-1 run (the paper: t = 500 = T_s); panel (b): the
sample of the largest instantaneous eta of the 15 s^-1 run (the paper:
t = 89.1). Both with the cell replicated 3 x 3 (the paper: "the
computational domain has been replicated 9 times"), flow left to right
(:func:`sdrepro.analysis.plots.plot_configuration`).

Claim G4 (clusters aligned with the compressive axis at the eta maximum at
15 s^-1): the orientation histogram of near-contact pairs (surface gap
< 0.01 a) over the samples within ``[evaluators.g4_half_window]`` (1 strain
unit) of that maximum,
:func:`sdrepro.evaluate.evaluate_microstructure`. The compressive
axis of u = (y, 0, 0) is at 135 degrees from +x.

Outputs (``--results DIR`` / ``figure5[-<fidelity>]``, or ``--out``): ``figure5.png``
(two configurations and the orientation histogram), ``figure5.csv`` (histogram),
``verdicts.json``. Exit status 1 when a claim misses.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, busy cores
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import csv  # noqa: E402
import io  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from sdrepro import runs as rs  # noqa: E402
from sdrepro.analysis import microstructure as micro  # noqa: E402
from sdrepro.evaluate import evaluate_microstructure, g4_orientation  # noqa: E402
from sdrepro.analysis.plots import plot_configuration  # noqa: E402
from sdrepro.io import git_revision  # noqa: E402
from sdrepro.paths import figure_dir  # noqa: E402
from sdrepro.protocols import histories as hs, sequential as sq  # noqa: E402
from sdrepro.validation import VerdictTable, atomic_write_text  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="figure5.py", description=__doc__.splitlines()[0])
    p.add_argument("--fidelity", default="standard", choices=rs.FIDELITY_NAMES)
    p.add_argument("--results", default=None, help="results root (default: sdrepro.paths)")
    p.add_argument("--out", default=None, help="this figure's folder (overrides --results)")
    p.add_argument("--runs-from", default=None, help="figure 3's folder (its runs/)")
    p.add_argument("--quiet", action="store_true")
    hs.add_history_options(p)
    args = p.parse_args(argv)
    if (ens := hs.dispatch_or_exit(args, argv, __file__, "figure5")) is not None:
        return ens.exit_code
    t0 = time.perf_counter()
    runs_from = hs.figure3_runs(args)
    try:
        res = sq.run_sequential(hs.sequential_history_spec(sq.figure3_spec(args.fidelity, upto=15.0),
                                                    args.history or 0), runs_from,
                                progress=not args.quiet).runs
    except rs.RunFailed as exc:
        print(f"figure5.py: {exc}\nfigure5.py: {exc.advice}.", file=sys.stderr)
        return 1
    tr10, tr15 = res[10.0].trajectory, res[15.0].trajectory
    r0 = res[10.0].scene.cell_size / 5.0
    verdict_list = [v for v in evaluate_microstructure({15.0: tr15}, layer_spacing=r0, n_layers=5)
                    if v.claim_id.startswith("G4")]
    k, half, ori = g4_orientation(tr15)   # the sample G4 judged (rules.toml g4_half_window)
    t_a = float(tr10.t[-1] - res[10.0].start_strain)
    t_b = float(tr15.t[k] - res[15.0].start_strain)
    meta = {"fidelity": args.fidelity, "runs_from": str(runs_from), "t_a": t_a, "t_b": t_b,
            "eta_max_15": float(tr15.eta[k]),
            "wall_s_runs": {"10": res[10.0].wall_s, "15": res[15.0].wall_s},
            "wall_s_total_runs": float(sum(r.wall_s for r in res.values())),
            "wall_s_this_invocation": time.perf_counter() - t0, "git_revision": git_revision()}
    table = VerdictTable("figure5", verdict_list, meta=meta)
    out = Path(args.out).resolve() if args.out else figure_dir("figure5", args.fidelity, args.results)
    out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["angle_lo_deg", "angle_hi_deg", "near_contact_pairs"])
    for a, b, c in zip(ori.edges[:-1], ori.edges[1:], ori.counts):
        w.writerow([f"{a:g}", f"{b:g}", int(c)])
    atomic_write_text(out / "figure5.csv", buf.getvalue())
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(11, 4.2))
    ax_a, ax_b, ax_h = fig.add_subplot(1, 3, 1), fig.add_subplot(1, 3, 2), fig.add_subplot(1, 3, 3)
    plot_configuration(ax_a, tr10.positions[-1], (tr10.hx, tr10.hy), float(tr10.offsets[-1]),
                       title=rf"(a) $\dot\gamma$ = 10 s$^{{-1}}$, t = {t_a:.4g}")
    plot_configuration(ax_b, tr15.positions[k], (tr15.hx, tr15.hy), float(tr15.offsets[k]),
                       title=rf"(b) $\dot\gamma$ = 15 s$^{{-1}}$, t = {t_b:.4g} (max $\eta$)")
    ax_h.bar(0.5 * (ori.edges[1:] + ori.edges[:-1]), ori.counts, width=np.diff(ori.edges),
             edgecolor="k", color="0.8")
    ax_h.axvline(micro.COMPRESSIVE_AXIS_DEG, color="r", linestyle="--", linewidth=0.8,
                 label="compressive axis")
    ax_h.set_xlabel("near-contact pair angle [deg]")
    ax_h.set_ylabel("pairs")
    ax_h.set_title(f"(c) 15 s$^{{-1}}$, |t - t_max| <= {half:g}", fontsize=9)
    ax_h.legend(fontsize=8)
    fig.suptitle(f"figure 5, N = 25, fidelity {args.fidelity}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "figure5.png", dpi=150)
    plt.close(fig)
    return table.finish(out)


if __name__ == "__main__":
    sys.exit(main())
