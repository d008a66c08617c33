"""Reproduce paper section 3.2, figures 9-10: cross-stream motion and spectra (``make figure9``).

Protocol (:func:`sdrepro.protocols.onset.run_fourier`). Figure 9: y(t) of one particle
not in a doublet at 12 s^-1, the mean motion of the configuration removed
(:func:`sdrepro.analysis.fourier.cross_stream_trajectory`); the particle is the lowest
index outside every doublet found in ``onset + doublet_window`` (rules.toml ``[onset]``).

Figure 10: Hann-windowed amplitude spectra over the five windows of eq. (9),
``220 + 10 i <= t < 270 + 10 i``, sampled 10 per strain unit, shifted by ``onset - 330``
(the paper's position relative to its onset); without a usable onset (``quick``
fidelity, or a 12 s^-1 run that stays ordered) placed so the last window ends at the
run's end (stated in the meta). Claims F1 (dominant frequency 1 in the first window), F2
(growing peaks near 0.2, 0.8, 1.2, 1.8) and F3 (f = 1, 2 grow less than those peaks), by
:func:`sdrepro.evaluate.evaluate_fourier`; "not run" when the run does not cover
the windows.

Writes ``figure9.png``, ``figure10.png``, ``figure9.csv`` (t, y), ``figure10.csv`` (f,
amplitude per window) and ``verdicts.json`` under ``<results>/figure9[-<fidelity>]``.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, busy cores
os.environ.setdefault("OMP_NUM_THREADS", "1")

import sys  # noqa: E402

import numpy as np  # noqa: E402

from sdrepro.analysis import fourier as four  # noqa: E402
from sdrepro.evaluate import evaluate_fourier  # noqa: E402
from sdrepro.protocols import onset as po  # noqa: E402
from sdrepro.validation import VerdictTable, load_claims, load_deviations  # noqa: E402


def plot(fr: po.FourierRun, sp, out, fidelity: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sdrepro.analysis.plots import plain_log_ticks

    fig, ax = plt.subplots(figsize=(7.0, 3.2))
    ax.plot(fr.t, fr.y, lw=0.6)
    if fr.onset is not None:
        ax.axvline(fr.onset, color="grey", ls=":")
    for a, b in fr.windows[:1] + fr.windows[-1:]:
        ax.axvspan(a, b, color="C1", alpha=0.1)
    ax.set_xlabel("t")
    ax.set_ylabel(r"$y - \langle y \rangle$")
    ax.set_title(f"Figure 9: particle {fr.particle} at 12 1/s (fidelity {fidelity})", fontsize=9)
    fig.tight_layout()
    fig.savefig(out / "figure9.png", dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    sel = sp.f <= 2.5
    for k, (a, b) in enumerate(fr.windows):
        ax.semilogy(sp.f[sel], np.maximum(sp.amplitude[k, sel], 1e-300), lw=0.8,
                    label=f"[{a:.0f}, {b:.0f})")
    plain_log_ticks(ax)
    ax.set_xlabel("f [cycles per strain]")
    ax.set_ylabel("|c(f)|")
    ax.set_title(f"Figure 10: spectra, windows {fr.note}", fontsize=8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "figure10.png", dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    args = po.parser(__doc__.splitlines()[0], "figure9").parse_args(argv)
    if (ens := po.dispatch_histories(args, argv, __file__)) is not None:
        return ens.exit_code
    clock, cfg, out = po.Clock(), po.config(args), po.output_dir(args)
    fr = po.run_fourier(cfg)
    verdicts = evaluate_fourier(fr.t, fr.y, windows=fr.windows, claims=load_claims(),
                                deviations=load_deviations())
    meta = {"fidelity": args.fidelity, "wall_s": clock.seconds, "run": fr.run.name,
            "ordered_start": fr.start.record(), "onset": fr.onset, "particle": fr.particle,
            "doublets": [list(d.members) for d in fr.found], "windows": fr.windows,
            "window_placement": fr.note}
    if all(v.verdict != "not run" for v in verdicts):  # the run covers the windows
        sp = four.window_spectra(fr.t, fr.y, fr.windows)
        po.write_csv(out / "figure9.csv", ["t", "y_minus_mean"], zip(fr.t, fr.y))
        po.write_csv(out / "figure10.csv", ["f"] + [f"amp_{a:g}_{b:g}" for a, b in fr.windows],
                     [(f, *sp.amplitude[:, k]) for k, f in enumerate(sp.f)])
        if not args.no_plot:
            plot(fr, sp, out, args.fidelity)
    meta["wall_s"] = clock.seconds
    table = VerdictTable("figure9_10", verdicts, meta=meta)
    return table.finish(out, f"wall {clock.seconds:.1f} s; ")


if __name__ == "__main__":
    sys.exit(po.run_main(main))
