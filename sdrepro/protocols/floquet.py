"""The Floquet protocol of ``make floquet`` (beyond the paper, issue 15).

Floquet exponents of layered states with the simulations' full SD model, beside the
string model of section 3.3 and the measured Δy_D growth rates:

* the sheared square lattice of N = 25, 36, 81, 100: monodromy over one period
  (:func:`sdrepro.floquet.lattice_point`);
* a layered state relaxed at the rate under study: finite-time Lyapunov exponent
  (:func:`sdrepro.floquet.layered_point`);
* the string model of section 3.3 (least stable pair mode, both rotation readings,
  :func:`string_model`);
* the measured growth rates of figures 8 (N = 25) and 16 (20 1/s, each N) and the
  simulated critical rates (V4, Z3), read from ``results/`` when there
  (:func:`measured_growth`, :func:`simulated_critical_rates`; never retyped).

The rate sets per N are the ``[floquet]`` table of ``reference_data/rules.toml``
(:func:`lattice_rates`, :func:`layered_rates`). Every finished point is cached in
``<out>/points/`` (atomic JSON), so an interrupted run resumes; points run in
``jobs`` processes. The claims X1-X3 are judged by
:func:`sdrepro.evaluate_stability.floquet_verdicts`.

Units: shear rates in 1/s; exponents and growth rates per unit strain.
"""
from __future__ import annotations

import csv
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from sdrepro import floquet as fq
from sdrepro import stability as st
from sdrepro.cli_stability import dumps
from sdrepro.parameters import paper_values
from sdrepro.paths import figure_dir, results_root
from sdrepro.validation import VerdictTable, atomic_write_text, load_rules

#: Rates [1/s] of the string-model curve in the figure and ``floquet.json``.
MODEL_RATES = np.geomspace(5.0, 100.0, 60)
#: The onset rates of section 3.2 (figure 8) at which ``S6_beside`` lists every model [1/s].
S6_RATES = np.array([12.0, 15.0, 20.0, 30.0, 100.0])
#: Time step [strain] and inverse-stiffness time of the points (sdrepro.floquet defaults).
DT, T_INV = 1e-3, 0.1


def _rates(prefix: str) -> dict[int, tuple[float, ...]]:
    table = load_rules()["floquet"]
    return {int(name[len(prefix):]): tuple(float(r) for r in entry.value)
            for name, entry in table.items() if name.startswith(prefix)}


def lattice_rates() -> dict[int, tuple[float, ...]]:
    """N -> lattice rates [1/s] (``[floquet.lattice_rates_nN]`` of rules.toml)."""
    return _rates("lattice_rates_n")


def layered_rates() -> dict[int, tuple[float, ...]]:
    """N -> layered-state FTLE rates [1/s] (``[floquet.layered_rates_nN]`` of rules.toml)."""
    return _rates("layered_rates_n")


def check_request(sizes: Sequence[int], layered_sizes: Sequence[int], jobs: int) -> None:
    """Raise ValueError (naming the sizes and the known ones) before any work."""
    lat, lay = lattice_rates(), layered_rates()
    bad = [n for n in sizes if n not in lat] + [n for n in layered_sizes if n not in lay]
    if bad or jobs < 1:
        raise ValueError(f"sizes {bad} have no rate set (lattice: {sorted(lat)}, layered: "
                         f"{sorted(lay)}), or --jobs < 1")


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


@dataclass
class FloquetRun:
    """What :func:`run_floquet` measured.

    Attributes:
        out: the output folder (``results/floquet``).
        summaries: ``(base, n) -> sdrepro.floquet.summarise(...)``, base "lattice" or "layered".
        points: ``(base, n, rate) -> point dict`` (cached or computed now).
        computed: points computed in this call (the rest came from the cache).
        jobs: processes used.
        measured, sim_crit: :func:`measured_growth`, :func:`simulated_critical_rates`.
        model: :func:`string_model` on :data:`MODEL_RATES`.
        wall_s: wall time of this call [s].
    """

    out: Path
    summaries: dict
    points: dict
    computed: int
    jobs: int
    measured: dict
    sim_crit: dict
    model: dict
    wall_s: float


def _print(message: str) -> None:
    print(message, flush=True)


