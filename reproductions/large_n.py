"""Delta y_D growth at 20 s^-1 for N = 400 beside N = 25 (issue 17 item 5; ``make large-n``).

Protocol and its departures from figure 8's: :mod:`sdrepro.protocols.large_n`. Nothing is
judged against the paper (it has no supercritical run beyond N = 36); the output states the
fitted growth rate, its window, the onset, the layers' breakup (psi, the sequential protocol's
disorder rule) with eta-bar after it, and the cost per segment, for N and, by the same
protocol, for the paper's N = 25 (``--reference-n``; ~30 s), and, when figure 8's results
are present (``make figure8``), figure 8's N = 25 rate (a different start: the sequential
protocol's layered state).

Writes ``large_n_<tag>.json``, ``growth_<tag>.csv`` (t, Delta y_D; also for the reference N),
``eta_<tag>.csv`` (t, eta) and ``growth_<tag>.png`` under ``<results>/large_n``, the tag
``n<N>_gdot_<rate>`` (e.g. ``n400_gdot_20``; ``--rate`` picks another supercritical rate). Long: ~35 s per strain unit while layered, ~10x
that once disordered, on 2 cores (``make large-n`` uses both: OPENBLAS_NUM_THREADS=2).
Interrupted, it resumes from the last checkpoint.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import csv  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from sdrepro import io as sdio  # noqa: E402
from sdrepro import paths  # noqa: E402
from sdrepro.runs import rate_label  # noqa: E402
from sdrepro.protocols.large_n import LargeNSpec, run_large_n  # noqa: E402
from sdrepro.protocols.onset import run_main, write_csv  # noqa: E402


def tag(n: int, rate: float) -> str:
    """The output files' tag of one N and rate, e.g. ``n400_gdot_20``."""
    return f"n{n}_{rate_label(rate)}"


def n25_rate(results, rate: float):
    """N = 25's fitted growth rate at ``rate`` from figure 8's results, or None."""
    f = paths.figure_dir("figure8", "standard", results) / "growth_rates.csv"
    if not f.is_file():
        return None
    with open(f, newline="") as fh:
        for row in csv.DictReader(fh):
            if abs(float(row["shear_rate_1_per_s"]) - rate) < 1e-9 and row["fitted_rate"]:
                return {"rate": float(row["fitted_rate"]), "onset": row["onset"], "source": str(f)}
    return None


def summary(res) -> str:
    fit = res.fit
    return (f"N = {res.spec['n']}, {res.spec['rate']:g} 1/s: strain {res.strain:.1f}, onset "
            f"{'none' if res.onset is None else f'{res.onset:.1f}'}, pair {res.pair} ({res.how}); growth "
            + ("no window" if fit is None else
               f"{fit['rate']:.4f} +- {fit['stderr']:.4f} per strain over {fit['t_start']:.1f}-{fit['t_stop']:.1f}"
               f" ({fit['decades']:.1f} decades, R^2 {fit['r2']:.4f})")
            + ("; layers intact" if res.breakup is None else
               f"; layers break at {res.breakup['start']:.1f}"
               + (f", eta-bar after {res.breakup['eta_mean']:.2f} +- {res.breakup['eta_err']:.2f}"
                  if "eta_mean" in res.breakup else "")))


def plot(res, ref, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(6.4, 6.0), sharex=True)
    a1.semilogy(res.t, res.delta_y, lw=0.8, label=f"N = {res.spec['n']}")
    if ref is not None:
        a1.semilogy(ref.t, ref.delta_y, lw=0.6, color="0.5", label=f"N = {ref.spec['n']}, same protocol")
    if res.fit is not None:
        f = res.fit
        tt = np.linspace(f["t_start"], f["t_stop"], 50)
        a1.semilogy(tt, np.exp(f["log_amplitude"] + f["rate"] * tt), "k--", lw=1, label=f"fit: {f['rate']:.3f} per strain")
    a1.legend(fontsize=8)
    a1.set_ylabel(r"$\Delta y_D$ [a]")
    a1.set_title(f"N = {res.spec['n']}, {res.spec['rate']:g} 1/s: pair {res.pair[0]}-{res.pair[1]} ({res.how})",
                 fontsize=9)
    a2.plot(res.eta_t, res.eta, lw=0.6)
    a2.axhline(res.eta0, color="0.5", lw=0.5)
    if res.onset is not None:
        for a in (a1, a2):
            a.axvline(res.onset, color="C3", ls=":")
    if res.breakup is not None:
        for a in (a1, a2):
            a.axvline(res.breakup["start"], color="C2", ls="--", lw=0.8)
        a2.text(res.breakup["start"], a2.get_ylim()[1], " layers break", color="C2", va="top", fontsize=7)
    a2.set_xlabel("strain since the rate was switched on")
    a2.set_ylabel(r"$\eta$")
    fig.tight_layout()
    fig.savefig(out / f"growth_{tag(res.spec['n'], res.spec['rate'])}.png", dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    d = LargeNSpec()
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=d.n, help="particles (a square number)")
    p.add_argument("--rate", type=float, default=d.rate, help="shear rate of the run [1/s]")
    p.add_argument("--max-strain", type=float, default=d.max_strain, help="longest supercritical run [strain]")
    p.add_argument("--segment", type=float, default=d.segment, help="strain per stored segment")
    p.add_argument("--perturbation", type=float, default=d.perturbation, help="start perturbation [a]")
    p.add_argument("--reference-n", type=int, default=25, help="the same protocol at this N beside (0: none)")
    p.add_argument("--results", type=Path, default=None, help="results root (default results/)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.add_argument("--no-plot", action="store_true")
    a = p.parse_args(argv)
    spec = LargeNSpec(n=a.n, rate=a.rate, max_strain=a.max_strain, segment=a.segment, perturbation=a.perturbation,
                      results=a.results, quiet=a.quiet)
    res = run_large_n(spec)
    ref = None
    if a.reference_n and a.reference_n != spec.n:
        ref = run_large_n(dataclasses.replace(spec, n=a.reference_n))
    out = spec.folder
    out.mkdir(parents=True, exist_ok=True)
    rec = res.to_json()
    rec["reference"] = None if ref is None else ref.to_json()
    rec["figure8_n25"] = n25_rate(a.results, spec.rate)
    t = tag(spec.n, spec.rate)
    sdio.atomic_write_text(out / f"large_n_{t}.json", json.dumps(rec, indent=1, default=str) + "\n")
    write_csv(out / f"growth_{t}.csv", ["t", "delta_y_d"], list(zip(res.t, res.delta_y)))
    write_csv(out / f"eta_{t}.csv", ["t", "eta"], list(zip(res.eta_t, res.eta)))
    if ref is not None:
        write_csv(out / f"growth_{tag(ref.spec['n'], spec.rate)}.csv", ["t", "delta_y_d"],
                  list(zip(ref.t, ref.delta_y)))
    if not a.no_plot:
        plot(res, ref, out)
    for r in (res, ref):
        if r is not None:
            print(summary(r))
    if rec["figure8_n25"] is not None:
        print(f"figure 8, N = 25 from the sequential start: {rec['figure8_n25']['rate']:.4f} per strain")
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(run_main(main))
