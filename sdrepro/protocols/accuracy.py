"""Accuracy vs cost of the fidelity levels on short runs (``figure3.py --accuracy-cost``,
``--accuracy-sweep``; issue 6 item 3).

The paper's disordered step (7.8125e-6, ~1.3e5 AB4 steps per strain unit) makes
its fidelity affordable here only over a short stretch, so the ``paper`` and
``standard`` levels (:data:`sdrepro.runs.FIDELITY`) run the same short runs from
the same start and their eta(t) are compared sample by sample
(:func:`accuracy_vs_cost`); :func:`accuracy_sweep` does the same for a grid of
(atol, dt_max) settings of the adaptive integrator. Both write JSON (the sweep
also a PNG) into the given folder and reuse their runs through :mod:`sdrepro.runs`.

Units: strains dimensionless, lengths in a, shear rates in 1/s, wall times in s.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from sdrepro import runs as rs
from sdrepro.protocols.sequential import SEED_HARD_SPHERE, SEED_SEQUENTIAL
from sdrepro.validation import atomic_write_text

__all__ = ["PERTURBATION", "COMPARE_CASES", "SWEEP_SETTINGS", "perturbed_lattice",
           "accuracy_vs_cost", "accuracy_sweep"]

INF = math.inf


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
