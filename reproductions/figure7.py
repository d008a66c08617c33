"""Reproduce paper section 3.2, figure 7: configurations through the onset (``make figure7``).

The paper shows the 12 s^-1 run at t = 300, 315, 342 and 344.6 with the doublets shaded
(onset ~330, figure 6a). Protocol (:func:`sdrepro.protocols.onset.run_rotation`): the same
instants relative to our onset, ``onset + (-30, -15, +12, +14.6)`` (clipped to the run);
the doublets of :func:`sdrepro.analysis.doublets.find_doublets` present in
``[onset - 15, onset + 5]`` are shaded. Claim O8
(:func:`sdrepro.evaluate.evaluate_doublet_rotation`): the most rotated doublet
of ``onset + doublet_window`` (rules.toml ``[onset]``) and the strain it takes to turn
from 10 to 100 degrees clockwise.

When the 12 s^-1 run has no onset within its length (``quick`` fidelity, or a model in
which 12 s^-1 stays ordered) the figure is drawn for the lowest rate of 15, 20, 100 s^-1
that has one (stated in the title and meta); O8 is then not measured at 12 s^-1 (value
nan) and the rotation strain found at that rate is given in its reason.

Writes ``figure7.png``, ``figure7.csv`` (panel, t, particle, x, y, in_doublet) and
``verdicts.json`` under ``<results>/figure7[-<fidelity>]``.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, busy cores
os.environ.setdefault("OMP_NUM_THREADS", "1")

import sys  # noqa: E402

from sdrepro.evaluate import evaluate_doublet_rotation  # noqa: E402
from sdrepro.protocols import onset as po  # noqa: E402
from sdrepro.validation import VerdictTable, load_claims, load_deviations  # noqa: E402


def plot(rot: po.RotationRun, where: str, out, fidelity: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sdrepro.analysis.plots import plot_configuration

    traj = rot.run.traj
    fig, axes = plt.subplots(2, 2, figsize=(8.0, 8.0))
    for ax, k, tag in zip(axes.ravel(), rot.panels, "abcd"):
        plot_configuration(ax, traj.positions[k], (traj.hx, traj.hy), float(traj.offsets[k]),
                           shaded=rot.shaded,
                           title=f"({tag}) t = {traj.t[k]:.1f} (onset {rot.onset:.1f})")
        ax.title.set_fontsize(9)
    fig.suptitle(f"Figure 7: {where}, doublet members shaded; 90 deg in {rot.rotation_strain:.3g} "
                 f"strain (fidelity {fidelity})", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "figure7.png", dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    args = po.parser(__doc__.splitlines()[0], "figure7").parse_args(argv)
    if (ens := po.dispatch_histories(args, argv, __file__)) is not None:
        return ens.exit_code
    clock, cfg, out = po.Clock(), po.config(args), po.output_dir(args)
    rot = po.run_rotation(cfg)
    verdicts = evaluate_doublet_rotation(
        rot.rate, rot.rotation_strain, members=None if rot.best is None else rot.best.members,
        n_found=len(rot.found), window=rot.window, claims=load_claims(),
        deviations=load_deviations())
    table = VerdictTable("figure7", verdicts, meta={
        "fidelity": args.fidelity, "ordered_start": rot.start.record(), "eta0": rot.start.eta0})
    if rot.rate is not None:
        traj = rot.run.traj
        rows = [(n, float(traj.t[k]), q, float(traj.positions[k, q, 0]),
                 float(traj.positions[k, q, 1]), int(q in rot.shaded))
                for n, k in enumerate(rot.panels) for q in range(traj.n_particles)]
        po.write_csv(out / "figure7.csv", ["panel", "t", "particle", "x", "y", "in_doublet"], rows)
        table.meta.update({"rate_shown": rot.rate, "onset": rot.onset,
                           "instants": [float(traj.t[k]) for k in rot.panels],
                           "doublets": [list(d.members) for d in rot.found],
                           "rotation_strain_90": po.finite_or_none(rot.rotation_strain),
                           "run": rot.run.name})
        if not args.no_plot:
            where = f"{rot.rate:g} 1/s" + ("" if rot.rate == 12.0 else
                                           " (12 1/s has no onset in its run)")
            plot(rot, where, out, args.fidelity)
    table.meta["wall_s"] = clock.seconds
    return table.finish(out, f"wall {clock.seconds:.1f} s; ")


if __name__ == "__main__":
    sys.exit(po.run_main(main))
