"""Reproduce paper figure 3: time-averaged relative viscosity vs shear rate, N = 25 (claims V1-V8).

The sequential protocol of paper section 3.1: a random start at 0.1 s^-1,
each next rate started from the final configuration of the previous one
(rates 0.1, 0.2, 0.5, 1, 2, 5, 10, 12, 15, 20, 30, 50, 100, 200 s^-1), plus
gdot* = inf (non-Brownian hard spheres) from its own random start. Overlap
repulsion (tau1 = 1e6, gdot1* = 1) is on above 10 s^-1 and at inf, and such
runs last T_s = 150, the others T_s = 500 (the rule of :mod:`sdrepro.runs`,
decided before each run from its shear rate); a run set up as disordered
that has not disordered by T_s = 150 (measured by the rule below) is
extended to T_s = 500 ("T_s = 500 while ordered and 150 when disordered",
issue 6; hard spheres are not extended). Numerics follow ``--fidelity``
(:data:`sdrepro.runs.FIDELITY`).

Per run: T_e is where the running average of eta stops varying by more than
2 % of its final value (:func:`sdrepro.analysis.timeseries.equilibration_time`,
``method="running_average"``; the paper: "the time at which the running
average of eta ceases to vary significantly"), eta-bar the average over
T_e <= t <= T_s with the sub-average (block) standard error (Allen &
Tildesley 1987; :func:`sdrepro.analysis.timeseries.time_average`). Whether a
run *disorders* (claim V4) is measured from the layer order parameter psi
(:func:`sdrepro.analysis.microstructure.order_intermittency`, 5 layers for
N = 25): a run disorders when psi falls below 0.6 for at least 5 strain
units, ending after T_e; a random start that never orders (psi never > 0.8,
as at 0.1 s^-1) has not gone through the order-disorder transition and does
not count (its mean psi is in the CSV).

Outputs (``--out``, default ``results/figure3``, or ``results/figure3-<fidelity>``
for the paper and quick levels): ``figure3.png`` (log-log
eta-bar vs gdot with error bars, the hard-sphere 95 % interval as two dashed
lines, the paper's stated values as markers), ``figure3.csv`` (one row per
rate), ``verdicts.json`` (claims V1-V8, wall times and fidelity in ``meta``),
and the runs under ``runs/`` (reused when unchanged; an interrupted script
resumes where it stopped: rerun the same command).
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

from sdrepro import runs as rs
from sdrepro.analysis import microstructure as micro
from sdrepro.analysis.evaluate import critical_shear_rate, lowest_disordering_rate
from sdrepro.analysis.plots import draw_claim_bands, extents_from_claims, plain_log_ticks
from sdrepro.analysis.timeseries import equilibration_time, time_average
from sdrepro.io import git_revision
from sdrepro.validation import (VerdictTable, atomic_write_text, judge, judge_all_in_band,
                                load_claims)

INF = math.inf
#: Rates of the quick level [1/s]: enough for every claim V1-V8 (two points
#: of the thinning branch, the plateau, both sides of the transition, the
#: high plateau) at a fraction of the cost.
QUICK_RATES = (0.1, 0.5, 1.0, 5.0, 10.0, 12.0, 15.0, 20.0, 100.0)
#: Seeds of the two random starts (0.1 s^-1 and gdot* = inf).
SEED_SEQUENTIAL = 1997
SEED_HARD_SPHERE = 1998
#: Rule for "the run disorders" (module docstring).
PSI_DISORDERED = 0.6
PSI_ORDERED = 0.8
MIN_DISORDERED_STRAIN = 5.0
#: Relative band of the running-average T_e rule.
TE_REL_TOL = 0.02


def default_out(figure: str, fidelity: str) -> Path:
    """Default output folder of a figure script: ``results/<figure>`` for the standard
    level (what ``make <figure>`` makes), ``results/<figure>-<fidelity>`` otherwise, so
    the levels' runs never replace each other."""
    return Path("results") / (figure if fidelity == "standard" else f"{figure}-{fidelity}")


def rates_for(fidelity: str) -> tuple[float, ...]:
    """The sequential rates of a fidelity level [1/s]."""
    return QUICK_RATES if rs.FIDELITY[fidelity].quick else rs.PAPER_RATES


