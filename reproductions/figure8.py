"""Reproduce paper section 3.2, figure 8: exponential growth of Delta y_D (``make figure8``).

Protocol (:func:`sdrepro.protocols.onset.run_growth`): for 12, 15, 20, 30 and 100 s^-1
(runs from the ordered 10 s^-1 state, overlap repulsion on; shared with figure 6),
Delta y_D(t) of one pair followed from the start of the run (the most rotated doublet
near the onset, or, without an onset in the run, the in-layer pair of largest final
|dy|); D4: 30 and 100 s^-1 rerun with AB4 dt = 1e-3 without overlap repulsion for 75 and
40 strain units (``--no-d4`` skips them).

Claims (:func:`sdrepro.evaluate.evaluate_growth`, parameters in
``reference_data/rules.toml`` ``[onset]``): D1 a growth window (R^2 >= 0.95, >= 5 strain,
>= 1 decade) at every rate; D2 fitted rates increasing; D3 level of the saturation break
for 20, 30, 100 s^-1; D4 relative rate difference of the dt = 1e-3 reruns; S6 the fitted
rates against the stability analysis's least-stable sigma_r(gdot) (section 3.3, figure
12): within a factor 10 at every rate, both increasing.

Writes ``figure8.png``, ``figure8_vs_stability.png``, ``figure8.csv`` (rate, t,
Delta y_D), ``growth_rates.csv`` and ``verdicts.json`` under ``<results>/figure8``.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, busy cores
os.environ.setdefault("OMP_NUM_THREADS", "1")

import sys  # noqa: E402

import numpy as np  # noqa: E402

from sdrepro.evaluate import evaluate_growth  # noqa: E402
from sdrepro.protocols import onset as po  # noqa: E402
from sdrepro.validation import VerdictTable, load_claims, load_deviations  # noqa: E402

RATES = po.GROWTH_RATES


def plot(growth: po.GrowthRuns, fits: dict, curve, s_curve, out, fidelity: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sdrepro.analysis.plots import plain_log_ticks

    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    for k, g in enumerate(RATES):
        ps, f = growth.pairs[g], fits[g]
        ax.semilogy(ps.t, np.maximum(ps.delta_y, 1e-300), lw=0.8, color=f"C{k}",
                    label=f"{g:g} 1/s ({ps.how})")
        if f is not None:
            tt = np.linspace(f.t_start, f.t_stop, 20)
            ax.semilogy(tt, f(tt), ls="--", lw=1.2, color=f"C{k}")
    for _, (t, y) in (growth.dt_check or {}).values():
        ax.semilogy(t, np.maximum(y, 1e-300), ls=":", lw=1.5, color="k")
    ax.set_xlabel("t")
    ax.set_ylabel(r"$\Delta y_D$")
    plain_log_ticks(ax)
    ax.set_title(f"Figure 8 (fidelity {fidelity}); dotted: D4 dt = 1e-3 reruns", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "figure8.png", dpi=120)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    ax.plot(curve, s_curve, "k-", lw=1, label=r"stability: least stable $\sigma_r$")
    for g in RATES:
        if fits[g] is not None:
            ax.errorbar([g], [fits[g].rate], yerr=[fits[g].stderr], fmt="o", color="C3")
    ax.plot([], [], "o", color="C3", label=r"fitted $\Delta y_D$ growth rate")
    ax.axhline(0, color="0.5", lw=0.5)
    ax.set_xscale("log")
    ax.set_yscale("symlog", linthresh=0.1)   # as figure 12 (sdrepro.analysis.stability_plots)
    plain_log_ticks(ax)  # the log x axis; symlog y is left alone
    ax.set_xlabel(r"$\dot\gamma$ [s$^{-1}$]")
    ax.set_ylabel(r"growth rate [$\dot\gamma$]")
    ax.set_title("S6: simulated growth rates over the stability eigenvalue (figure-12 style)",
                 fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "figure8_vs_stability.png", dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = po.parser(__doc__.splitlines()[0], "figure8")
    p.add_argument("--no-d4", action="store_true", help="skip the dt = 1e-3 reruns of claim D4")
    args = p.parse_args(argv)
    if (ens := po.dispatch_histories(args, argv, __file__)) is not None:
        return ens.exit_code
    clock, cfg, out = po.Clock(), po.config(args), po.output_dir(args)
    growth = po.run_growth(cfg, RATES, d4=not args.no_d4)
    series = {g: (ps.t, ps.delta_y) for g, ps in growth.pairs.items()}
    sigma, curve, s_curve = po.stability_growth_rates(RATES)
    verdicts = evaluate_growth(series, dt_check=growth.dt_check,
                               sigma_stability=dict(zip(RATES, sigma)), claims=load_claims(),
                               deviations=load_deviations())
    fits = {g: po.fit_growth(*series[g]) for g in RATES}
    info = {g: {**growth.pairs[g].info(),
                **({"d4_run": growth.d4_runs[g].name} if g in growth.d4_runs else {})}
            for g in RATES}
    po.write_csv(out / "figure8.csv", ["shear_rate_1_per_s", "t", "delta_y_d"],
                 [(g, t, y) for g in RATES for t, y in zip(*series[g])])
    po.write_csv(out / "growth_rates.csv",
                 ["shear_rate_1_per_s", "fitted_rate", "stderr", "r2", "t_start", "t_stop",
                  "decades", "sigma_r_stability", "pair", "how", "onset"],
                 [(g, *(("", "", "", "", "", "") if fits[g] is None else
                        (fits[g].rate, fits[g].stderr, fits[g].r2, fits[g].t_start, fits[g].t_stop,
                         fits[g].decades)),
                   float(s), "-".join(map(str, info[g]["pair"])), info[g]["how"], info[g]["onset"])
                  for g, s in zip(RATES, sigma)])
    if not args.no_plot:
        plot(growth, fits, curve, s_curve, out, args.fidelity)
    meta = {"fidelity": args.fidelity, "wall_s": clock.seconds,
            "ordered_start": growth.start.record(), "eta0": growth.start.eta0,
            "pairs": {f"{g:g}": info[g] for g in RATES},
            "growth_rates": {f"{g:g}": (None if fits[g] is None else fits[g].rate) for g in RATES},
            "sigma_r_stability": {f"{g:g}": float(s) for g, s in zip(RATES, sigma)}}
    table = VerdictTable("figure8", verdicts, meta=meta)
    table.meta["wall_s"] = clock.seconds
    return table.finish(out, f"wall {clock.seconds:.1f} s; ")


if __name__ == "__main__":
    sys.exit(po.run_main(main))
