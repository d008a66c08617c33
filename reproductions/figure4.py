"""Reproduce paper figure 4: g(y) at 10, 12, 15 s^-1 and gdot* = inf, N = 25 (claims G1-G3).

Uses the runs of figure 3 through the run store (:mod:`sdrepro.runs`): the
sequential protocol up to 15 s^-1 and the hard-sphere run, in
``--runs-from`` (default: figure 3's output folder of the same fidelity), so
nothing is rerun when ``make figure3`` has been made (and anything missing is
run, or resumed, exactly as figure 3 would).

g(y) (paper section 3.1: "the normalized probability that a particle resides
at the cross-stream position y_ref + y when another particle is known to
reside at y_ref") is :func:`sdrepro.analysis.microstructure.g_of_y`,
averaged over the samples of T_e <= t <= T_s of each run (T_e as in figure 3).
Claims (:func:`sdrepro.analysis.evaluate.evaluate_microstructure`): G1 the
between-layer fraction at 10 s^-1, G2 the fractions at 15 and inf and the L1
distances g_15-g_inf < g_15-g_10, G3 the ordering 10 < 12 < 15 of the
fractions and the intermittency at 12 s^-1 (with the intervals between
ordered periods). Claim G4 is figure 5's.

Outputs (``--out``, default ``results/figure4``): ``figure4.png`` (four
panels), ``figure4.csv`` (y and the four g(y)), ``verdicts.json``.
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
import figure3  # noqa: E402  (the sibling script: the protocol and per-run analysis)

from sdrepro import runs as rs  # noqa: E402
from sdrepro.analysis import microstructure as micro  # noqa: E402
from sdrepro.analysis.evaluate import evaluate_microstructure  # noqa: E402
from sdrepro.io import git_revision  # noqa: E402
from sdrepro.validation import VerdictTable, atomic_write_text  # noqa: E402

INF = math.inf
PANEL_RATES = (10.0, 12.0, 15.0, INF)
BIN_WIDTH = 0.05  # [a]


def default_runs_dir(fidelity: str) -> Path:
    """figure 3's output folder for a fidelity (its ``--out`` default)."""
    return figure3.default_out("figure3", fidelity)


def figure3_runs(fidelity: str, runs_from: Path, upto: float, *, progress=True,
                 durations=(None, None)) -> dict:
    """figure 3's protocol up to ``upto`` [1/s] plus gdot* = inf (reused where made)."""
    rates = [g for g in figure3.rates_for(fidelity) if g <= upto]
    return figure3.run_protocol(runs_from, fidelity, rates, hard_spheres=True,
                                durations=durations, progress=progress)


def windows_of(results: dict) -> dict:
    """{rate: (T_e, None)} in absolute strain, T_e by figure 3's rule."""
    out = {}
    for g, r in results.items():
        row = figure3.analyse(r)
        out[g] = (r.start_strain + row["t_e"], None)
    return out


#: G3 (section 3.1: at 12 s^-1 the alternation of order and disorder "did not
#: die out" over ~1000 time units): at paper/standard fidelity the g(y) and the
#: intermittency at 12 s^-1 use figure 3's 12 s^-1 run continued, with the same
#: scene, to this total length [strain]; figure 3's own run stops at T_s = 500,
#: where its disorder has only begun. quick: figure 3's run alone.
G3_LENGTH = {"paper": 1000.0, "standard": 1000.0, "quick": None}