def run_protocol(out: Path, fidelity: str, rates, *, n: int = 25, hard_spheres: bool = True,
                 durations: tuple[float | None, float | None] = (None, None),
                 disordered=None, seed: int = SEED_SEQUENTIAL, hs_seed: int = SEED_HARD_SPHERE,
                 first_init: str = "random", first_path: str | None = None,
                 progress: bool = True, label_prefix: str = "gdot", log=print,
                 extend_ordered: bool = True, jobs: int = 1) -> dict:
    """Run (or reuse) the sequential protocol; returns {rate: RunResult} (inf for hard spheres).

    Args:
        out: the figure's output folder; runs go to ``out/runs/<label>``.
        fidelity: a :data:`sdrepro.runs.FIDELITY` key.
        rates: increasing shear rates [1/s]; the first starts from
            ``first_init`` ("random" with ``seed``, or "run" from ``first_path``),
            each next one from the previous run's final configuration.
        n: number of particles.
        hard_spheres: also run gdot* = inf from a random start (``hs_seed``).
        durations: (ordered, disordered) T_s overrides [strain]; None: the level's.
        disordered: optional callable rate -> bool replacing
            :func:`sdrepro.runs.is_disordered_rate` (figure 14's N = 36).
        progress: tqdm bars of ``sdrepro run``.
        label_prefix: run directory labels ``<prefix>_<rate>``.
        log: where one line per run goes.
        extend_ordered: a run set up as disordered (repulsion on, T_s = 150)
            that has not disordered by its end (rule of :func:`analyse`) is
            extended to the ordered T_s (500): "T_s = 500 while ordered and
            150 when disordered" (issue 6; paper section 3 opening paragraph).
            Hard spheres are never extended.
        jobs: with >= 2 the gdot* = inf run (independent of the sequence) runs in a
            second process, without progress bar, while the sequence runs here.
    """
    is_dis = rs.is_disordered_rate if disordered is None else disordered
    results = {}
    todo = list(rates) + ([INF] if hard_spheres else [])
    pool = hs_future = None
    if hard_spheres and jobs >= 2:
        import concurrent.futures as cf
        import multiprocessing as mp

        label = rs.rate_label(INF, label_prefix)
        d = _hard_sphere_scene(fidelity, n, label, durations, hs_seed)
        # spawn: a fresh interpreter (no forked numba / BLAS state)
        pool = cf.ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"))
        hs_future = pool.submit(rs.ensure_run, d, out / "runs" / label, progress=False)
        t_hs = time.perf_counter()
        log(f"[{len(todo)}/{len(todo)}] {label}: running in a second process")
    total = len(todo)
    failed = None
    prev = None
    try:
        for k, rate in enumerate(todo[:-1] if pool is not None else todo):
            dis = bool(is_dis(rate)) if rate != INF else True
            extend = extend_ordered and rate != INF
            duration = durations[1] if dis else durations[0]
            label = rs.rate_label(rate, label_prefix)
            if rate == INF:
                d = _hard_sphere_scene(fidelity, n, label, durations, hs_seed)
            else:
                if prev is None:
                    kw = dict(init=first_init, seed=seed if first_init == "random" else None,
                              path=first_path)
                else:
                    kw = dict(init="run", path=f"../{prev}")
                d = rs.paper_scene(rate, fidelity, n=n, name=f"figure-n{n}-{label}",
                                   disordered=dis, duration=duration, **kw)
            t0 = time.perf_counter()
            res = _ensure_with_extension(d, out / "runs" / label, dis and extend, n,
                                         rs._get_fidelity(fidelity).duration_ordered
                                         if durations[0] is None else durations[0], progress)
            log(f"[{k + 1}/{total}] {label}: {res.action} in {time.perf_counter() - t0:.1f} s "
                f"(run wall {res.wall_s:.1f} s), eta_mean(summary) = {res.summary.get('eta_mean')}")
            results[rate] = res
            if rate != INF:
                prev = label
    except BaseException as exc:  # Ctrl-C reaches both processes: wait for the other's checkpoint
        failed = exc
    if pool is not None:
        try:
            res = hs_future.result()  # RunFailed (checkpoint kept) propagates
            results[INF] = res
            log(f"[{total}/{total}] {rs.rate_label(INF, label_prefix)}: "
                f"{res.action} in {time.perf_counter() - t_hs:.1f} s (second process, run "
                f"wall {res.wall_s:.1f} s), eta_mean(summary) = {res.summary.get('eta_mean')}")
        except rs.RunFailed as exc:
            if failed is None:
                raise
            log(f"{rs.rate_label(INF, label_prefix)} (second process): {exc}")
        finally:
            pool.shutdown()
    if failed is not None:
        raise failed  # the sequence's own failure first
    return results


