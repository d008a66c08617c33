"""Reproduce paper section 3.2, figure 8: exponential growth of Delta y_D (``make figure8``).

For 12, 15, 20, 30 and 100 s^-1 (runs from the ordered 10 s^-1 state, overlap
repulsion on; shared with figure 6), Delta y_D(t) of one pair followed from
the start of the run (:func:`_onset_common.choose_doublet`: the most rotated
doublet near the onset, or, without an onset in the run, the in-layer pair of
largest final |dy|), drawn on a log axis.

Growth window rule (:func:`sdrepro.analysis.growth.growth_window`): the
longest window, ending before the saturation break of the two-segment fit of
ln Delta y_D, whose log-linear fit has R^2 >= 0.95; claim D1 also requires
>= 1 decade of growth in it. D2: fitted rates increasing with shear rate
(ties within one combined standard error). D3: level of the saturation break
for 20, 30, 100 s^-1. D4: 30 and 100 s^-1 rerun with AB4 dt = 1e-3 without
overlap repulsion for 75 and 40 strain units, fitted over the reference's
window clipped to the check run; relative rate difference.

S6 (section 3.3, figure 12): the fitted rates are plotted over the stability
analysis's least-stable sigma_r(gdot) (:mod:`sdrepro.stability`, its default
lubrication model); the claim passes when, at every rate, sigma_r > 0 and the
fitted rate is within a factor 10 of it, and both increase with the rate.

Writes ``figure8.png``, ``figure8_vs_stability.png``, ``figure8.csv`` (rate,
t, Delta y_D), ``growth_rates.csv`` and ``verdicts.json`` under
``results/figure8``.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402

import _onset_common as oc  # noqa: E402
from sdrepro.analysis import growth as _grow  # noqa: E402
from sdrepro.analysis.doublets import track_pair  # noqa: E402
from sdrepro.analysis.evaluate import MIN_GROWTH_DECADES, evaluate_doublets  # noqa: E402
from sdrepro.validation import VerdictTable, judge, load_claims, load_deviations  # noqa: E402

RATES = (12.0, 15.0, 20.0, 30.0, 100.0)
#: S6: "same order of magnitude" read as a ratio within [1/10, 10].
S6_FACTOR = 10.0
#: Lubrication model of the stability analysis (that of ``make stability``).
STABILITY_MODEL = "near_field"
#: Column of ``sdrepro.stability.MODE_LABELS``: "pair, least stable".
PAIR_MODE = 2


def stability_rates(rates) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-stable sigma_r [gdot] at ``rates`` and on a 1..120 1/s curve (sdrepro.stability)."""
    from sdrepro import stability as st
    from sdrepro.parameters import paper_values

    pv = paper_values()
    layer = st.SlidingLayer(tau=pv.tau, phi_a=pv.phi_a, lubrication=STABILITY_MODEL)
    jac = layer.jacobian()
    curve = np.geomspace(1.0, 120.0, 80)
    s_curve = st.sweep(layer, curve, pv.gdot_star_per_gdot, jac=jac).eigenvalues[:, PAIR_MODE]
    s_at = st.sweep(layer, np.asarray(rates, float), pv.gdot_star_per_gdot,
                    jac=jac).eigenvalues[:, PAIR_MODE]
    return s_at, curve, s_curve