def continued(res, length: float, run_dir: Path, progress: bool = True):
    """``res`` (a figure-3 run) continued with its scene to ``length`` strain in total:
    the continuation run (``particles.init = "run"`` from ``res``), and the joined
    :class:`~sdrepro.analysis.Trajectory` (the continuation's samples after its first,
    which repeats the source's last, with their strain shifted to follow on)."""
    from sdrepro.analysis import Trajectory

    d = res.scene.to_dict()
    d["particles"] = {"n": res.scene.particles.n, "phi_a": res.scene.particles.phi_a,
                      "init": "run", "path": str(Path(res.run_dir).resolve())}
    d["name"] = f"{d['name']}-continued"
    d["duration"] = float(length - (res.trajectory.t[-1] - res.trajectory.t[0]))
    d["equilibration"] = 0.0
    cont = rs.ensure_run(d, run_dir, progress=progress)
    a, b = res.trajectory, cont.trajectory
    t = np.concatenate([a.t, b.t[1:] - b.t[0] + a.t[-1]])
    cat = lambda x, y: None if x is None or y is None else np.concatenate([x, y[1:]])  # noqa: E731
    joined = Trajectory.from_arrays(t, cat(a.positions, b.positions), (a.hx, a.hy),
                                    cat(a.offsets, b.offsets), cat(a.velocities, b.velocities),
                                    cat(a.eta, b.eta))
    return cont, joined


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="figure4.py", description=__doc__.splitlines()[0])
    p.add_argument("--fidelity", default="standard", choices=rs.FIDELITY_NAMES)
    p.add_argument("--out", default=None,
                   help="output folder (default results/figure4[-<fidelity>])")
    p.add_argument("--runs-from", default=None, help="figure 3's output folder (its runs/)")
    p.add_argument("--quiet", action="store_true")
    args = p.parse_args(argv)
    t0 = time.perf_counter()
    runs_from = Path(args.runs_from) if args.runs_from else default_runs_dir(args.fidelity)
    try:
        res = figure3_runs(args.fidelity, runs_from, 15.0, progress=not args.quiet)
    except rs.RunFailed as exc:
        print(f"figure4.py: {exc}\nfigure4.py: rerun the same command to resume.", file=sys.stderr)
        return 1
    trajs = {g: res[g].trajectory for g in PANEL_RATES}
    wins = {g: w for g, w in windows_of({g: res[g] for g in PANEL_RATES}).items()}
    out = Path(args.out) if args.out else figure3.default_out("figure4", args.fidelity)
    g3_run = None
    if G3_LENGTH[args.fidelity]:
        try:
            g3_run, trajs[12.0] = continued(res[12.0], G3_LENGTH[args.fidelity],
                                            out / "runs" / "gdot_12_continued",
                                            progress=not args.quiet)
        except rs.RunFailed as exc:
            print(f"figure4.py: {exc}\nfigure4.py: rerun the same command to resume.",
                  file=sys.stderr)
            return 1
    r0 = res[10.0].scene.cell_size / 5.0  # R0 = (pi/phi_a)^(1/2): 5 layers, N = 25
    verdict_list = [v for v in evaluate_microstructure(trajs, layer_spacing=r0, n_layers=5,
                                                       windows=wins, bin_width=BIN_WIDTH)
                    if not v.claim_id.startswith("G4")]
    meta = {"fidelity": args.fidelity, "runs_from": str(runs_from),
            "windows": {f"{g:g}": w[0] for g, w in wins.items()},
            "wall_s_runs": {f"{g:g}": res[g].wall_s for g in PANEL_RATES},
            "g3_12_run": ("figure 3's 12 1/s run" if g3_run is None else
                          f"figure 3's 12 1/s run continued to {G3_LENGTH[args.fidelity]:g} "
                          f"strain ({g3_run.run_dir}, {g3_run.wall_s:.0f} s)"),
            "wall_s_total_runs": float(sum(r.wall_s for r in res.values())),
            "wall_s_this_invocation": time.perf_counter() - t0, "git_revision": git_revision()}
    table = VerdictTable("figure4", verdict_list, meta=meta)
    y_max = min(tr.hy for tr in trajs.values()) / 2.0
    gy = {g: micro.g_of_y(trajs[g], trajs[g].index_range(*wins[g]), bin_width=BIN_WIDTH,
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
    table.write_json(out / "verdicts.json")
    print(table.format())
    print(f"outputs in {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