def _hard_sphere_scene(fidelity, n, label, durations, hs_seed) -> dict:
    """The gdot* = inf scene: random start (``hs_seed``), disordered numerics."""
    return rs.paper_scene(INF, fidelity, n=n, name=f"figure-n{n}-{label}", disordered=True,
                          duration=durations[1], init="random", seed=hs_seed)


def _ensure_with_extension(d: dict, run_dir: Path, extend: bool, n: int, t_ordered: float,
                           progress: bool):
    """ensure_run, and for a disordered-regime run still ordered at its end, extend it to T_s
    of an ordered run (issue 6: "T_s = 500 while ordered and 150 when disordered")."""
    if not extend or t_ordered <= d["duration"]:
        return rs.ensure_run(d, run_dir, progress=progress)
    longer = dict(d, duration=float(t_ordered))
    stored = rs.stored_duration(run_dir)
    if stored is not None and stored > d["duration"] * (1 + 1e-12) and \
            rs.plan_run(longer, run_dir) in ("reuse", "resume"):  # extended before
        return rs.ensure_run(longer, run_dir, progress=progress)
    res = rs.ensure_run(d, run_dir, progress=progress)
    if analyse(res, n)["disordered"]:
        return res
    return rs.ensure_run(longer, run_dir, progress=progress)


def analyse(res, n: int = 25) -> dict:
    """Per-run numbers: T_e, eta-bar with its error, max eta, disorder (module docstring)."""
    t, eta = res.eta
    eq = equilibration_time(t, eta, method="running_average", rel_tol=TE_REL_TOL)
    ta = time_average(t, eta, t_e=eq.t_e)
    traj = res.trajectory
    n_layers = math.isqrt(n)
    tr_rel = traj.t - res.start_strain
    sel = np.flatnonzero(tr_rel >= eq.t_e - 1e-9)
    inter = micro.order_intermittency(traj, n_layers, psi_ordered=PSI_ORDERED,
                                      psi_disordered=PSI_DISORDERED,
                                      min_duration=MIN_DISORDERED_STRAIN)
    t_e_abs = res.start_strain + eq.t_e
    # disorder that follows order: a start from a random configuration that never orders
    # (0.1 s^-1) has not "disordered" in the sense of the order-disorder transition (V4)
    never_ordered_random = res.scene.particles.init == "random" and not inter.ordered
    disordered = not never_ordered_random and any(
        b - a >= MIN_DISORDERED_STRAIN - 1e-9 and b > t_e_abs for a, b in inter.disordered)
    r0 = res.scene.cell_size / n_layers
    frac = micro.layer_fraction(traj, r0, sel)
    k = int(np.argmax(eta))
    return {
        "eta_mean": ta.mean, "eta_err": ta.std_error, "t_e": eq.t_e, "t_e_found": eq.equilibrated,
        "t_s": float(t[-1]), "n_avg": ta.n_samples, "eta_max": float(eta[k]),
        "t_eta_max": float(t[k]), "psi_mean": float(np.mean(inter.psi[sel])),
        "between_layer_fraction": frac, "disordered": bool(disordered),
        # kept its layers: ordered at some point and never disordered (a random start
        # that never orders is neither)
        "ordered": bool(inter.ordered and not disordered),
        "min_gap": res.summary.get("min_gap"), "overlaps": res.summary.get("overlaps"),
        "steps": res.metadata.get("steps"), "wall_s": res.wall_s, "action": res.action,
    }