def d1_d2(fits: dict, claims, deviations) -> list:
    """D1 and D2 as in :func:`sdrepro.analysis.evaluate.evaluate_doublets`, but on
    fits with the window floor :data:`_onset_common.MIN_FIT_POINTS`."""
    ok = all(f is not None and f.decades >= MIN_GROWTH_DECADES for f in fits.values())
    out = [judge("D1_exponential_growth", {g: oc.fit_summary(f) for g, f in fits.items()},
                 passed=ok, claims=claims, deviations=deviations,
                 reason=f"longest window of >= {oc.MIN_FIT_POINTS} samples (5 strain) with "
                        f"R^2 >= 0.95 before the saturation break, >= {MIN_GROWTH_DECADES} "
                        f"decade(s), at every rate")]
    good = {g: f for g, f in fits.items() if f is not None}
    if len(good) >= 2:
        gs = sorted(good)
        inc, notes = _grow.rates_increasing([good[g].rate for g in gs],
                                            [good[g].stderr for g in gs])
        missing = [g for g in fits if fits[g] is None]
        if missing:
            notes.append(f"no growth window at {missing}")
        out.append(judge("D2_rate_increasing", {g: good[g].rate for g in gs},
                         passed=inc and not missing, claims=claims, deviations=deviations,
                         reason="; ".join(notes) or "non-decreasing within 1 combined standard "
                                                    "error, last > first"))
    else:
        out.append(judge("D2_rate_increasing", {g: oc.fit_summary(f) for g, f in fits.items()},
                         passed=False, claims=claims, deviations=deviations,
                         reason="fewer than two rates with a growth window"))
    return out


