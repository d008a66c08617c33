"""Ensemble verdicts over histories (sdrepro.ensemble) and their dask scheduling."""
from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from sdrepro.ensemble import (ClusterSpec, EnsembleRule, canary_task, ensemble_table, ensemble_verdict,
                              history_seeds, load_ensemble_rule, run_tasks, value_statistics)
from sdrepro.validation import load_claims

CLAIMS = load_claims()
RULE = EnsembleRule(min_pass_fraction=0.5, history_dependent=(0.2, 0.8), interval_percentiles=(16.0, 84.0))


def _v(value, verdict):
    return {"value": value, "verdict": verdict, "reason": ""}


def test_rule_file_is_the_documented_rule():
    rule = load_ensemble_rule()
    assert 0 < rule.min_pass_fraction <= 1
    lo, hi = rule.history_dependent
    assert 0 <= lo < hi <= 1
    assert rule.interval_percentiles == (16.0, 84.0)


def test_statistics_of_numbers_and_mappings():
    s = value_statistics([1.0, 2.0, 3.0, 4.0, 100.0])
    assert s["median"] == 3.0 and s["min"] == 1.0 and s["max"] == 100.0 and s["n_finite"] == 5
    lo, hi = s["interval"]
    assert 1.0 < lo < 3.0 < hi < 100.0
    m = value_statistics([{12: 1.0, 15: 2.0}, {12.0: 3.0, 15: 4.0}])
    assert m["per_key"]["12"]["median"] == 2.0 and m["per_key"]["15"]["median"] == 3.0
    assert value_statistics(["four real", "four real"]) is None
    # nan histories (no onset, say) do not enter the median
    assert value_statistics([1.0, float("nan"), 3.0])["n_finite"] == 2


def test_pass_needs_the_median_in_band_and_half_the_histories():
    cid = "S3_critical_shear_rate"          # band [32, 48]
    ok = ensemble_verdict(cid, [_v(40, "pass"), _v(41, "pass"), _v(60, "miss")], rule=RULE,
                          claims=CLAIMS, deviations={})
    assert ok["verdict"] == "pass" and ok["median"] == 41 and ok["histories"] == 3
    assert ok["pass_fraction"] == pytest.approx(2 / 3) and ok["history_dependent"]
    bad = ensemble_verdict(cid, [_v(40, "pass"), _v(60, "miss"), _v(61, "miss")], rule=RULE,
                           claims=CLAIMS, deviations={})
    assert bad["verdict"] == "miss" and "band does not hold the median" in bad["reason"]
    steady = ensemble_verdict(cid, [_v(40, "pass")] * 8, rule=RULE, claims=CLAIMS, deviations={})
    assert steady["verdict"] == "pass" and not steady["history_dependent"]


def test_deviation_only_when_every_failing_history_is_the_documented_value():
    cid = "S3_critical_shear_rate"
    dev = {cid: {"value": 64.36, "tolerance": 0.01, "reason": "r"}}
    same = ensemble_verdict(cid, [_v(64.36, "deviation")] * 4, rule=RULE, claims=CLAIMS, deviations=dev)
    assert same["verdict"] == "deviation"
    other = ensemble_verdict(cid, [_v(64.36, "deviation")] * 3 + [_v(70.0, "miss")], rule=RULE,
                             claims=CLAIMS, deviations=dev)
    assert other["verdict"] == "miss"


def test_not_run_histories_do_not_count():
    cid = "S3_critical_shear_rate"
    v = ensemble_verdict(cid, [_v(None, "not run")] * 3, rule=RULE, claims=CLAIMS, deviations={})
    assert v["verdict"] == "not run" and v["histories"] == 0
    table = ensemble_table("t", [{"verdicts": {cid: _v(40.0, "pass")}}, {"verdicts": {}}],
                           rule=RULE, claims=CLAIMS, deviations={})
    assert table["verdicts"][cid]["histories"] == 1 and table["meta"]["histories"] == 2


def test_bad_input_is_refused_before_any_work():
    with pytest.raises(ValueError, match="workers"):
        ClusterSpec(workers=0)
    with pytest.raises(ValueError, match="scheduler"):
        ClusterSpec(scheduler="nowhere")
    with pytest.raises(ValueError, match="histories"):
        history_seeds(7, 0)
    assert history_seeds(7, 3) == [7, 8, 9]


def test_canary_resumes_from_its_checkpoint(tmp_path):
    path = tmp_path / "c.txt"
    path.write_text("3")
    out = canary_task({"path": str(path), "steps": 5, "delay": 0.0})
    assert out["started_at"] == 3 and out["steps"] == 5 and path.read_text() == "5"


@pytest.mark.reproduction
def test_killed_worker_loses_no_finished_task_and_its_task_resumes(tmp_path):
    """kill -9 of the worker running one task: the finished task is kept, the killed one is
    rescheduled (the LocalCluster's nanny restarts the worker) and resumes from its
    checkpoint instead of starting over."""
    quick = {"path": str(tmp_path / "quick.txt"), "steps": 1, "delay": 0.0}
    slow = {"path": str(tmp_path / "slow.txt"), "steps": 60, "delay": 0.1}
    killed = []

    def killer():
        deadline = time.time() + 60
        slow_path = tmp_path / "slow.txt"
        while time.time() < deadline:
            if slow_path.is_file() and int(slow_path.read_text() or 0) >= 10:
                pid = int((tmp_path / "slow.pid").read_text())
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
                return
            time.sleep(0.05)

    threading.Thread(target=killer, daemon=True).start()
    results = run_tasks(_pid_noting_canary, [quick, slow], cluster=ClusterSpec(workers=2, retries=0),
                        progress=False, log=lambda s: None, desc="canary")
    assert killed, "the slow task never reached step 10"
    q, s = results
    assert q["steps"] == 1 and q["started_at"] == 0
    assert s["steps"] == 60 and s["started_at"] >= 10, s     # resumed, not restarted
    assert s["pid"] != killed[0]


def _pid_noting_canary(spec):
    """canary_task that notes its worker's pid beside its checkpoint (for the kill)."""
    from pathlib import Path

    from sdrepro.ensemble import canary_task as task

    if spec["steps"] > 1:
        Path(spec["path"]).with_suffix(".pid").write_text(str(os.getpid()))
    return task(spec)


# the workers must unpickle _pid_noting_canary by value (tests/ is not an installed package)
try:  # pragma: no cover - depends on the installed cloudpickle
    import sys

    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
except Exception:  # noqa: BLE001
    pass