def verdicts(rows: dict, meta: dict) -> VerdictTable:
    """Claims V1-V8 from ``rows`` = {rate: analyse(...)}; claims without their rates are listed
    in ``meta["not_evaluated"]``."""
    claims = load_claims()
    table = VerdictTable("figure3", meta=meta)
    eta = {g: r["eta_mean"] for g, r in rows.items()}
    missing = []

    def have(*gs):
        return all(g in eta for g in gs)

    if have(0.1):
        table.add(judge("V1_eta_0p1", eta[0.1], claims=claims, reason="eta-bar at 0.1 s^-1"))
    else:
        missing.append("V1_eta_0p1")
    if have(1.0):
        table.add(judge("V2_eta_1", eta[1.0], claims=claims, reason="eta-bar at 1 s^-1"))
    else:
        missing.append("V2_eta_1")
    plateau = {g: v for g, v in eta.items() if 1.0 <= g <= 10.0}
    if plateau:
        table.add(judge_all_in_band("V3_eta_plateau", plateau, claims=claims,
                                    reason="every rate in [1, 10] s^-1"))
    else:
        missing.append("V3_eta_plateau")
    dis = {g: r["disordered"] for g, r in rows.items() if g != INF}
    kept = {g: r["ordered"] for g, r in rows.items() if g != INF}
    if dis:
        table.add(judge("V4_critical_shear_rate_N25", critical_shear_rate(dis, kept), claims=claims,
                        reason="first order-to-disorder transition on increasing gdot (lowest "
                               "disordering rate above one that kept its layers; a run disorders when "
                               "psi < 0.6 for >= 5 strain ending after T_e; random starts that "
                               "never order excluded); disordered: "
                               + ", ".join(f"{g:g}" for g, d in sorted(dis.items()) if d)
                               + f"; lowest disordering rate at all: "
                                 f"{lowest_disordering_rate(dis):g}"))
    if have(10.0, 20.0):
        table.add(judge("V5_thickening_ratio", eta[20.0] / eta[10.0], claims=claims,
                        reason="eta-bar(20) / eta-bar(10)"))
    else:
        missing.append("V5_thickening_ratio")
    high = {g: v for g, v in eta.items() if 20.0 <= g <= 200.0}
    if high:
        table.add(judge_all_in_band("V6_eta_high", high, claims=claims,
                                    reason="every rate in [20, 200] s^-1"))
    else:
        missing.append("V6_eta_high")
    if INF in eta and high:
        table.add(judge("V7_eta_hard_sphere", eta[INF] / float(np.mean(list(high.values()))),
                        claims=claims, reason="eta-bar(inf) / mean eta-bar over 20..200 s^-1"))
    else:
        missing.append("V7_eta_hard_sphere")
    thin = [(g, v) for g, v in sorted(eta.items()) if 0.1 <= g <= 1.0]
    if len(thin) >= 2:
        vals = [v for _, v in thin]
        ok = all(b < a for a, b in zip(vals, vals[1:]))
        table.add(judge("V8_shear_thinning", {f"{g:g}": v for g, v in thin}, passed=ok,
                        claims=claims, reason="eta-bar strictly decreasing over 0.1..1 s^-1"))
    else:
        missing.append("V8_shear_thinning")
    table.meta["not_evaluated"] = missing
    return table


CSV_COLUMNS = ("gdot", "eta_mean", "eta_err", "t_e", "t_s", "n_avg", "eta_max", "t_eta_max",
               "psi_mean", "between_layer_fraction", "disordered", "min_gap", "overlaps",
               "steps", "wall_s", "action")


def write_csv(path: Path, rows: dict) -> None:
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(CSV_COLUMNS)
    for g, r in rows.items():
        w.writerow([f"{g:g}"] + [r[c] for c in CSV_COLUMNS[1:]])
    atomic_write_text(path, buf.getvalue())


def paper_markers() -> list[tuple[float, float, str]]:
    """(gdot, eta) of the paper's stated values (claims V1, V2, V3, V6 of claims.toml)."""
    c = load_claims()
    out = [(c["V1_eta_0p1"].extra["gdot"], c["V1_eta_0p1"].paper, "V1"),
           (c["V2_eta_1"].extra["gdot"], c["V2_eta_1"].paper, "V2")]
    for g in (2.0, 5.0, 10.0):
        out.append((g, c["V3_eta_plateau"].paper, "V3"))
    for g in (20.0, 30.0, 50.0, 100.0, 200.0):
        out.append((g, c["V6_eta_high"].paper, "V6"))
    return out


