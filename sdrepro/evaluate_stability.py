"""Evaluators of the stability claims: S1-S5 (paper section 3.3) and the extension claims X1-X3.

They turn the observables of :func:`sdrepro.stability.paper_summary` and of the
Floquet protocol (:mod:`sdrepro.protocols.floquet`) into a
:class:`~sdrepro.validation.VerdictTable` against ``reference_data/claims.toml``;
their rule parameters (S2 tolerances, the rates of X1 and X2) come from the
``[stability]`` and ``[floquet]`` tables of ``reference_data/rules.toml``
(:func:`sdrepro.validation.load_rules`). Beside :mod:`sdrepro.evaluate` (the
rheology and onset evaluators), kept apart because nothing else shares them.

Units: shear rates in s⁻¹, growth rates and Floquet exponents per unit strain,
eigenvalues σ in units of γ̇ (sdrepro.stability).
"""
from __future__ import annotations

import math

import numpy as np

from sdrepro import stability as st
from sdrepro.validation import VerdictTable, judge, judge_all_in_band, load_claims, load_deviations, load_rules, not_run


def stability_verdicts(summary: dict) -> VerdictTable:
    """Verdicts on claims S1-S5 from :func:`sdrepro.stability.paper_summary`."""
    rules = load_rules()["stability"]
    imag_tol, neutral_tol = rules["s2_imag_tol"].value, rules["s2_neutral_tol"].value
    claims, deviations = load_claims(), load_deviations()
    table = VerdictTable("stability", meta={"lubrication_model": summary["lubrication_model"]["name"],
                                            "rotation_reading": summary["rotation_reading"]["name"]})

    def add(cid, value, **kw):
        table.add(judge(cid, value, claims=claims, deviations=deviations, **kw))

    add("S1_adjacent_layer_integral", summary["integral_over_R0"],
        reason=f"quad on the analytic integrand derivative; second method (d/dy' of eqs. 12+13) "
               f"gives {summary['integral_over_R0_check']:.10f}")
    rates = np.array(summary["shear_rates"])
    in_paper_range = rates <= rules["s2_max_rate"].value
    ev = np.array(summary["eigenvalues"])[in_paper_range]
    seps = [min(abs(a - b) for i, a in enumerate(row) for b in row[i + 1:]) for row in ev]
    neutral = float(np.max(np.abs(ev[:, 0])))
    s2_ok = summary["max_imag"] <= imag_tol and min(seps) > 0.0 and neutral < neutral_tol
    add("S2_modes", {"max_imag": summary["max_imag"], "min_separation": float(min(seps)),
                     "neutral_max_abs": neutral}, passed=s2_ok,
        reason="4 real eigenvalues at every rate of 1..100 1/s, distinct on the grid, "
               "one neutral (uniform x translation)")
    table_text = "; ".join(
        (f"{row['rotation']}/{row['model']}={row['critical_shear_rate']:.2f}" if row["rotation"]
         else f"{row['model']}={row['critical_shear_rate']:.2f}")
        if row["status"] in ("ok", "paper") else f"{row['rotation']}/{row['model']}=n/a"
        for row in summary["sensitivity"])
    add("S3_critical_shear_rate", summary["critical_shear_rate"],
        reason=f"brentq on the least stable sigma, rotation reading "
               f"{summary['rotation_reading']['name']} (the default: eqs. 15-17 are written with "
               f"4-component vectors and a 4 x 4 R, angular positions neglected; README, stability), "
               f"lubrication {summary['lubrication_model']['name']}; sensitivity [1/s]: {table_text}")
    vec = summary["most_unstable_eigenvector_at_100"]
    add("S4_unstable_mode_shape", [round(v, 6) for v in vec], passed=st.sign_pattern_ok(vec),
        reason="(x1, y1, x2, y2), particle 1 upstream; pattern (+a, +b, -a, -b)")
    add("S5_jacobian_check", max(summary["jacobian_check"]["max"].values()),
        reason=f"max over matrix/eigenvalues/eigenvectors at 1, 40, 100 1/s, FD step 1e-4; "
               f"{summary['jacobian_method']}")
    return table