def main(argv: list[str] | None = None) -> int:
    p = oc.base_parser(__doc__.splitlines()[0], "figure8")
    p.add_argument("--no-d4", action="store_true", help="skip the dt = 1e-3 reruns of claim D4")
    p.add_argument("--no-plot", action="store_true")
    args = p.parse_args(argv)
    clock = oc.Clock()
    (out, runs_dir), quiet = oc.output_dirs(args), not args.verbose
    out.mkdir(parents=True, exist_ok=True)
    start = oc.ordered_start(runs_dir, args.fidelity, quiet=quiet)
    eta0 = oc.ordered_eta(start)
    series, info, runs = {}, {}, {}
    for g in RATES:
        run = oc.supercritical(runs_dir, args.fidelity, g, start, quiet=quiet)
        onset = oc.onset_of(run, eta0)
        track, how, found = oc.choose_doublet(run.traj, onset)
        series[g] = oc.growth_series(track)
        runs[g] = run
        info[g] = {"run": run.name, "onset": onset, "pair": list(track.members), "how": how,
                   "doublets_found": len(found), "initial_delta_y": float(track.delta_y[0])}
    claims, deviations = load_claims(), load_deviations()
    dt_check = None
    if not args.no_d4:
        dt_check = {}
        for g in oc.D4_DURATIONS[args.fidelity]:
            chk = oc.d4_check(runs_dir, args.fidelity, g, start, quiet=quiet)
            i, j = info[g]["pair"]
            tr = track_pair(chk.traj, i, j, break_distance=oc.BREAK_DISTANCE)
            dt_check[g] = (series[g], oc.growth_series(tr))
            info[g]["d4_run"] = chk.name
    try:
        verdicts = evaluate_doublets(series, dt_check=dt_check, claims=claims,
                                     deviations=deviations)
    except ValueError as exc:  # D4 reference without a growth window
        verdicts = evaluate_doublets(series, claims=claims, deviations=deviations)
        verdicts.append(judge("D4_dt_independence", math.nan, claims=claims, deviations=deviations,
                              reason=f"reference run has no growth window: {exc}"))
    fits = {g: oc.fit_growth(*series[g]) for g in RATES}
    # D1, D2 with the window floor; D3, D4 from the analysis evaluator
    verdicts = d1_d2(fits, claims, deviations) + [
        v for v in verdicts if v.claim_id not in ("D1_exponential_growth", "D2_rate_increasing")]
    sigma, curve, s_curve = stability_rates(RATES)
    rates_fit = {g: (None if f is None else f.rate) for g, f in fits.items()}
    ratios = {g: (rates_fit[g] / s if rates_fit[g] is not None and s > 0 else math.nan)
              for g, s in zip(RATES, sigma)}
    inc_fit = all(v is not None for v in rates_fit.values()) and \
        _grow.rates_increasing([fits[g].rate for g in RATES], [fits[g].stderr for g in RATES])[0]
    s6_ok = bool(inc_fit and np.all(np.diff(sigma) > 0)
                 and all(math.isfinite(r) and 1 / S6_FACTOR <= r <= S6_FACTOR
                         for r in ratios.values()))
    s6 = {f"{g:g}": {"fitted": rates_fit[g], "sigma_r": float(s),
                     "ratio": oc.finite_or_none(ratios[g])} for g, s in zip(RATES, sigma)}
    verdicts.append(judge("S6_growth_vs_simulation", s6, passed=s6_ok, claims=claims,
                          deviations=deviations,
                          reason=f"sigma_r > 0 and fitted/sigma_r in [1/{S6_FACTOR:g}, "
                                 f"{S6_FACTOR:g}] at every rate, both increasing; stability "
                                 f"lubrication model {STABILITY_MODEL}"))
    oc.write_csv(out / "figure8.csv", ["shear_rate_1_per_s", "t", "delta_y_d"],
                 [(g, t, y) for g in RATES for t, y in zip(*series[g])])
    oc.write_csv(out / "growth_rates.csv",
                 ["shear_rate_1_per_s", "fitted_rate", "stderr", "r2", "t_start", "t_stop",
                  "decades", "sigma_r_stability", "pair", "how", "onset"],
                 [(g, *(("", "", "", "", "", "") if fits[g] is None else
                        (fits[g].rate, fits[g].stderr, fits[g].r2, fits[g].t_start, fits[g].t_stop,
                         fits[g].decades)),
                   float(s), "-".join(map(str, info[g]["pair"])), info[g]["how"], info[g]["onset"])
                  for g, s in zip(RATES, sigma)])
    if not args.no_plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(6.4, 4.8))
        for k, g in enumerate(RATES):
            t, y = series[g]
            ax.semilogy(t, np.maximum(y, 1e-300), lw=0.8, color=f"C{k}",
                        label=f"{g:g} 1/s ({info[g]['how']})")
            f = fits[g]
            if f is not None:
                tt = np.linspace(f.t_start, f.t_stop, 20)
                ax.semilogy(tt, f(tt), ls="--", lw=1.2, color=f"C{k}")
        if dt_check:
            for g, (_, (t, y)) in dt_check.items():
                ax.semilogy(t, np.maximum(y, 1e-300), ls=":", lw=1.5, color="k")
        ax.set_xlabel("t")
        ax.set_ylabel(r"$\Delta y_D$")
        ax.set_title(f"Figure 8 (fidelity {args.fidelity}); dotted: D4 dt = 1e-3 reruns",
                     fontsize=9)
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
        ax.set_yscale("symlog", linthresh=0.1)   # as figure 12 (reproductions/stability.py)
        ax.set_xlabel(r"$\dot\gamma$ [s$^{-1}$]")
        ax.set_ylabel(r"growth rate [$\dot\gamma$]")
        ax.set_title("S6: simulated growth rates over the stability eigenvalue (figure-12 style)",
                     fontsize=9)
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(out / "figure8_vs_stability.png", dpi=120)
        plt.close(fig)
    meta = {"fidelity": args.fidelity, "wall_s": clock.seconds, "ordered_start": start.name,
            "eta0": eta0,
            "pairs": {f"{g:g}": info[g] for g in RATES},
            "growth_rates": {f"{g:g}": rates_fit[g] for g in RATES},
            "sigma_r_stability": {f"{g:g}": float(s) for g, s in zip(RATES, sigma)}}
    table = VerdictTable("figure8", verdicts, meta=meta)
    table.meta["wall_s"] = clock.seconds
    table.write_json(out / "verdicts.json")
    print(table.format())
    print(f"wall {clock.seconds:.1f} s; outputs in {out}/")
    return 1 if table.misses else 0


if __name__ == "__main__":
    sys.exit(oc.run_main(main))
