"""Run-to-run noise of two or more saved pytest-benchmark runs of the same code.

For every benchmark present in all runs: the ratio slowest / fastest of its
minimum and of its median over the runs. The largest of these ratios is the
noise a `make bench-compare` threshold must stay above (benchmarks/baseline/MACHINE.md).

Usage::

    python tools/bench_noise.py .benchmarks/*/0001_*.json .benchmarks/*/0002_*.json
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path


def noise(runs: list[dict]) -> list[tuple[str, float, float, int]]:
    """(fullname, max/min ratio of the minima, of the medians, rounds) per common benchmark."""
    maps = [{b["fullname"]: b["stats"] for b in r["benchmarks"]} for r in runs]
    common = sorted(set.intersection(*(set(m) for m in maps)))
    out = []
    for name in common:
        mins = [m[name]["min"] for m in maps]
        meds = [m[name]["median"] for m in maps]
        out.append((name, max(mins) / min(mins), max(meds) / min(meds), int(maps[0][name]["rounds"])))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench_noise.py", description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", help="two or more pytest-benchmark JSON files")
    args = p.parse_args(argv)
    if len(args.runs) < 2:
        print("bench_noise.py: give two or more runs", file=sys.stderr)
        return 2
    runs = [json.loads(Path(f).read_text()) for f in args.runs]
    rows = noise(runs)
    if not rows:
        print("bench_noise.py: no benchmark is in every run", file=sys.stderr)
        return 2
    print("| benchmark | rounds | max/min of min | max/min of median |")
    print("|---|---:|---:|---:|")
    for name, rmin, rmed, rounds in rows:
        print(f"| {name.split('::')[-1]} | {rounds} | {rmin:.2f} | {rmed:.2f} |")
    for label, k in (("min", 1), ("median", 2)):
        vals = sorted(r[k] for r in rows)
        print(f"\n{label}: largest ratio {vals[-1]:.2f} ({rows[[r[k] for r in rows].index(vals[-1])][0]}), "
              f"median ratio {statistics.median(vals):.2f}, "
              f"90th percentile {vals[min(len(vals) - 1, int(0.9 * len(vals)))]:.2f} over {len(vals)} benchmarks")
    return 0


if __name__ == "__main__":
    sys.exit(main())