def plot(path: Path, rows: dict, title: str, table: VerdictTable | None = None) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.2, 4.2))
    g = np.array([k for k in rows if k != INF])
    m = np.array([rows[k]["eta_mean"] for k in g])
    e = np.array([rows[k]["eta_err"] for k in g])
    e = np.where(np.isfinite(e), e, 0.0)
    ax.errorbar(g, m, yerr=e, fmt="s", mfc="none", color="k", capsize=2, label="sdrepro")
    if INF in rows:
        hs, err = rows[INF]["eta_mean"], rows[INF]["eta_err"]
        err = err if math.isfinite(err) else 0.0
        for y in (hs - 1.96 * err, hs + 1.96 * err):
            ax.axhline(y, color="k", linestyle="--", linewidth=0.8)
        ax.plot([], [], "k--", linewidth=0.8, label=r"$\dot\gamma^*=\infty$ (95% interval)")
    pm = paper_markers()
    ax.plot([p[0] for p in pm], [p[1] for p in pm], "r+", markersize=9, label="paper (stated)")
    ax.set_xscale("log")
    ax.set_yscale("log")
    if table is not None:  # each claim's band, coloured by its verdict (sdrepro.analysis.plots)
        draw_claim_bands(ax, table, extents_from_claims(load_claims(), on_x=("V4_critical_shear_rate_N25",)))
    plain_log_ticks(ax)
    ax.set_xlabel(r"$\dot\gamma$ [s$^{-1}$]")
    ax.set_ylabel(r"$\bar\eta$")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    plt.close(fig)


#: The accuracy-vs-cost comparison (issue 6 item 3): rates [1/s], start, duration
#: [strain], T_e [strain] and sampling [strain]. The paper's disordered step
#: (7.8125e-6, ~1.3e5 AB4 steps per strain unit) makes its fidelity
#: affordable here only over a short stretch, so both levels run the same
#: short runs from the same start and their eta(t) are compared sample by sample.
#: "perturbed": the square lattice with seeded random displacements of
#: PERTURBATION [a] (a perfect lattice slides affinely, which any integrator
#: follows exactly, so it would test nothing); "random": the random start of
#: seed SEED_HARD_SPHERE.
PERTURBATION = 0.02
COMPARE_CASES = {
    10.0: dict(init="perturbed", duration=10.0, t_e=2.0, sample_every=0.1),
    15.0: dict(init="random", duration=1.0, t_e=0.0, sample_every=0.01),
    20.0: dict(init="random", duration=1.0, t_e=0.0, sample_every=0.01),
    INF: dict(init="random", duration=1.0, t_e=0.0, sample_every=0.01),
}


def perturbed_lattice(folder: Path, n: int = 25, phi_a: float = 0.74) -> Path:
    """The N = 25 square lattice with seeded displacements of PERTURBATION [a], as an .npz."""
    from sdrepro.io import write_npz
    from sdrepro.parameters import cell_size

    m = math.isqrt(n)
    h = cell_size(n, phi_a)
    g = (np.arange(m) + 0.5) * (h / m)
    xx, yy = np.meshgrid(g, g)
    x = np.column_stack([xx.ravel(), yy.ravel()])
    rng = np.random.default_rng(SEED_SEQUENTIAL)
    x = x + PERTURBATION * rng.uniform(-1.0, 1.0, x.shape)
    folder.mkdir(parents=True, exist_ok=True)
    return write_npz(folder / "perturbed_lattice_n25.npz", {"positions": x}).resolve()


