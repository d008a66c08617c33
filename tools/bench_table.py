"""Render the README's per-step speed table from a saved pytest-benchmark JSON.

The README's speed numbers are not typed in: they are this script's rendering of
the committed baseline ``benchmarks/baseline/baseline.json`` (``make bench``'s
output, see ``benchmarks/baseline/MACHINE.md``), between the markers

    <!-- bench-table:begin (tools/bench_table.py; make bench-readme) -->
    <!-- bench-table:end -->

Usage::

    python tools/bench_table.py [BASELINE.json]                  # print the table
    python tools/bench_table.py [BASELINE.json] --readme README.md   # rewrite the block
    python tools/bench_table.py [BASELINE.json] --check README.md    # exit 1 if the block differs
    python tools/bench_table.py [BASELINE.json] --machine benchmarks/baseline/MACHINE.md
                                 # rewrite MACHINE.md's machine block (markers machine:begin/end)

Times are the minimum over the rounds (the least disturbed measurement on a
shared machine) and the median beside it, in microseconds.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
DEFAULT_BASELINE = REPO / "benchmarks" / "baseline" / "baseline.json"
BEGIN = "<!-- bench-table:begin (tools/bench_table.py; make bench-readme) -->"
END = "<!-- bench-table:end -->"
MACHINE_BEGIN = "<!-- machine:begin (tools/bench_table.py --machine; make bench-baseline) -->"
MACHINE_END = "<!-- machine:end -->"

#: benchmark function -> (what it times, extra_info key of its floor or None, floor's name)
ROWS = {
    "test_step_full_sd": ("one AB4 step, full SD (Ewald far field cached, exact lubrication, electrostatics)",
                          "floor3N_us", "dpotrf of R_VV (3N x 3N)"),
    "test_step_lubrication_only": ("one AB4 step, lubrication only (phi_a = 0.3, sparse solve)",
                                   "floor_splu_us", "SuperLU of the 3N x 3N block"),
    "test_far_field_refresh": ("one (M_inf)^-1 build (every T_inv = 0.1 strain)", None, ""),
    "test_bench_resistance": ("one (M_inf)^-1 build, the full 6N x 6N inverse (tol 1e-10)", None, ""),
    "test_bench_kinematic_resistance": (
        "the same rebuild in factored form (R_VV_inf and R_VE.E only; the engine's from N = 200)", None, ""),
    "test_bench_resistance_standard_disordered": (
        "one (M_inf)^-1 build, the standard's disordered far field (tol 1e-6, every 0.01 strain)", None, ""),
}


def _fmt_us(seconds: float) -> str:
    us = seconds * 1e6
    return f"{us:.0f}" if us >= 100 else f"{us:.1f}"


def render(data: dict, source: str = "benchmarks/baseline/baseline.json") -> str:
    """Markdown table of the per-step benchmarks in ``data`` (a pytest-benchmark JSON dict)."""
    benches = data.get("benchmarks") or []
    lines = ["| what | N | min [µs] | median [µs] | rounds | floor [µs] | min / floor |",
             "|---|---:|---:|---:|---:|---:|---:|"]
    found = 0
    for func, (what, floor_key, floor_name) in ROWS.items():
        rows = [b for b in benches if b.get("name", "").split("[")[0] == func]
        rows.sort(key=lambda b: int((b.get("params") or {}).get("n", 0)))
        for b in rows:
            st, extra = b["stats"], b.get("extra_info") or {}
            n = (b.get("params") or {}).get("n", "")
            if floor_key and floor_key in extra:
                floor = f"{extra[floor_key]:.0f} ({floor_name})"
                ratio = f"{st['min'] * 1e6 / extra[floor_key]:.2f}"
            else:
                floor = ratio = "–"
            lines.append(f"| {what} | {n} | {_fmt_us(st['min'])} | {_fmt_us(st['median'])} | {st['rounds']} "
                         f"| {floor} | {ratio} |")
            found += 1
    if not found:
        raise ValueError(f"{source}: none of the benchmarks {', '.join(ROWS)} is in this file; "
                         "render a JSON saved by `make bench`")
    mi = data.get("machine_info") or {}
    cpu = (mi.get("cpu") or {}).get("brand_raw", "unknown CPU")
    when = str(data.get("datetime", ""))[:10]
    commit = str((data.get("commit_info") or {}).get("id", ""))[:10]
    threads = (mi.get("sdrepro") or {}).get("OPENBLAS_NUM_THREADS", "?")
    lines += ["", f"Measured by `make bench` on {when} (commit {commit}), {cpu}, "
              f"Python {mi.get('python_version', '?')}, OPENBLAS_NUM_THREADS={threads}, on a shared machine "
              f"(`{source}`; machine in `benchmarks/baseline/MACHINE.md`)."]
    return "\n".join(lines)


def render_machine(data: dict) -> str:
    """Markdown list of the machine a pytest-benchmark JSON was measured on."""
    mi = data.get("machine_info") or {}
    cpu = mi.get("cpu") or {}
    sd = mi.get("sdrepro") or {}
    items = [
        ("CPU", cpu.get("brand_raw", "?")),
        ("logical cores", sd.get("logical_cores", cpu.get("count", "?"))),
        ("platform", f"{mi.get('system', '?')} {mi.get('release', '')} {mi.get('machine', '')}".strip()),
        ("Python", f"{mi.get('python_implementation', '')} {mi.get('python_version', '?')}".strip()),
        ("numpy / scipy / numba", f"{sd.get('numpy', '?')} / {sd.get('scipy', '?')} / {sd.get('numba', '?')}"),
        ("BLAS", sd.get("blas", "?")),
        ("BLAS threads", f"OPENBLAS_NUM_THREADS={sd.get('OPENBLAS_NUM_THREADS', '?')}, "
                         f"OMP_NUM_THREADS={sd.get('OMP_NUM_THREADS', '?')}"),
        ("measured", f"{data.get('datetime', '?')} (commit {str((data.get('commit_info') or {}).get('id', '?'))[:10]}"
                     f"{', uncommitted changes' if (data.get('commit_info') or {}).get('dirty') else ''})"),
        ("benchmarks", len(data.get("benchmarks") or [])),
    ]
    return "\n".join(f"* {k}: {v}" for k, v in items)


def replace_block(text: str, table: str, where: str = "README.md", begin: str = BEGIN, end: str = END) -> str:
    """``text`` with the block between ``begin`` and ``end`` replaced by ``table``."""
    pattern = re.compile(re.escape(begin) + r"\n.*?" + re.escape(end), re.S)
    if len(pattern.findall(text)) != 1:
        raise ValueError(f"{where}: needs exactly one block from the line '{begin}' to the line '{end}'")
    return pattern.sub(lambda _m: f"{begin}\n{table}\n{end}", text)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="bench_table.py", description=__doc__.split("\n\n")[0])
    p.add_argument("baseline", nargs="?", default=str(DEFAULT_BASELINE), help="pytest-benchmark JSON")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--readme", help="rewrite the marked block of this file")
    g.add_argument("--check", help="exit 1 if the marked block of this file is not the rendering")
    g.add_argument("--machine", help="rewrite the machine block of this file (MACHINE.md)")
    args = p.parse_args(argv)
    path = Path(args.baseline)
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        print(f"bench_table.py: cannot read {path} ({exc}); run `make bench` and pass its JSON", file=sys.stderr)
        return 2
    try:
        source = str(path.resolve().relative_to(REPO))
    except ValueError:
        source = str(path)
    try:
        target = args.readme or args.check or args.machine
        if args.machine:
            text = Path(target).read_text()
            new = replace_block(text, render_machine(data), target, MACHINE_BEGIN, MACHINE_END)
        else:
            table = render(data, source)
            if target is None:
                print(table)
                return 0
            text = Path(target).read_text()
            new = replace_block(text, table, target)
    except ValueError as exc:
        print(f"bench_table.py: {exc}", file=sys.stderr)
        return 2
    if args.check:
        if new != text:
            print(f"bench_table.py: {target}'s speed table is not the rendering of {source}; "
                  "run `make bench-readme`", file=sys.stderr)
            return 1
        return 0
    fd, tmp = tempfile.mkstemp(dir=Path(target).parent, prefix=".readme.", suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write(new)
    os.chmod(tmp, os.stat(target).st_mode & 0o777)
    os.replace(tmp, target)
    print(f"bench_table.py: {target} updated from {source}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