def floquet_verdicts(summaries: dict, measured: dict, sim_crit: dict) -> VerdictTable:
    """Verdicts on the extension claims X1-X3 (not the paper's).

    Args:
        summaries: ``(base, n) -> sdrepro.floquet.summarise(...)`` with base "lattice"
            or "layered".
        measured: :func:`sdrepro.protocols.floquet.measured_growth` (Δy_D growth rates
            [1/strain] of figures 8 and 16, with their sources).
        sim_crit: :func:`sdrepro.protocols.floquet.simulated_critical_rates` [1/s].

    A claim without its measured inputs is "not run", never a miss.
    """
    rules = load_rules()["floquet"]
    x1_rates = tuple(float(r) for r in rules["x1_rates"].value)
    x2_sizes = tuple(int(n) for n in rules["x2_sizes"].value)
    x2_rate = float(rules["x2_rate"].value)
    claims, deviations = load_claims(), load_deviations()
    table = VerdictTable("floquet", meta={"note": "extension claims, not the paper's"})
    lat = {n: s for (kind, n), s in summaries.items() if kind == "lattice"}

    def sigma(n, rate):
        s = lat.get(n)
        if s is None or rate not in s["rates"]:
            return None
        return s["leading_exponent"][s["rates"].index(rate)]

    def layered(n, rate):
        s = summaries.get(("layered", n))
        if s is None or rate not in s["rates"]:
            return None
        k = s["rates"].index(rate)
        return f"{s['leading_exponent'][k]:.4f} +- {s['error'][k]:.4f}"

    f8 = measured["figure8"]
    if not f8:
        table.add(not_run("X1_floquet_vs_growth_N25", f"measured growth rates {measured['sources']['figure8']}",
                          claims=claims))
    else:
        vals = {f"{g:g}": (sigma(25, g) / f8[g] if sigma(25, g) is not None and g in f8 and f8[g] else math.nan)
                for g in x1_rates}
        table.add(judge_all_in_band("X1_floquet_vs_growth_N25", vals, claims=claims, deviations=deviations,
                                    reason="lattice leading in-layer exponent / fitted Delta y_D growth "
                                           "(figure 8); " + ", ".join(
                                        f"{g:g}: {sigma(25, g)} vs {f8.get(g)}" for g in x1_rates)
                                    + "; beside it (not judged) the layered-state FTLE: " + ", ".join(
                                        f"{g:g}: {layered(25, g)}" for g in x1_rates)))
    f16 = measured["figure16"]
    missing = [n for n in x2_sizes if n not in f16 or sigma(n, x2_rate) is None]
    if missing:
        table.add(not_run("X2_floquet_vs_growth_sizes",
                          f"no measured {x2_rate:g} 1/s growth or no lattice exponent for N = {missing} "
                          f"({measured['sources']['figure16']})", claims=claims))
    else:
        vals = {str(n): sigma(n, x2_rate) / f16[n] for n in x2_sizes}
        table.add(judge_all_in_band("X2_floquet_vs_growth_sizes", vals, claims=claims, deviations=deviations,
                                    reason=f"lattice leading in-layer exponent at {x2_rate:g} 1/s / fitted "
                                           "Delta y_D growth (figure 16); " + ", ".join(
                                        f"N = {n}: {sigma(n, x2_rate)} vs {f16[n]}" for n in x2_sizes)
                                    + f"; beside it (not judged) the layered-state FTLE at {x2_rate:g} 1/s: "
                                    + ", ".join(f"N = {n}: {layered(n, x2_rate)}" for n in x2_sizes)))
    crit = sim_crit["rates"]
    if not crit:
        table.add(not_run("X3_floquet_critical_rate", f"no simulated critical rate: {sim_crit['sources']}",
                          claims=claims))
    else:
        vals = {}
        for n, c in crit.items():
            fc = lat.get(n, {}).get("critical_rate", {}).get("rate", math.nan)
            vals[str(n)] = fc / c if fc == fc else math.nan
        table.add(judge_all_in_band("X3_floquet_critical_rate", vals, claims=claims, deviations=deviations,
                                    reason="zero crossing of the lattice leading in-layer exponent / the "
                                           "simulation's critical rate (V4, Z3); " + ", ".join(
                                        f"N = {n}: {lat.get(n, {}).get('critical_rate')} vs {c}"
                                        for n, c in crit.items())))
    return table