def accuracy_vs_cost(out: Path, cases=None, progress=True, log=print) -> dict:
    """eta-bar of ``paper`` vs ``standard`` on the same short runs, with wall times.

    Each case runs both levels from the same initial state (lattice, or the
    random start of seed ``SEED_HARD_SPHERE``) for the case's duration;
    reported: eta-bar over t >= T_e for each level, their relative
    difference, the largest sample-wise |eta_standard - eta_paper| / eta-bar_paper,
    steps and wall times. Written to ``out/accuracy_cost.json``.
    """
    cases = COMPARE_CASES if cases is None else cases
    rows = {}
    for rate, c in cases.items():
        row = {"init": c["init"], "duration": c["duration"], "t_e": c["t_e"]}
        series = {}
        kw = {"init": c["init"]}
        if c["init"] == "random":
            kw["seed"] = SEED_HARD_SPHERE
        elif c["init"] == "perturbed":
            kw = {"init": "file", "path": str(perturbed_lattice(out / "accuracy_cost"))}
        for level in ("standard", "paper"):
            d = rs.paper_scene(rate, level, duration=c["duration"], equilibration=c["t_e"],
                               name=f"compare-{level}-{rs.rate_label(rate)}", **kw)
            d["sample_every"] = c["sample_every"]
            d["checkpoint_every"] = max(c["duration"] / 5.0, c["sample_every"])
            res = rs.ensure_run(d, out / "accuracy_cost" / level / rs.rate_label(rate),
                                progress=progress)
            t, eta = res.eta
            sel = t >= c["t_e"] - 1e-9
            series[level] = eta
            row[level] = {"eta_mean": float(np.mean(eta[sel])), "steps": res.metadata.get("steps"),
                          "wall_s": res.wall_s, "action": res.action,
                          "min_gap": res.summary.get("min_gap")}
            log(f"  compare {level:8s} gdot = {rate:g}: eta-bar = {row[level]['eta_mean']:.5g}, "
                f"{row[level]['steps']} steps, {res.wall_s:.0f} s")
        ref = row["paper"]["eta_mean"]
        row["rel_diff_eta_mean"] = (row["standard"]["eta_mean"] - ref) / ref
        row["max_rel_sample_diff"] = float(np.max(np.abs(series["standard"] - series["paper"]))
                                           / abs(ref))
        row["speedup"] = row["paper"]["wall_s"] / max(row["standard"]["wall_s"], 1e-9)
        rows[f"{rate:g}"] = row
    out.mkdir(parents=True, exist_ok=True)
    import json

    atomic_write_text(out / "accuracy_cost.json", json.dumps(rows, indent=2) + "\n")
    return rows


#: The accuracy-vs-cost sweep of the adaptive integrator (``--accuracy-sweep``):
#: (atol, dt_max) settings per regime, run on the COMPARE_CASES runs and judged
#: against the same ``paper`` runs as ``--accuracy-cost``. ``standard`` is
#: (1e-6, 1e-2) ordered and (1e-6, 1e-3) disordered (:data:`sdrepro.runs.FIDELITY`).
SWEEP_SETTINGS = {
    "ordered": [(1e-5, 1e-2), (1e-6, 1e-2), (1e-7, 1e-2), (1e-6, 4e-2)],
    "disordered": [(1e-5, 1e-3), (1e-6, 1e-3), (1e-7, 1e-3), (1e-6, 4e-3), (1e-5, 4e-3)],
}


