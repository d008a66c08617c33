"""`make bench` collects every benchmark file.

The benchmarks are ``benchmarks/bench_*.py``; pytest's default ``test_*.py``
pattern collects none of them from the directory, and ``make bench`` then ran
nothing (exit 5) until its recipe named the pattern. This runs the recipe's
pytest command with ``--collect-only`` (no benchmark is timed).
"""
import functools
import os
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


@functools.lru_cache(maxsize=1)
def _collect_bench():
    """The bench recipe's pytest with --collect-only (once per session: two tests read it)."""
    cmd = [a for a in _bench_recipe() if a != "--benchmark-autosave"] + ["--collect-only"]
    return subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300)


def test_make_bench_collects_every_benchmark_file():
    out = _collect_bench()
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    files = sorted(p.name for p in (REPO / "benchmarks").glob("bench_*.py"))
    collected = {ln.split("::")[0].split("/")[-1] for ln in out.stdout.splitlines() if "::" in ln}
    assert files and collected == set(files)


# --- make bench-compare: the recipe's own pytest-benchmark flags on a tiny benchmark ---------

_TINY_BENCH = '''
import os
import time


def kernel():
    """A stand-in kernel: 2 ms of sleep (stable under load: a sleep is never shorter)."""
    time.sleep(0.002)


def test_kernel(benchmark):
    benchmark.pedantic(kernel, rounds=40, iterations=1, warmup_rounds=1)
'''

# a conftest that slows the kernel when SDREPRO_SLOW_KERNEL is set (the "deliberate regression")
_SLOWING_CONFTEST = '''
import os
import time

import pytest


@pytest.fixture(autouse=True)
def _slow_kernel(monkeypatch, request):
    factor = float(os.environ.get("SDREPRO_SLOW_KERNEL", "0") or 0)
    if factor:
        mod = request.module
        fast = mod.kernel

        def slowed():
            fast()
            time.sleep(0.002 * factor)

        monkeypatch.setattr(mod, "kernel", slowed)
'''


def _make_vars() -> dict:
    text = (REPO / "Makefile").read_text()
    return dict(re.findall(r"^(\w+)\s*\?=\s*(.*?)\s*$", text, re.M))


def _compare_recipe(bench_dir, baseline, storage) -> list[str]:
    text = (REPO / "Makefile").read_text()
    m = re.search(r"^bench-compare:.*\n((?:\t.*\n)+)", text, re.M)
    assert m, "no bench-compare target in the Makefile"
    recipe = m.group(1).replace("\\\n", " ")
    line = next(ln.strip() for ln in recipe.splitlines() if "pytest" in ln)
    line = line.replace("$(BENCH_BASELINE)", str(baseline)).replace("$(BENCH_FAIL)", _make_vars()["BENCH_FAIL"])
    args = shlex.split(line.replace("$(VPY)", sys.executable))
    assert "benchmarks" in args and not any("$(" in a for a in args), args
    args = [str(bench_dir) if a == "benchmarks" else a for a in args]
    return args + [f"--benchmark-storage=file://{storage}", "-p", "no:cacheprovider"]


def test_bench_compare_detects_a_slowed_kernel_and_passes_an_unchanged_one(tmp_path):
    bench = tmp_path / "benchdir"
    bench.mkdir()
    (bench / "bench_tiny.py").write_text(_TINY_BENCH)
    (bench / "conftest.py").write_text(_SLOWING_CONFTEST)
    baseline = tmp_path / "baseline.json"
    storage = tmp_path / "storage"
    env = {k: v for k, v in os.environ.items() if k != "SDREPRO_SLOW_KERNEL"}
    make_base = [sys.executable, "-m", "pytest", str(bench), "-q", "-o", "python_files=bench_*.py",
                 "--benchmark-only", f"--benchmark-json={baseline}", "-p", "no:cacheprovider"]
    out = subprocess.run(make_base, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and baseline.is_file(), out.stdout[-2000:] + out.stderr[-2000:]

    field, pct = _make_vars()["BENCH_FAIL"].split(":")
    threshold = float(pct.rstrip("%")) / 100.0
    cmd = _compare_recipe(bench, baseline, storage)
    same = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert same.returncode == 0, same.stdout[-3000:] + same.stderr[-3000:]
    assert "Comparing against benchmarks from" in same.stdout + same.stderr
    # slowed by five times the threshold: 2 ms -> 2 ms * (1 + 5 * threshold). The minimum of 40
    # sleeps is late by scheduling only when every one of them is (a machine loaded far beyond
    # its cores), so neither run's minimum is likely to move by the threshold unless slowed.
    slow_env = dict(env, SDREPRO_SLOW_KERNEL=str(5 * threshold))
    slow = subprocess.run(cmd, cwd=tmp_path, env=slow_env, capture_output=True, text=True, timeout=120)
    text = slow.stdout + slow.stderr
    assert slow.returncode != 0 and "Performance has regressed" in text, text[-3000:]
    assert "test_kernel" in text and f"Field '{field}'" in text


def test_baseline_holds_every_benchmark_and_its_machine():
    import json

    data = json.loads((REPO / _make_vars()["BENCH_BASELINE"]).read_text())
    out = _collect_bench()
    collected = {ln.strip() for ln in out.stdout.splitlines() if "::" in ln}
    assert collected and collected == {b["fullname"] for b in data["benchmarks"]}
    sd = data["machine_info"]["sdrepro"]
    assert sd["OPENBLAS_NUM_THREADS"] == "1" and data["machine_info"]["cpu"]["brand_raw"]
    machine = (REPO / "benchmarks" / "baseline" / "MACHINE.md").read_text()
    assert data["machine_info"]["cpu"]["brand_raw"] in machine


def test_readme_speed_table_is_the_rendering_of_the_baseline():
    out = subprocess.run([sys.executable, str(REPO / "tools" / "bench_table.py"), "--check",
                          str(REPO / "README.md")], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr


def test_bench_table_renders_rows_and_refuses_a_file_without_them(tmp_path):
    import json

    bench = {"name": "test_step_full_sd[25]", "params": {"n": 25}, "fullname": "x",
             "stats": {"min": 66e-6, "median": 70e-6, "rounds": 100},
             "extra_info": {"floor3N_us": 22.0}}
    data = {"benchmarks": [bench], "machine_info": {"cpu": {"brand_raw": "Test CPU"}}, "datetime": "2026-12-17"}
    (tmp_path / "b.json").write_text(json.dumps(data))
    out = subprocess.run([sys.executable, str(REPO / "tools" / "bench_table.py"), str(tmp_path / "b.json")],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert "| 25 | 66.0 | 70.0 | 100 | 22 (dpotrf of R_VV (3N x 3N)) | 3.00 |" in out.stdout
    (tmp_path / "e.json").write_text(json.dumps({"benchmarks": []}))
    bad = subprocess.run([sys.executable, str(REPO / "tools" / "bench_table.py"), str(tmp_path / "e.json")],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "none of the benchmarks" in bad.stderr
    (tmp_path / "R.txt").write_text("no markers\n")
    bad = subprocess.run([sys.executable, str(REPO / "tools" / "bench_table.py"), str(tmp_path / "b.json"),
                          "--readme", str(tmp_path / "R.txt")], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "exactly one block" in bad.stderr
