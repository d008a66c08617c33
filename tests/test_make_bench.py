"""`make bench` collects every benchmark file.

The benchmarks are ``benchmarks/bench_*.py``; pytest's default ``test_*.py``
pattern collects none of them from the directory, and ``make bench`` then ran
nothing (exit 5) until its recipe named the pattern. This runs the recipe's
pytest command with ``--collect-only`` (no benchmark is timed).
"""
import re
import shlex
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _bench_recipe() -> list[str]:
    text = (REPO / "Makefile").read_text()
    m = re.search(r"^bench:.*\n((?:\t.*\n)+)", text, re.M)
    assert m, "no bench target in the Makefile"
    recipe = m.group(1).replace("\\\n", " ")
    line = next(ln.strip() for ln in recipe.splitlines() if "pytest" in ln)
    return shlex.split(line.replace("$(VPY)", sys.executable))


def test_make_bench_collects_every_benchmark_file():
    cmd = [a for a in _bench_recipe() if a != "--benchmark-autosave"] + ["--collect-only"]
    out = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    files = sorted(p.name for p in (REPO / "benchmarks").glob("bench_*.py"))
    collected = {ln.split("::")[0].split("/")[-1] for ln in out.stdout.splitlines() if "::" in ln}
    assert files and collected == set(files)