def accuracy_sweep(out: Path, cases=None, settings=None, progress=True, log=print) -> dict:
    """eta-bar error vs wall time over adaptive-integrator settings (accuracy-vs-cost curve).

    For every case of :data:`COMPARE_CASES` and every (atol, dt_max) of
    :data:`SWEEP_SETTINGS` for its regime, the same short run as
    :func:`accuracy_vs_cost` with those integrator settings; the error is
    measured against that function's ``paper``-fidelity run (AB4 at the
    paper's dt), which is made (or reused) first. Written to
    ``out/accuracy_sweep.json`` and plotted in ``out/accuracy_sweep.png``.
    """
    cases = COMPARE_CASES if cases is None else cases
    settings = SWEEP_SETTINGS if settings is None else settings
    base = accuracy_vs_cost(out, cases=cases, progress=progress, log=log)
    rows = {}
    for rate, c in cases.items():
        regime = "disordered" if rs.is_disordered_rate(rate) else "ordered"
        kw = {"init": c["init"]}
        if c["init"] == "random":
            kw["seed"] = SEED_HARD_SPHERE
        elif c["init"] == "perturbed":
            kw = {"init": "file", "path": str(perturbed_lattice(out / "accuracy_cost"))}
        ref = base[f"{rate:g}"]["paper"]
        points = []
        for atol, dt_max in settings[regime]:
            tag = f"atol{atol:g}_dtmax{dt_max:g}"
            d = rs.paper_scene(rate, "standard", duration=c["duration"], equilibration=c["t_e"],
                               name=f"sweep-{tag}-{rs.rate_label(rate)}", **kw)
            d["integrator"] = dict(d["integrator"], atol=atol, dt_max=dt_max,
                                   dt=min(d["integrator"]["dt"], dt_max))
            d["sample_every"] = c["sample_every"]
            d["checkpoint_every"] = max(c["duration"] / 5.0, c["sample_every"])
            res = rs.ensure_run(d, out / "accuracy_cost" / "sweep" / rs.rate_label(rate) / tag,
                                progress=progress)
            t, eta = res.eta
            mean = float(np.mean(eta[t >= c["t_e"] - 1e-9]))
            pt = {"atol": atol, "dt_max": dt_max, "eta_mean": mean,
                  "rel_err": abs(mean - ref["eta_mean"]) / abs(ref["eta_mean"]),
                  "steps": res.metadata.get("steps"), "wall_s": res.wall_s,
                  "speedup_vs_paper": ref["wall_s"] / max(res.wall_s, 1e-9)}
            points.append(pt)
            log(f"  sweep gdot = {rate:g} {tag}: rel. err {pt['rel_err']:.2e}, "
                f"{pt['steps']} steps, {res.wall_s:.1f} s (paper {ref['wall_s']:.0f} s)")
        rows[f"{rate:g}"] = {"regime": regime, "paper": ref, "points": points}
    out.mkdir(parents=True, exist_ok=True)
    import json

    atomic_write_text(out / "accuracy_sweep.json", json.dumps(rows, indent=2) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4.2))
    for (g, row), mk in zip(rows.items(), "osd^"):
        w = [p["wall_s"] for p in row["points"]]
        e = [max(p["rel_err"], 1e-12) for p in row["points"]]
        ax.loglog(w, e, mk, mfc="none", label=f"{g} 1/s (paper {row['paper']['wall_s']:.0f} s)")
        for p, x, y in zip(row["points"], w, e):
            ax.annotate(f"{p['atol']:g}/{p['dt_max']:g}", (x, y), fontsize=5)
    ax.set_xlabel("wall time of the run [s]")
    ax.set_ylabel(r"|$\bar\eta$ - $\bar\eta_{paper}$| / $\bar\eta_{paper}$")
    ax.set_title("adaptive integrator: accuracy vs cost (labels atol/dt_max)", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "accuracy_sweep.png", dpi=150)
    plt.close(fig)
    return rows


