"""Reproduce paper section 3.2, figure 7: configurations through the onset (``make figure7``).

The paper shows the 12 s^-1 run at t = 300, 315, 342 and 344.6 with the
doublets shaded (onset ~330, figure 6a). We show the same instants relative to
our onset: ``onset + (-30, -15, +12, +14.6)`` (clipped to the run). Doublets
are found by :func:`sdrepro.analysis.doublets.find_doublets`; those present in
``[onset - 15, onset + 5]`` are shaded black in every panel. Claim O8 uses the
most rotated doublet of ``[onset - 60, onset + 20]`` (the window of
:func:`sdrepro.analysis.evaluate.evaluate_onset`; members in the meta): the
strain it takes to turn 90 degrees clockwise
(:func:`sdrepro.analysis.doublets.rotation_strain`, from 10 to 100 degrees).

When the 12 s^-1 run has no onset within its length (``quick`` fidelity, or
a model in which 12 s^-1 stays ordered) the figure is drawn for the lowest
rate of 15, 20, 100 s^-1 that has one (stated in the title and verdict meta);
O8 is then reported as not measured at 12 s^-1 (value nan) alongside the
rotation strain found at that rate.

Writes ``figure7.png``, ``figure7.csv`` (panel, t, particle, x, y, in_doublet)
and ``verdicts.json`` under ``results/figure7``.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

import _onset_common as oc  # noqa: E402
from sdrepro.analysis import doublets as _doub  # noqa: E402
from sdrepro.validation import VerdictTable, judge, load_claims, load_deviations  # noqa: E402

#: Paper instants (figure 7) minus the paper's onset ~330 (section 3.2).
PAPER_INSTANTS = (300.0, 315.0, 342.0, 344.6)
PAPER_ONSET_12 = 330.0
RATES = (12.0, 15.0, 20.0, 100.0)
#: Doublets shaded in the figure: found in [onset - 15, onset + 5] (paper: the
#: doublets of figure 7 are visible at t = 315, 15 before the onset).
SHADE_WINDOW = (-15.0, 5.0)


def main(argv: list[str] | None = None) -> int:
    p = oc.base_parser(__doc__.splitlines()[0], "figure7")
    p.add_argument("--no-plot", action="store_true")
    args = p.parse_args(argv)
    clock = oc.Clock()
    (out, runs_dir), quiet = oc.output_dirs(args), not args.verbose
    out.mkdir(parents=True, exist_ok=True)
    start = oc.ordered_start(runs_dir, args.fidelity, quiet=quiet)
    eta0 = oc.ordered_eta(start)
    rate, run, onset = None, None, None
    for g in RATES:
        run = oc.supercritical(runs_dir, args.fidelity, g, start, quiet=quiet)
        onset = oc.onset_of(run, eta0)
        if onset is not None:
            rate = g
            break
    claims, deviations = load_claims(), load_deviations()
    table = VerdictTable("figure7", meta={"fidelity": args.fidelity, "ordered_start": start.name,
                                          "eta0": eta0})
    if rate is None:
        table.add(judge("O8_doublet_rotation", math.nan, claims=claims, deviations=deviations,
                        reason="no onset in any of the 12, 15, 20, 100 1/s runs within their "
                               "length"))
        table.meta["wall_s"] = clock.seconds
        table.write_json(out / "verdicts.json")
        print(table.format())
        return 1
    traj = run.traj
    lo = max(0.0, onset + oc.DOUBLET_WINDOW[0])
    hi = min(float(traj.t[-1]), onset + oc.DOUBLET_WINDOW[1])
    found = _doub.find_doublets(traj, lo, hi)
    # shading: the doublets present just around the onset (the paper's
    # figure 7 shades those visible at 315 and later, onset ~330)
    near = _doub.find_doublets(traj, max(0.0, onset + SHADE_WINDOW[0]),
                               min(float(traj.t[-1]), onset + SHADE_WINDOW[1]))
    shaded = sorted(_doub.doublet_members(near))
    s90 = math.nan
    best = None
    if found:
        best = _doub.select_doublet(found)
        s90 = _doub.rotation_strain(best)
    instants = [min(max(0.0, onset + (ti - PAPER_ONSET_12)), float(traj.t[-1]))
                for ti in PAPER_INSTANTS]
    ks = [int(np.argmin(np.abs(traj.t - ti))) for ti in instants]
    rows = [(n, float(traj.t[k]), q, float(traj.positions[k, q, 0]), float(traj.positions[k, q, 1]),
             int(q in shaded)) for n, k in enumerate(ks) for q in range(traj.n_particles)]
    oc.write_csv(out / "figure7.csv", ["panel", "t", "particle", "x", "y", "in_doublet"], rows)
    where = f"{rate:g} 1/s" + ("" if rate == 12.0 else " (12 1/s has no onset in its run)")
    reason = (f"{where}: doublet {None if best is None else best.members} of {len(found)} found in "
              f"[{lo:.1f}, {hi:.1f}], strain from 10 to 100 deg clockwise; a free sphere needs "
              f"{_doub.SINGLE_PARTICLE_90_DEG_STRAIN:.3g}; rotation strain")
    table.add(judge("O8_doublet_rotation", s90 if rate == 12.0 else math.nan, claims=claims,
                    deviations=deviations, reason=reason if rate == 12.0 else
                    f"not measured at 12 1/s; at {reason} = {s90:.3g}"))
    table.meta.update({"rate_shown": rate, "onset": onset,
                       "instants": [float(traj.t[k]) for k in ks],
                       "doublets": [list(d.members) for d in found],
                       "rotation_strain_90": oc.finite_or_none(s90),
                       "run": run.name, "wall_s": clock.seconds})
    if not args.no_plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from sdrepro.analysis.plots import plot_configuration

        fig, axes = plt.subplots(2, 2, figsize=(8.0, 8.0))
        for ax, k, tag in zip(axes.ravel(), ks, "abcd"):
            plot_configuration(ax, traj.positions[k], (traj.hx, traj.hy), float(traj.offsets[k]),
                               shaded=shaded,
                               title=f"({tag}) t = {traj.t[k]:.1f} (onset {onset:.1f})")
            ax.title.set_fontsize(9)
        fig.suptitle(f"Figure 7: {where}, doublet members shaded; 90 deg in {s90:.3g} strain "
                     f"(fidelity {args.fidelity})", fontsize=9)
        fig.tight_layout()
        fig.savefig(out / "figure7.png", dpi=110)
        plt.close(fig)
    table.meta["wall_s"] = clock.seconds
    table.write_json(out / "verdicts.json")
    print(table.format())
    print(f"wall {clock.seconds:.1f} s; outputs in {out}/")
    return 1 if table.misses else 0


if __name__ == "__main__":
    sys.exit(oc.run_main(main))
