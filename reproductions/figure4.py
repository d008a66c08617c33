"""Reproduce paper figure 4: g(y) at 10, 12, 15 s^-1 and gdot* = inf, N = 25 (claims G1-G3).

Uses figure 3's runs (:func:`sdrepro.protocols.sequential.figure3_spec` up to
15 s^-1 and the hard-sphere run) in ``--runs-from`` (default: figure 3's folder of
the same fidelity and results root), so nothing is rerun when ``make figure3`` has
been made (anything missing is run, or resumed, exactly as figure 3 would).

g(y) (paper section 3.1: "the normalized probability that a particle resides at
the cross-stream position y_ref + y when another particle is known to reside at
y_ref") is :func:`sdrepro.analysis.microstructure.g_of_y`, averaged over
T_e <= t <= T_s of each run (T_e by the sequential protocol's rule). At paper and
standard fidelity the 12 s^-1 record is figure 3's run continued to
``[sequential.g3_length]`` strain (:func:`sdrepro.protocols.sequential.continued`).
Claims (:func:`sdrepro.evaluate.evaluate_microstructure`): G1 the
between-layer fraction at 10 s^-1, G2 the fractions at 15 and inf and the L1
distances, G3 the ordering 10 < 12 < 15 and the intermittency at 12 s^-1. G4 is
figure 5's.

Outputs (``--results DIR`` / ``figure4[-<fidelity>]``, or ``--out``): ``figure4.png``
(four panels), ``figure4.csv`` (y and the four g(y)), ``verdicts.json``. Exit
status 1 when a claim misses.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, busy cores
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import csv  # noqa: E402
import io  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from sdrepro import runs as rs  # noqa: E402
from sdrepro.analysis import microstructure as micro  # noqa: E402
from sdrepro.evaluate import evaluate_microstructure  # noqa: E402
from sdrepro.io import git_revision  # noqa: E402
from sdrepro.paths import figure_dir  # noqa: E402
from sdrepro.protocols import histories as hs, sequential as sq  # noqa: E402
from sdrepro.validation import VerdictTable, atomic_write_text, load_rules  # noqa: E402

INF = math.inf
PANEL_RATES = (10.0, 12.0, 15.0, INF)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="figure4.py", description=__doc__.splitlines()[0])
    p.add_argument("--fidelity", default="standard", choices=rs.FIDELITY_NAMES)
    p.add_argument("--results", default=None, help="results root (default: sdrepro.paths)")
    p.add_argument("--out", default=None, help="this figure's folder (overrides --results)")
    p.add_argument("--runs-from", default=None, help="figure 3's folder (its runs/)")
    p.add_argument("--quiet", action="store_true")
    hs.add_history_options(p)
    args = p.parse_args(argv)
    if (ens := hs.dispatch_or_exit(args, argv, __file__, "figure4")) is not None:
        return ens.exit_code
    t0 = time.perf_counter()
    runs_from = hs.figure3_runs(args)
    out = Path(args.out).resolve() if args.out else figure_dir("figure4", args.fidelity, args.results)
    length = sq.g3_length(args.fidelity)
    g3_run = None
    try:
        res = sq.run_sequential(hs.sequential_history_spec(sq.figure3_spec(args.fidelity, upto=15.0),
                                                    args.history or 0), runs_from,
                                progress=not args.quiet)
        trajs = {g: res.runs[g].trajectory for g in PANEL_RATES}
        if length:
            g3_run, trajs[12.0] = sq.continued(res.runs[12.0], length,
                                               out / "runs" / "gdot_12_continued",
                                               progress=not args.quiet)
    except rs.RunFailed as exc:
        print(f"figure4.py: {exc}\nfigure4.py: {exc.advice}.", file=sys.stderr)
        return 1
    wins = {g: res.window(g) for g in PANEL_RATES}
    r0 = res.runs[10.0].scene.cell_size / 5.0  # R0 = (pi/phi_a)^(1/2): 5 layers, N = 25
    verdict_list = [v for v in evaluate_microstructure(trajs, layer_spacing=r0, n_layers=5,
                                                       windows=wins)
                    if not v.claim_id.startswith("G4")]
    meta = {"fidelity": args.fidelity, "runs_from": str(runs_from),
            "windows": {f"{g:g}": w[0] for g, w in wins.items()},
            "wall_s_runs": {f"{g:g}": res.runs[g].wall_s for g in PANEL_RATES},
            "g3_12_run": ("figure 3's 12 1/s run" if g3_run is None else
                          f"figure 3's 12 1/s run continued to {length:g} "
                          f"strain ({g3_run.run_dir}, {g3_run.wall_s:.0f} s)"),
            "wall_s_total_runs": res.wall_s_total,
            "wall_s_this_invocation": time.perf_counter() - t0, "git_revision": git_revision()}
    table = VerdictTable("figure4", verdict_list, meta=meta)
    y_max = min(tr.hy for tr in trajs.values()) / 2.0
    bin_width = float(load_rules()["evaluators"]["g_bin_width"].value)
    gy = {g: micro.g_of_y(trajs[g], trajs[g].index_range(*wins[g]), bin_width=bin_width,
                          y_max=y_max) for g in PANEL_RATES}
    out.mkdir(parents=True, exist_ok=True)
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(["y"] + [f"g_{g:g}" for g in PANEL_RATES])
    for k, y in enumerate(gy[10.0].centers):
        w.writerow([f"{y:.6g}"] + [f"{gy[g].g[k]:.6g}" for g in PANEL_RATES])
    atomic_write_text(out / "figure4.csv", buf.getvalue())
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sdrepro.analysis.plots import plot_g_of_y

    fig, axes = plt.subplots(2, 2, figsize=(7, 5.5), sharex=True)
    for ax, g, tag in zip(axes.ravel(), PANEL_RATES, "abcd"):
        name = r"\infty" if g == INF else f"{g:g}"
        unit = " s$^{-1}$" if g != INF else ""
        plot_g_of_y(ax, gy[g], title=rf"({tag}) $\dot\gamma = {name}$" + unit)
    fig.suptitle(f"figure 4, N = 25, fidelity {args.fidelity}", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "figure4.png", dpi=150)
    plt.close(fig)
    return table.finish(out)


if __name__ == "__main__":
    sys.exit(main())
