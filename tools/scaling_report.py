"""Scaling exponents of the full-SD cost against N, from saved pytest-benchmark JSON.

Reads the ``test_scaling`` points of ``benchmarks/bench_scaling.py`` (their
``extra_info``) from one or more pytest-benchmark JSON files (default: the newest
file under ``.benchmarks/`` that holds any), fits ``cost = c N^p`` by least squares
in log–log for each quantity (step, far-field refresh, peak memory) and state, and
writes ``<results>/scaling/scaling.json`` and ``scaling.png``.

    .venv/bin/python tools/scaling_report.py [BENCH.json ...] [--results DIR]

Exponents are fitted over every N and over N >= 100 (``"asymptotic"``: N = 25 is
dominated by per-call overheads). When a file holds a point twice, the later wins.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

#: the fitted quantities: extra_info key -> (label, unit)
QUANTITIES = {
    "step_s": ("AB4 step", "s"),
    "far_field_s": ("far-field refresh", "s"),
    "peak_rss_mb": ("peak memory", "MB"),
}
#: fitted too when every point has it (benchmarks from before the PCG column lack it)
OPTIONAL = {"pcg_step_s": ("AB4 step, PCG solve", "s")}
ASYMPTOTIC_MIN_N = 100


def fit_power_law(n, y) -> dict:
    """Least-squares fit of log y = log c + p log n; ``{"exponent", "prefactor", "points"}``."""
    n = np.asarray(n, dtype=float)
    y = np.asarray(y, dtype=float)
    if n.shape != y.shape or n.size < 2:
        raise ValueError(f"need at least two (N, cost) points of equal count, got {n.size} and {y.size}")
    if np.any(n <= 0) or np.any(y <= 0):
        raise ValueError("N and cost must be positive for a log-log fit")
    p, logc = np.polyfit(np.log(n), np.log(y), 1)
    return {"exponent": float(p), "prefactor": float(math.exp(logc)), "points": int(n.size)}


def load_points(paths) -> list[dict]:
    """The ``extra_info`` of every ``test_scaling`` benchmark in ``paths`` (later files win)."""
    points: dict[tuple, dict] = {}
    for path in paths:
        data = json.loads(Path(path).read_text())
        for b in data.get("benchmarks", []):
            if not b.get("name", "").startswith("test_scaling"):
                continue
            info = b.get("extra_info", {})
            missing = [k for k in ("n", "state", *QUANTITIES) if k not in info]
            if missing:
                raise ValueError(f"{path}: benchmark {b['name']} lacks {missing} in extra_info; "
                                 "re-run benchmarks/bench_scaling.py")
            points[(int(info["n"]), info["state"])] = dict(info)
    return [points[k] for k in sorted(points, key=lambda k: (k[1], k[0]))]


def newest_benchmark_json(root: Path) -> Path | None:
    """The newest pytest-benchmark file under ``root`` holding a ``test_scaling`` point."""
    files = sorted(root.glob("**/*.json"), key=lambda p: p.stat().st_mtime, reverse=True)
    for f in files:
        try:
            if load_points([f]):
                return f
        except (ValueError, json.JSONDecodeError):
            continue
    return None


def fit_all(points: list[dict]) -> dict:
    """``{state: {quantity: {"all": fit, "asymptotic": fit or None, "n": [...], "y": [...]}}}``."""
    out: dict = {}
    keys = dict(QUANTITIES)
    keys.update({k: v for k, v in OPTIONAL.items() if all(k in p for p in points)})
    for state in sorted({p["state"] for p in points}):
        pts = sorted((p for p in points if p["state"] == state), key=lambda p: p["n"])
        out[state] = {}
        for key in keys:
            n = [p["n"] for p in pts]
            y = [p[key] for p in pts]
            entry = {"n": n, "y": y, "all": fit_power_law(n, y) if len(n) >= 2 else None}
            big = [(a, b) for a, b in zip(n, y) if a >= ASYMPTOTIC_MIN_N]
            entry["asymptotic"] = fit_power_law(*zip(*big)) if len(big) >= 2 else None
            out[state][key] = entry
    return out


def plot(fits: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = {**QUANTITIES, **OPTIONAL}
    keys = [k for k in labels if all(k in qs for qs in fits.values())]
    fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.6))
    markers = {"ordered": "o", "disordered": "s"}
    for ax, key in zip(axes, keys):
        label, unit = labels[key]
        for state, qs in fits.items():
            e = qs[key]
            line = ax.loglog(e["n"], e["y"], markers.get(state, "^"), label=state)[0]
            fit = e["asymptotic"] or e["all"]
            if fit:
                nn = np.geomspace(min(e["n"]), max(e["n"]), 50)
                ax.loglog(nn, fit["prefactor"] * nn ** fit["exponent"], "-", color=line.get_color(),
                          lw=1, label=f"{state}: N^{fit['exponent']:.2f}")
        ax.set_xlabel("N")
        ax.set_ylabel(f"{label} [{unit}]")
        ax.set_title(label)
        ax.legend(fontsize=7)
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="*", help="pytest-benchmark JSON (default: newest under .benchmarks/)")
    ap.add_argument("--results", default=None, help="results root (default: sdrepro.paths.results_root)")
    args = ap.parse_args(argv)
    from sdrepro.paths import checkout_root, results_root
    from sdrepro.validation import atomic_write_text

    files = [Path(f) for f in args.files]
    if not files:
        root = (checkout_root() or Path.cwd()) / ".benchmarks"
        newest = newest_benchmark_json(root)
        if newest is None:
            print(f"no test_scaling points under {root}; run make bench (or make scaling) first", file=sys.stderr)
            return 2
        files = [newest]
    points = load_points(files)
    if not points:
        print(f"no test_scaling points in {', '.join(map(str, files))}", file=sys.stderr)
        return 2
    fits = fit_all(points)
    out = results_root(args.results) / "scaling"
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "scaling.json", json.dumps(
        {"sources": [str(f) for f in files], "points": points, "fits": fits}, indent=2) + "\n")
    plot(fits, out / "scaling.png")
    for state, qs in fits.items():
        for key, e in qs.items():
            a, s = e["all"], e["asymptotic"]
            label = {**QUANTITIES, **OPTIONAL}[key][0]
            print(f"{state:10s} {label:22s} N^{a['exponent']:.2f} (all N)"
                  + (f", N^{s['exponent']:.2f} (N >= {ASYMPTOTIC_MIN_N})" if s else ""))
    print(f"wrote {out / 'scaling.json'} and {out / 'scaling.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
