"""``tools/scaling_report.py``: the log–log fit of the cost against N and its outputs."""
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

TOOL = Path(__file__).resolve().parents[1] / "tools" / "scaling_report.py"


@pytest.fixture(scope="module")
def tool():
    spec = importlib.util.spec_from_file_location("scaling_report", TOOL)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_fit_recovers_an_exact_power_law(tool):
    n = np.array([25, 100, 400, 900, 1600])
    fit = tool.fit_power_law(n, 3e-7 * n ** 2.7)
    assert fit["exponent"] == pytest.approx(2.7, abs=1e-12)
    assert fit["prefactor"] == pytest.approx(3e-7, rel=1e-10)
    assert fit["points"] == 5
    with pytest.raises(ValueError, match="positive"):
        tool.fit_power_law([25, 100], [1.0, 0.0])


def _bench_json(path, points):
    benchmarks = [{"name": f"test_scaling[{p['n']}-{p['state']}]", "extra_info": p} for p in points]
    benchmarks.append({"name": "test_step_full_sd[25]", "extra_info": {"step_us": 80.0}})
    path.write_text(json.dumps({"benchmarks": benchmarks}))
    return path


def test_report_from_benchmark_json(tool, tmp_path):
    pts = []
    for state, p_step in (("ordered", 3.0), ("disordered", 2.5)):
        for n in (25, 100, 400):
            # the N = 25 step off the power law (per-call overheads): the asymptotic fit ignores it
            step = 1e-9 * n ** p_step * (10.0 if n == 25 else 1.0)
            pts.append(dict(n=n, state=state, step_s=step, far_field_s=1e-8 * n ** 2.5, peak_rss_mb=200 + 0.1 * n,
                            pcg_step_s=2e-8 * n ** 2.0))
    src = _bench_json(tmp_path / "0001_bench.json", pts)
    assert tool.main([str(src), "--results", str(tmp_path / "res")]) == 0
    out = json.loads((tmp_path / "res" / "scaling" / "scaling.json").read_text())
    assert len(out["points"]) == 6
    assert out["fits"]["ordered"]["step_s"]["asymptotic"]["exponent"] == pytest.approx(3.0, abs=1e-9)
    assert out["fits"]["disordered"]["step_s"]["asymptotic"]["exponent"] == pytest.approx(2.5, abs=1e-9)
    assert out["fits"]["ordered"]["step_s"]["all"]["exponent"] < 2.6  # pulled down by the N = 25 point
    assert out["fits"]["ordered"]["far_field_s"]["all"]["exponent"] == pytest.approx(2.5, abs=1e-9)
    assert out["fits"]["disordered"]["pcg_step_s"]["all"]["exponent"] == pytest.approx(2.0, abs=1e-9)
    assert (tmp_path / "res" / "scaling" / "scaling.png").stat().st_size > 1000


def test_report_names_missing_fields(tool, tmp_path):
    src = _bench_json(tmp_path / "b.json", [dict(n=25, state="ordered", step_s=1.0)])
    with pytest.raises(ValueError, match="far_field_s"):
        tool.load_points([src])


def test_a_scaling_points_peak_memory_is_its_own_not_its_parents():
    """``benchmarks/memory.py``'s ``peak_rss_mb`` (the scaling and memory benchmarks') in a fresh child of a process that holds ~400 MB reports
    the child's own footprint (``ru_maxrss`` reported the parent's for every point)."""
    import subprocess
    import sys

    bench = Path(__file__).resolve().parents[1] / "benchmarks"
    held = np.ones(50_000_000)  # 400 MB, touched
    code = ("import importlib.util as u; s = u.spec_from_file_location('b', %r); m = u.module_from_spec(s); "
            "s.loader.exec_module(m); import numpy; x = numpy.ones(12_500_000); print(m.peak_rss_mb())"
            % str(bench / "memory.py"))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    child = float(out.stdout.split()[-1])
    assert 100.0 < child < 300.0, child  # its own 100 MB array and numpy, not the parent's 400 MB
    assert held.sum() == 50_000_000
