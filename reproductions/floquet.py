"""Floquet exponents of layered states beside the string model and the simulations (``make floquet``).

Beyond the paper (issue 15): the sheared square lattice of N = 25, 36, 81, 100
(monodromy over one period, :func:`sdrepro.floquet.lattice_floquet`) and a
layered state relaxed at the rate under study (finite-time Lyapunov exponent,
:func:`sdrepro.floquet.layered_ftle`), with the simulations' full SD model.

Writes under ``results/floquet/`` (:func:`sdrepro.paths.figure_dir`):

* ``floquet.png``: σ [1/strain] vs γ̇ [1/s]: the string model of section 3.3
  (least stable pair mode, both rotation readings), the lattice's leading
  in-layer exponent and its layer-mode sector (p = 0) per N, the layered
  state's FTLE with its error, and the measured Δy_D growth rates of
  figures 8 (N = 25) and 16 (20 1/s, each N) read from ``results/`` (marked
  absent when those results are not there; never retyped);
* ``floquet.csv`` (one row per base, N, rate) and ``floquet.json`` (all of it,
  the ``sdrepro floquet --json`` summaries per base and N, the measured rates
  and where they came from, the cost);
* ``verdicts.json``: the extension claims X1-X3 of ``reference_data/claims.toml``
  (not the paper's).

Every finished point is cached in ``results/floquet/points/`` (atomic JSON),
so an interrupted run resumes; points run in ``--jobs`` processes.
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from sdrepro import floquet as fq  # noqa: E402
from sdrepro import stability as st  # noqa: E402
from sdrepro.cli_stability import dumps  # noqa: E402
from sdrepro.parameters import paper_values  # noqa: E402
from sdrepro.paths import figure_dir, results_root  # noqa: E402
from sdrepro.validation import (VerdictTable, atomic_write_text, judge_all_in_band,  # noqa: E402
                                load_claims, load_deviations, not_run)

#: Lattice rates per N [1/s]: bracketing the zero crossings (N = 81, 100: fewer, for cost).
LATTICE_RATES = {
    25: (5.0, 8.0, 10.0, 12.0, 15.0, 20.0, 30.0, 50.0, 100.0),
    36: (5.0, 8.0, 10.0, 12.0, 15.0, 20.0, 30.0, 100.0),
    81: (10.0, 15.0, 20.0, 30.0),
    100: (10.0, 15.0, 20.0, 30.0),
}
#: Layered-state FTLE rates per N [1/s]: the claims' rates and 12, 15 for the zero crossing (N = 25); 20 for N = 36 (N = 81, 100: cost).
LAYERED_RATES = {25: (12.0, 15.0, 20.0, 30.0, 100.0), 36: (20.0,)}
#: The rates of claim X1 (N = 25) and X2 (20 1/s, N = 36, 81, 100).
X1_RATES = (20.0, 30.0, 100.0)
X2_SIZES = (36, 81, 100)


def _point_path(out: Path, kind: str, n: int, rate: float) -> Path:
    return out / "points" / f"{kind}_n{n}_{rate:g}.json"


def _compute(task) -> dict:
    kind, n, rate, path = task
    d = fq.lattice_point(n, rate) if kind == "lattice" else fq.layered_point(n, rate)
    atomic_write_text(Path(path), dumps(d) + "\n")
    return d


def measured_growth(results: Path) -> dict:
    """Δy_D growth rates [1/strain] from figure 8 (N = 25) and figure 16 (20 1/s), if present."""
    out = {"figure8": {}, "figure16": {}, "sources": {}}
    f8 = results / "figure8" / "growth_rates.csv"
    if f8.is_file():
        with open(f8) as fh:
            for row in csv.DictReader(fh):
                if row.get("fitted_rate"):
                    out["figure8"][float(row["shear_rate_1_per_s"])] = float(row["fitted_rate"])
        out["sources"]["figure8"] = str(f8)
    else:
        out["sources"]["figure8"] = f"absent ({f8} not found: run make figure8)"
    f16 = results / "figure15" / "verdicts.json"
    if f16.is_file():
        z5 = json.loads(f16.read_text()).get("verdicts", {}).get("Z5_doublets_all_N", {}).get("value") or {}
        for n, v in z5.items():
            if isinstance(v, dict) and v.get("rate") is not None:
                out["figure16"][int(n)] = float(v["rate"])
        out["sources"]["figure16"] = str(f16)
    else:
        out["sources"]["figure16"] = f"absent ({f16} not found: run make figure15)"
    return out


def simulated_critical_rates(results: Path) -> dict:
    """Critical rates [1/s] of the simulations: V4 (N = 25, figure 3), Z3 (N = 36, figure 14)."""
    out, sources = {}, {}
    for n, fig, cid in ((25, "figure3", "V4_critical_shear_rate_N25"), (36, "figure14", "Z3_critical_N36")):
        path = results / fig / "verdicts.json"
        if path.is_file():
            v = json.loads(path.read_text()).get("verdicts", {}).get(cid, {}).get("value")
            if isinstance(v, (int, float)) and math.isfinite(v):
                out[n] = float(v)
            sources[n] = f"{path} ({cid})"
        else:
            sources[n] = f"absent ({path} not found)"
    return {"rates": out, "sources": sources}


def string_model(rates: np.ndarray) -> dict:
    """Least stable pair-mode σ_r [1/strain] of section 3.3, per rotation reading."""
    pv = paper_values()
    out = {}
    for rot in st.ROTATION_READINGS:
        layer = st.SlidingLayer(rotation=rot)
        res = st.sweep(layer, rates, pv.gdot_star_per_gdot)
        out[rot] = {"sigma": res.eigenvalues[:, 2].tolist(), "critical_shear_rate": res.critical_shear_rate}
    return out


def verdicts(summaries: dict, measured: dict, sim_crit: dict) -> VerdictTable:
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
                for g in X1_RATES}
        table.add(judge_all_in_band("X1_floquet_vs_growth_N25", vals, claims=claims, deviations=deviations,
                                    reason="lattice leading in-layer exponent / fitted Delta y_D growth "
                                           "(figure 8); " + ", ".join(
                                        f"{g:g}: {sigma(25, g)} vs {f8.get(g)}" for g in X1_RATES)
                                    + "; beside it (not judged) the layered-state FTLE: " + ", ".join(
                                        f"{g:g}: {layered(25, g)}" for g in X1_RATES)))
    f16 = measured["figure16"]
    missing = [n for n in X2_SIZES if n not in f16 or sigma(n, 20.0) is None]
    if missing:
        table.add(not_run("X2_floquet_vs_growth_sizes",
                          f"no measured 20 1/s growth or no lattice exponent for N = {missing} "
                          f"({measured['sources']['figure16']})", claims=claims))
    else:
        vals = {str(n): sigma(n, 20.0) / f16[n] for n in X2_SIZES}
        table.add(judge_all_in_band("X2_floquet_vs_growth_sizes", vals, claims=claims, deviations=deviations,
                                    reason="lattice leading in-layer exponent at 20 1/s / fitted Delta y_D "
                                           "growth (figure 16); " + ", ".join(
                                        f"N = {n}: {sigma(n, 20.0)} vs {f16[n]}" for n in X2_SIZES)
                                    + "; beside it (not judged) the layered-state FTLE at 20 1/s: " + ", ".join(
                                        f"N = {n}: {layered(n, 20.0)}" for n in X2_SIZES)))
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


def figure(summaries: dict, model: dict, model_rates: np.ndarray, measured: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.6, 5.4))
    for rot, ls in (("translational", "-"), ("torque_free", "--")):
        ax.plot(model_rates, model[rot]["sigma"], color="k", ls=ls, lw=1,
                label=f"string model, {rot} ({model[rot]['critical_shear_rate']:.1f} 1/s)")
    colors = {25: "C0", 36: "C1", 81: "C2", 100: "C3"}
    for (kind, n), s in sorted(summaries.items(), key=lambda kv: (kv[0][0], kv[0][1])):
        c = colors.get(n, "C4")
        if kind == "lattice":
            ax.plot(s["rates"], s["leading_exponent"], "o-", color=c, ms=4, lw=1,
                    label=f"lattice N = {n}, in-layer (crit. {s['critical_rate']['rate']:.3g} 1/s)")
            ax.plot(s["rates"], s["sectors"]["p=0"], "^:", color=c, ms=3, lw=0.8,
                    label=f"lattice N = {n}, layer modes p = 0")
        else:
            ax.errorbar(s["rates"], s["leading_exponent"], yerr=s["error"], fmt="s", color=c, ms=6,
                        mfc="none", capsize=3, label=f"layered state N = {n}, FTLE")
    f8 = measured["figure8"]
    if f8:
        ax.plot(list(f8), list(f8.values()), "k*", ms=9, label="measured Δy_D growth, fig. 8 (N = 25)")
    f16 = measured["figure16"]
    for n, v in f16.items():
        ax.plot([20.0], [v], "D", color=colors.get(n, "C4"), mec="k", ms=6,
                label=f"measured Δy_D growth, fig. 16 (N = {n})")
    absent = [k for k in ("figure8", "figure16") if measured["sources"][k].startswith("absent")]
    ax.axhline(0.0, color="0.4", lw=0.6)
    ax.set_xscale("log")
    ax.set_ylim(-1.5, 1.0)
    ax.set_xlabel(r"$\dot\gamma$ [s$^{-1}$]")
    ax.set_ylabel(r"$\sigma$ [per strain]")
    title = "Floquet exponents of layered states (full SD) vs the string model"
    if absent:
        title += "\nmeasured growth rates absent: " + ", ".join(absent) + " not in results/"
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=6, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", default=None, help="results root (default: sdrepro.paths rule)")
    parser.add_argument("--sizes", default="25,36,81,100", help="lattice N to analyse")
    parser.add_argument("--layered-sizes", default="25,36", help="N of the layered-state FTLE")
    parser.add_argument("--jobs", type=int, default=2, help="processes")
    parser.add_argument("--no-plot", action="store_true")
    args = parser.parse_args(argv)
    try:
        sizes = [int(v) for v in args.sizes.split(",") if v]
        lsizes = [int(v) for v in args.layered_sizes.split(",") if v]
    except ValueError:
        print("floquet: --sizes/--layered-sizes: comma-separated integers expected", file=sys.stderr)
        return 2
    bad = [n for n in sizes if n not in LATTICE_RATES] + [n for n in lsizes if n not in LAYERED_RATES]
    if bad or args.jobs < 1:
        print(f"floquet: sizes {bad} have no rate set (lattice: {sorted(LATTICE_RATES)}, layered: "
              f"{sorted(LAYERED_RATES)}), or --jobs < 1", file=sys.stderr)
        return 2
    out = figure_dir("floquet", results=args.results)
    results = results_root(args.results)
    t0 = time.perf_counter()
    tasks = [("lattice", n, r) for n in sizes for r in LATTICE_RATES[n]]
    tasks += [("layered", n, r) for n in lsizes for r in LAYERED_RATES[n]]
    points, todo = {}, []
    for kind, n, r in tasks:
        p = _point_path(out, kind, n, r)
        if p.is_file():
            points[(kind, n, r)] = json.loads(p.read_text())
        else:
            todo.append((kind, n, r, str(p)))
    # longest first (layered, then large N), so that the two processes finish together
    todo.sort(key=lambda t: (t[0] != "layered", -t[1]))
    print(f"floquet: {len(points)} points cached, {len(todo)} to compute ({args.jobs} processes)", flush=True)
    if todo:
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            for task, d in zip(todo, pool.map(_compute, todo)):
                points[task[:3]] = d
                err = "" if d["error"] is None else f" +- {d['error']:.4f}"
                print(f"  {task[0]:8s} N = {task[1]:3d} {task[2]:5g} 1/s: sigma = {d['leading_exponent']:+.4f}"
                      f"{err} (p = {d['leading_sector']}), {d['wall_s']:.0f} s", flush=True)
    summaries = {}
    for kind, n in sorted({(k, n) for k, n, _ in tasks}):
        pts = [d for (k, nn, _), d in points.items() if k == kind and nn == n]
        summaries[(kind, n)] = fq.summarise(pts, kind, dt=1e-3, t_inv=0.1, eps=fq.DEFAULT_EPS)
    measured = measured_growth(results)
    sim_crit = simulated_critical_rates(results)
    model_rates = np.geomspace(5.0, 100.0, 60)
    model = string_model(model_rates)
    table = verdicts(summaries, measured, sim_crit)
    rows = [["base", "n", "shear_rate_1_per_s", "leading_exponent", "leading_sector", "error",
             "layer_modes_p0", "neutral_max_abs", "wall_s"]]
    for (kind, n), s in sorted(summaries.items()):
        for k, r in enumerate(s["rates"]):
            d = s["points"][k]
            rows.append([kind, n, r, d["leading_exponent"], d["leading_sector"],
                         "" if d["error"] is None else d["error"],
                         d["sectors"].get("p=0", ""), "" if d["neutral_max_abs"] is None else d["neutral_max_abs"],
                         d["wall_s"]])
    atomic_write_text(out / "floquet.csv", "\n".join(",".join(str(v) for v in row) for row in rows) + "\n")
    wall = time.perf_counter() - t0
    s6_rates = np.array([12.0, 15.0, 20.0, 30.0, 100.0])
    s6_model = string_model(s6_rates)

    def at(kind, n, r):
        sm = summaries.get((kind, n))
        return sm["leading_exponent"][sm["rates"].index(r)] if sm and r in sm["rates"] else None

    s6 = {f"{r:g}": {"string_model_translational": s6_model["translational"]["sigma"][k],
                     "string_model_torque_free": s6_model["torque_free"]["sigma"][k],
                     "lattice_n25": at("lattice", 25, r), "layered_n25": at("layered", 25, r),
                     "measured_figure8": measured["figure8"].get(r)}
          for k, r in enumerate(s6_rates)}
    doc = {
        "note": "beyond the paper: Floquet exponents of layered states with the full SD model (issue 15)",
        "S6_beside": {"note": "S6 (judged by make figure8 with the string model as the paper states it, "
                              "the 4 x 4 translational reading) beside the Floquet exponents [1/strain]",
                      "per_rate": s6},
        "summaries": {f"{kind}_n{n}": {k: v for k, v in s.items() if k != "points"} | {
            "points": [{k: v for k, v in d.items() if k != "growth"} for d in s["points"]]}
            for (kind, n), s in summaries.items()},
        "layered_growth_per_period": {f"n{n}_{d['rate']:g}": d.get("growth")
                                      for (kind, n), s in summaries.items() if kind == "layered"
                                      for d in s["points"]},
        "string_model": {"rates": model_rates.tolist(), **model},
        "measured_growth": {"figure8": {f"{k:g}": v for k, v in measured["figure8"].items()},
                            "figure16": {str(k): v for k, v in measured["figure16"].items()},
                            "sources": measured["sources"]},
        "simulated_critical_rates": {"rates": {str(k): v for k, v in sim_crit["rates"].items()},
                                     "sources": {str(k): v for k, v in sim_crit["sources"].items()}},
        "verdicts": {v.claim_id: v.as_dict() for v in table.verdicts},
        "cost": {"wall_s_this_call": wall, "points_computed": len(todo), "jobs": args.jobs,
                 "wall_s_per_point": {f"{k}_n{n}_{r:g}": d["wall_s"] for (k, n, r), d in points.items()}},
    }
    atomic_write_text(out / "floquet.json", dumps(doc) + "\n")
    if not args.no_plot:
        figure(summaries, model, model_rates, measured, out / "floquet.png")
    table.write_json(out / "verdicts.json")
    print(table.format())
    for (kind, n), s in sorted(summaries.items()):
        c = s["critical_rate"]
        print(f"  {kind:8s} N = {n:3d}: critical rate {c['rate']:.4g} 1/s ({c['status']}); sigma = "
              + ", ".join(f"{r:g}: {v:+.4f}" for r, v in zip(s["rates"], s["leading_exponent"])))
    print(f"outputs in {out}/ ({wall:.0f} s)")
    return 1 if table.misses else 0


if __name__ == "__main__":
    sys.exit(main())