def run_floquet(sizes: Sequence[int], layered_sizes: Sequence[int], *, results=None, jobs: int = 2,
                log: Callable[[str], None] = _print) -> FloquetRun:
    """Every point of the lattice (``sizes``) and layered-state (``layered_sizes``) analysis.

    Cached points are read from ``<out>/points/``; the rest run in ``jobs`` processes,
    longest first, each written as it finishes. Raises ValueError (before any work)
    for a size without a rate set or ``jobs < 1``.
    """
    check_request(sizes, layered_sizes, jobs)
    lat, lay = lattice_rates(), layered_rates()
    out = figure_dir("floquet", results=results)
    t0 = time.perf_counter()
    tasks = [("lattice", n, r) for n in sizes for r in lat[n]]
    tasks += [("layered", n, r) for n in layered_sizes for r in lay[n]]
    points, todo = {}, []
    for kind, n, r in tasks:
        p = _point_path(out, kind, n, r)
        if p.is_file():
            points[(kind, n, r)] = json.loads(p.read_text())
        else:
            todo.append((kind, n, r, str(p)))
    # longest first (layered, then large N), so that the processes finish together
    todo.sort(key=lambda t: (t[0] != "layered", -t[1]))
    log(f"floquet: {len(points)} points cached, {len(todo)} to compute ({jobs} processes)")
    if todo:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            for task, d in zip(todo, pool.map(_compute, todo)):
                points[task[:3]] = d
                err = "" if d["error"] is None else f" +- {d['error']:.4f}"
                log(f"  {task[0]:8s} N = {task[1]:3d} {task[2]:5g} 1/s: sigma = {d['leading_exponent']:+.4f}"
                    f"{err} (p = {d['leading_sector']}), {d['wall_s']:.0f} s")
    summaries = {}
    for kind, n in sorted({(k, n) for k, n, _ in tasks}):
        pts = [d for (k, nn, _), d in points.items() if k == kind and nn == n]
        summaries[(kind, n)] = fq.summarise(pts, kind, dt=DT, t_inv=T_INV, eps=fq.DEFAULT_EPS)
    root = results_root(results)
    return FloquetRun(out=out, summaries=summaries, points=points, computed=len(todo), jobs=jobs,
                      measured=measured_growth(root), sim_crit=simulated_critical_rates(root),
                      model=string_model(MODEL_RATES), wall_s=time.perf_counter() - t0)


def csv_text(run: FloquetRun) -> str:
    """``floquet.csv``: one row per base, N and rate."""
    rows = [["base", "n", "shear_rate_1_per_s", "leading_exponent", "leading_sector", "error",
             "layer_modes_p0", "neutral_max_abs", "wall_s"]]
    for (kind, n), s in sorted(run.summaries.items()):
        for k, r in enumerate(s["rates"]):
            d = s["points"][k]
            rows.append([kind, n, r, d["leading_exponent"], d["leading_sector"],
                         "" if d["error"] is None else d["error"],
                         d["sectors"].get("p=0", ""), "" if d["neutral_max_abs"] is None else d["neutral_max_abs"],
                         d["wall_s"]])
    return "\n".join(",".join(str(v) for v in row) for row in rows) + "\n"


def document(run: FloquetRun, table: VerdictTable) -> dict:
    """``floquet.json``: summaries, the S6 comparison, the string model, the measured rates,
    the verdicts and the cost."""
    summaries, measured, sim_crit = run.summaries, run.measured, run.sim_crit
    s6_model = string_model(S6_RATES)

    def at(kind, n, r):
        sm = summaries.get((kind, n))
        return sm["leading_exponent"][sm["rates"].index(r)] if sm and r in sm["rates"] else None

    s6 = {f"{r:g}": {"string_model_translational": s6_model["translational"]["sigma"][k],
                     "string_model_torque_free": s6_model["torque_free"]["sigma"][k],
                     "lattice_n25": at("lattice", 25, r), "layered_n25": at("layered", 25, r),
                     "measured_figure8": measured["figure8"].get(r)}
          for k, r in enumerate(S6_RATES)}
    return {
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
        "string_model": {"rates": MODEL_RATES.tolist(), **run.model},
        "measured_growth": {"figure8": {f"{k:g}": v for k, v in measured["figure8"].items()},
                            "figure16": {str(k): v for k, v in measured["figure16"].items()},
                            "sources": measured["sources"]},
        "simulated_critical_rates": {"rates": {str(k): v for k, v in sim_crit["rates"].items()},
                                     "sources": {str(k): v for k, v in sim_crit["sources"].items()}},
        "verdicts": {v.claim_id: v.as_dict() for v in table.verdicts},
        "cost": {"wall_s_this_call": run.wall_s, "points_computed": run.computed, "jobs": run.jobs,
                 "wall_s_per_point": {f"{k}_n{n}_{r:g}": d["wall_s"] for (k, n, r), d in run.points.items()}},
    }


def report_lines(run: FloquetRun) -> list[str]:
    """One line per base and N: the critical rate and the exponents."""
    lines = []
    for (kind, n), s in sorted(run.summaries.items()):
        c = s["critical_rate"]
        lines.append(f"  {kind:8s} N = {n:3d}: critical rate {c['rate']:.4g} 1/s ({c['status']}); sigma = "
                     + ", ".join(f"{r:g}: {v:+.4f}" for r, v in zip(s["rates"], s["leading_exponent"])))
    return lines