def build_parser(prog: str = "figure3.py") -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description=__doc__.splitlines()[0])
    p.add_argument("--fidelity", default="standard", choices=rs.FIDELITY_NAMES)
    p.add_argument("--out", default=None,
                   help="output folder (default results/figure3 for standard, "
                        "results/figure3-<fidelity> otherwise)")
    p.add_argument("--rates", default=None,
                   help="comma-separated sequential rates [1/s] (default: the level's)")
    p.add_argument("--no-hard-spheres", action="store_true", help="skip gdot* = inf")
    p.add_argument("--duration-ordered", type=float, default=None,
                   help="T_s of ordered runs [strain] (default: the level's)")
    p.add_argument("--duration-disordered", type=float, default=None,
                   help="T_s of disordered runs [strain] (default: the level's)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                   help="processes: >= 2 runs gdot* = inf beside the sequence (default: "
                        "2 where there are 2 cores)")
    p.add_argument("--no-plot", action="store_true", help="skip the PNG")
    p.add_argument("--accuracy-cost", action="store_true",
                   help="only the paper-vs-standard comparison (COMPARE_CASES) -> "
                        "OUT/accuracy_cost.json")
    p.add_argument("--accuracy-sweep", action="store_true",
                   help="only the adaptive-integrator sweep over (atol, dt_max) (SWEEP_SETTINGS) "
                        "against the paper runs -> OUT/accuracy_sweep.json, .png")
    return p


def parse_rates(text: str | None, fidelity: str) -> tuple[float, ...]:
    if text is None:
        return rates_for(fidelity)
    try:
        rates = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ValueError(f"--rates: expected comma-separated numbers, got {text!r}") from None
    if not rates or any(not (r > 0 and math.isfinite(r)) for r in rates) or \
            list(rates) != sorted(set(rates)):
        raise ValueError(f"--rates: need increasing positive finite rates, got {text!r}")
    return rates


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        rates = parse_rates(args.rates, args.fidelity)
    except ValueError as exc:
        print(f"figure3.py: error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out) if args.out else default_out("figure3", args.fidelity)
    t0 = time.perf_counter()
    if args.accuracy_sweep:
        try:
            accuracy_sweep(out, progress=not args.quiet)
        except rs.RunFailed as exc:
            print(f"figure3.py: {exc}\nfigure3.py: rerun the same command to resume.",
                  file=sys.stderr)
            return 1
        print(f"outputs in {out}/accuracy_sweep.json, accuracy_sweep.png")
        return 0
    if args.accuracy_cost:
        try:
            rows = accuracy_vs_cost(out, progress=not args.quiet)
        except rs.RunFailed as exc:
            print(f"figure3.py: {exc}\nfigure3.py: rerun the same command to resume.",
                  file=sys.stderr)
            return 1
        for g, r in rows.items():
            print(f"  gdot = {g:>4s}: eta-bar paper {r['paper']['eta_mean']:.5g} "
                  f"({r['paper']['wall_s']:.0f} s), standard {r['standard']['eta_mean']:.5g} "
                  f"({r['standard']['wall_s']:.0f} s), rel. diff {r['rel_diff_eta_mean']:+.2e}, "
                  f"max sample diff {r['max_rel_sample_diff']:.2e}")
        return 0
    try:
        results = run_protocol(out, args.fidelity, rates, hard_spheres=not args.no_hard_spheres,
                               durations=(args.duration_ordered, args.duration_disordered),
                               progress=not args.quiet, jobs=args.jobs)
    except rs.RunFailed as exc:
        print(f"figure3.py: {exc}\nfigure3.py: rerun the same command to resume.", file=sys.stderr)
        return 1
    rows = {g: analyse(r) for g, r in results.items()}
    fid = rs.FIDELITY[args.fidelity]
    meta = {
        "fidelity": args.fidelity,
        "rates": list(rates) + ([INF] if not args.no_hard_spheres else []),
        "durations": {"ordered": args.duration_ordered or fid.duration_ordered,
                      "disordered": args.duration_disordered or fid.duration_disordered},
        "wall_s_runs": {f"{g:g}": r["wall_s"] for g, r in rows.items()},
        "wall_s_total_runs": float(sum(r["wall_s"] for r in rows.values())),
        "wall_s_this_invocation": time.perf_counter() - t0,
        "git_revision": git_revision(),
        "rule_disordered_setup": "overlap repulsion and disordered numerics for gdot > 10 1/s "
                                 "and inf (sdrepro.runs.is_disordered_rate)",
        "rule_disorders": f"psi < {PSI_DISORDERED} for >= {MIN_DISORDERED_STRAIN} strain "
                          "ending after T_e; a random start that never orders is excluded",
        "rule_t_e": f"running average within {TE_REL_TOL:.0%} of its final value",
    }
    table = verdicts(rows, meta)
    out.mkdir(parents=True, exist_ok=True)
    write_csv(out / "figure3.csv", rows)
    if not args.no_plot:
        plot(out / "figure3.png", rows, f"figure 3, N = 25, fidelity {args.fidelity}", table)
    table.write_json(out / "verdicts.json")
    for g, r in rows.items():
        print(f"  gdot = {g:>6g}: eta-bar = {r['eta_mean']:.4g} +- {r['eta_err']:.2g} "
              f"(T_e = {r['t_e']:.3g}, T_s = {r['t_s']:.3g}), disordered = {r['disordered']}, "
              f"wall {r['wall_s']:.0f} s")
    print(table.format())
    if table.meta["not_evaluated"]:
        print(f"  not evaluated (rates not run): {', '.join(table.meta['not_evaluated'])}")
    print(f"outputs in {out}/ (runs wall time {meta['wall_s_total_runs']:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
