"""Reproduce paper section 3.2, figures 9-10: cross-stream motion and spectra (``make figure9``).

Figure 9: y(t) of one particle not in a doublet at 12 s^-1, with the mean
motion of the configuration removed (:func:`sdrepro.analysis.fourier.cross_stream_trajectory`);
the particle is the lowest index outside every doublet found in
``[onset - 60, onset + 20]`` (:func:`sdrepro.analysis.doublets.particles_not_in_doublets`).

Figure 10: Hann-windowed amplitude spectra over the five windows of eq. (9),
``220 + 10 i <= t < 270 + 10 i``, sampled 10 per strain unit. Placement: the
windows are shifted by ``onset - 330`` (same position relative to the onset
as in the paper, :func:`sdrepro.analysis.fourier.fourier_windows`). Without an
onset in the run (``quick`` fidelity, or a 12 s^-1 run that stays ordered) they
are placed so the last window ends at the run's end (stated in the meta).
Claims F1 (dominant frequency 1 in the first window), F2 (growing peaks near
0.2, 0.8, 1.2, 1.8, found automatically by :func:`sdrepro.analysis.fourier.growing_peaks`)
and F3 (f = 1, 2 grow less than those peaks).

Writes ``figure9.png``, ``figure10.png``, ``figure9.csv`` (t, y),
``figure10.csv`` (f, amplitude per window) and ``verdicts.json`` under
``results/figure9``.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

import _onset_common as oc  # noqa: E402
from sdrepro.analysis import doublets as _doub  # noqa: E402
from sdrepro.analysis import fourier as _four  # noqa: E402
from sdrepro.analysis.evaluate import evaluate_fourier  # noqa: E402
from sdrepro.validation import VerdictTable, judge, load_claims, load_deviations  # noqa: E402

RATE = 12.0
#: End of the last eq. (9) window (260 + 50) [strain].
PAPER_LAST_WINDOW_END = 310.0


def windows_for(t_end: float, onset) -> tuple[list, str]:
    """The eq. (9) windows for a run ending at ``t_end`` with an onset (or None)."""
    if onset is not None and onset + (_four.PAPER_WINDOW_START - _four.PAPER_ONSET_12) >= 0.0:
        return _four.fourier_windows(onset=onset), f"relative to the onset {onset:.1f} (paper 330)"
    shift = t_end - PAPER_LAST_WINDOW_END
    w = _four.fourier_windows(start=_four.PAPER_WINDOW_START + shift)
    return w, "no usable onset: last window ends at the run's end"


def analyse(traj, onset):
    """Particle, (t, y), windows, placement note, doublets for a 12 s^-1 trajectory."""
    found = []
    if onset is not None:
        lo = max(0.0, onset + oc.DOUBLET_WINDOW[0])
        found = _doub.find_doublets(traj, lo, min(float(traj.t[-1]), onset + oc.DOUBLET_WINDOW[1]))
    particle = _doub.particles_not_in_doublets(traj.n_particles, found)[0]
    t, y = _four.cross_stream_trajectory(traj, particle)
    windows, note = windows_for(float(t[-1]), onset)
    return particle, t, y, windows, note, found


def main(argv: list[str] | None = None) -> int:
    p = oc.base_parser(__doc__.splitlines()[0], "figure9")
    p.add_argument("--no-plot", action="store_true")
    args = p.parse_args(argv)
    clock = oc.Clock()
    (out, runs_dir), quiet = oc.output_dirs(args), not args.verbose
    out.mkdir(parents=True, exist_ok=True)
    start = oc.ordered_start(runs_dir, args.fidelity, quiet=quiet)
    eta0 = oc.ordered_eta(start)
    run = oc.supercritical(runs_dir, args.fidelity, RATE, start, quiet=quiet)
    onset = oc.onset_of(run, eta0)
    particle, t, y, windows, note, found = analyse(run.traj, onset)
    claims, deviations = load_claims(), load_deviations()
    try:
        sp = _four.window_spectra(t, y, windows)
    except ValueError as exc:  # run shorter than the five windows (90 strain units)
        table = VerdictTable("figure9_10", [
            judge(cid, math.nan, claims=claims, deviations=deviations, passed=False,
                  reason=f"run of {t[-1]:.1f} strain units does not cover the windows: {exc}")
            for cid in ("F1_dominant_frequency", "F2_growing_peaks", "F3_harmonics_flat")],
            meta={"fidelity": args.fidelity, "wall_s": clock.seconds, "run": run.name})
        table.write_json(out / "verdicts.json")
        print(table.format())
        return 1
    verdicts = evaluate_fourier(t, y, windows=windows, claims=claims, deviations=deviations)
    oc.write_csv(out / "figure9.csv", ["t", "y_minus_mean"], zip(t, y))
    oc.write_csv(out / "figure10.csv", ["f"] + [f"amp_{a:g}_{b:g}" for a, b in windows],
                 [(f, *sp.amplitude[:, k]) for k, f in enumerate(sp.f)])
    if not args.no_plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7.0, 3.2))
        ax.plot(t, y, lw=0.6)
        if onset is not None:
            ax.axvline(onset, color="grey", ls=":")
        for a, b in windows[:1] + windows[-1:]:
            ax.axvspan(a, b, color="C1", alpha=0.1)
        ax.set_xlabel("t")
        ax.set_ylabel(r"$y - \langle y \rangle$")
        ax.set_title(f"Figure 9: particle {particle} at {RATE:g} 1/s (fidelity {args.fidelity})",
                     fontsize=9)
        fig.tight_layout()
        fig.savefig(out / "figure9.png", dpi=120)
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(6.4, 4.2))
        sel = sp.f <= 2.5
        for k, (a, b) in enumerate(windows):
            ax.semilogy(sp.f[sel], np.maximum(sp.amplitude[k, sel], 1e-300), lw=0.8,
                        label=f"[{a:.0f}, {b:.0f})")
        ax.set_xlabel("f [cycles per strain]")
        ax.set_ylabel("|c(f)|")
        ax.set_title(f"Figure 10: spectra, windows {note}", fontsize=8)
        ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(out / "figure10.png", dpi=120)
        plt.close(fig)
    meta = {"fidelity": args.fidelity, "wall_s": clock.seconds, "run": run.name, "onset": onset,
            "particle": particle, "doublets": [list(d.members) for d in found], "windows": windows,
            "window_placement": note}
    table = VerdictTable("figure9_10", verdicts, meta=meta)
    table.write_json(out / "verdicts.json")
    print(table.format())
    print(f"wall {clock.seconds:.1f} s; outputs in {out}/")
    return 1 if table.misses else 0


if __name__ == "__main__":
    sys.exit(oc.run_main(main))
