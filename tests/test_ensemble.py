"""Ensemble verdicts over histories (sdrepro.ensemble) and their dask scheduling."""
from __future__ import annotations

import os
import signal
import threading
import time

from pathlib import Path

import numpy as np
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
    assert history_seeds(7, 3, stride=2) == [7, 9, 11]
    with pytest.raises(ValueError, match="stride"):
        history_seeds(7, 3, stride=0)


def test_canary_resumes_from_its_checkpoint(tmp_path):
    path = tmp_path / "c.txt"
    path.write_text("3")
    out = canary_task({"path": str(path), "steps": 5, "delay": 0.0})
    assert out["started_at"] == 3 and out["steps"] == 5 and path.read_text() == "5"


# --------------------------------------------------------------------- histories
def _hashes(spec, folder):
    from sdrepro.protocols import sequential as sq
    from sdrepro.scene import Scene

    return {label: Scene.from_dict(d, base_dir=folder / "runs" / label).hash()
            for label, d in sq.planned_scenes(spec).items()}


def test_history_zero_is_the_single_history_path(tmp_path):
    """History 0 runs today's scenes (same hashes, so the run store reuses today's runs
    bit for bit); history k >= 1 differs only in its two random starts' seeds, none shared."""
    from sdrepro.protocols import histories as hs, sequential as sq

    spec = sq.figure3_spec("quick")
    # a continuation's source is "../<previous label>", relative to its run folder (the
    # hash holds it resolved): the same scene dicts give the same runs in any folder
    assert sq.planned_scenes(hs.sequential_history_spec(spec, 0)) == sq.planned_scenes(spec)
    today = _hashes(spec, tmp_path)
    assert _hashes(hs.sequential_history_spec(spec, 0), tmp_path) == today
    assert len(today) == len(sq.QUICK_RATES) + 1
    seeds = set()
    for k in range(4):
        sk = hs.sequential_history_spec(spec, k)
        seeds |= {sk.seed, sk.hs_seed}
        hk = _hashes(sk, tmp_path)
        if k:
            differ = {label for label in today if hk[label] != today[label]}
            # the two random starts differ; every run after the first continues from it
            # (the run store tells them apart by their source's fingerprint, not the hash)
            assert differ == {"gdot_0p1", "gdot_inf"}
    assert seeds == set(range(1997, 2005))  # 8 starts, 8 seeds
    # figures 4, 5 and 14's N = 25 (no hard spheres) take figure 3's history k: same seed
    assert hs.sequential_history_spec(sq.figure3_spec("quick", hard_spheres=False), 3).seed == \
        hs.sequential_history_spec(spec, 3).seed == 2003
    with pytest.raises(ValueError, match="history"):
        hs.sequential_history_spec(spec, -1)


def test_layout_and_refined_grid(tmp_path):
    from sdrepro.protocols import histories as hs, sequential as sq

    assert hs.history_dir("figure3", "quick", 3, tmp_path) == tmp_path / "ensemble" / "figure3-quick" / "h03"
    assert hs.history_dir("figure3", "standard", 0, tmp_path) == tmp_path / "ensemble" / "figure3" / "h00"
    assert hs.onset_runs_dir("quick", 1, tmp_path) == tmp_path / "ensemble" / "onset_runs-quick" / "h01"
    r = hs.refine_critical(sq.QUICK_RATES)
    assert list(r) == sorted(r) and {10.0, 11.0, 12.0, 13.0, 14.0, 15.0} <= set(r) and set(sq.QUICK_RATES) <= set(r)
    assert len(r) == len(sq.QUICK_RATES) + 3


def test_perturbation_is_the_papers_level_and_seeded_by_the_history():
    from sdrepro.engine import lattice_positions
    from sdrepro.protocols import histories as hs

    x = lattice_positions(25, 10.302)
    assert np.array_equal(hs.perturbed_positions(x, 0), x)       # history 0: unperturbed
    d1 = hs.perturbed_positions(x, 1) - x
    assert 0.5e-10 < d1.std() < 2e-10 and np.abs(d1).max() < 1e-9   # section 3.4's O(1e-10)
    assert np.array_equal(hs.perturbed_positions(x, 1) - x, d1)  # reproducible
    assert not np.allclose(hs.perturbed_positions(x, 2) - x, d1, atol=1e-12)
    assert hs.history_config()["perturbation"] == 1e-10


def test_options_are_checked_and_stripped():
    import argparse

    from sdrepro.protocols import histories as hs

    p = argparse.ArgumentParser()
    p.add_argument("--fidelity")
    hs.add_history_options(p)
    for bad, match in ((["--histories", "0"], "histories"), (["--histories", "2", "--workers", "0"], "workers"),
                       (["--workers", "2"], "--histories K >= 2"), (["--histories", "2", "--scheduler", "nowhere"],
                                                                     "scheduler")):
        with pytest.raises(ValueError, match=match):
            hs.check_history_options(p.parse_args(bad))
    assert hs.dispatch(p.parse_args([]), [], script="x.py", figure="f") is None   # K = 1: today's path
    argv = ["--fidelity", "quick", "--histories", "4", "--workers=2", "--out", "o", "--quiet"]
    assert hs._strip(argv, hs._OPTIONS) == ["--fidelity", "quick", "--quiet"]


def test_critical_rate_distribution():
    from sdrepro.protocols import histories as hs

    inf = float("inf")
    dis = [{10.0: False, 11.0: True, 12.0: True}, {10.0: False, 11.0: False, 12.0: True},
           {10.0: False, 11.0: False, 12.0: False}, {10.0: False, 11.0: True, 12.0: True}]
    d = hs.critical_rate_distribution([11.0, 12.0, inf, 11.0], dis)
    assert d["grid"] == [10.0, 11.0, 12.0] and d["histories"] == 4
    assert d["critical_fraction"] == {"10": 0.0, "11": 0.5, "12": 0.25} and d["none_fraction"] == 0.25
    assert d["disordering_fraction"] == {"10": 0.0, "11": 0.5, "12": 0.75}
    with pytest.raises(ValueError, match="one entry per history"):
        hs.critical_rate_distribution([11.0], dis)


def test_report_puts_single_and_ensemble_verdicts_side_by_side(tmp_path):
    import json

    from sdrepro.validation import VerdictTable, collect_report, judge

    cid = "S3_critical_shear_rate"
    (tmp_path / "fig-quick").mkdir()
    VerdictTable("fig", [judge(cid, 60.0, claims=CLAIMS, deviations={})]).write_json(tmp_path / "fig-quick" / "verdicts.json")
    table = ensemble_table("fig", [{"verdicts": {cid: _v(x, "pass" if 32 <= x <= 48 else "miss")}}
                                   for x in (40.0, 41.0, 60.0)], rule=RULE, claims=CLAIMS, deviations={})
    table["verdicts"][cid]["distribution"] = {"grid": [40.0, 60.0], "values": [40.0, 41.0, 60.0],
                                              "critical_fraction": {"40": 1 / 3, "60": 1 / 3},
                                              "none_fraction": 0.0, "disordering_fraction": {"40": 0.5},
                                              "histories": 3}
    (tmp_path / "ensemble" / "fig-quick").mkdir(parents=True)
    (tmp_path / "ensemble" / "fig-quick" / "verdicts.json").write_text(json.dumps(table))
    report = collect_report(tmp_path)
    assert "## Ensembles" in report
    row = next(line for line in report.splitlines() if line.startswith(f"| fig-quick | {cid} | miss"))
    cells = [c.strip() for c in row.split("|")[1:-1]]
    assert cells[3] == "60" and cells[4] == "3" and cells[5] == "41" and cells[7] == "0.67"
    assert cells[8] == "pass" and cells[9] == "yes"
    assert f"### fig-quick: {cid} over 3 histories" in report
    assert "| critical rate (fraction of histories) | 0.33 | 0.33 | 0.00 |" in report
    assert "ensemble/" not in collect_report(tmp_path / "fig-quick")   # no ensemble: no section


@pytest.mark.reproduction
def test_onset_history_starts_from_the_perturbed_ordered_state(tmp_path):
    """History k >= 1 of the onset protocol: the ordered start's final state plus its
    1e-10 a displacements, as a file start (strain 0: the final strain must be whole);
    history 0 is the start itself."""
    from sdrepro import io as sdio, runs as rs
    from sdrepro.driver import build_initial_state
    from sdrepro.protocols import histories as hs, onset as po
    from sdrepro.scene import Scene

    d = rs.paper_scene(10.0, "quick", init="lattice", disordered=False, duration=1.0, name="start")
    res = rs.ensure_run(d, tmp_path / "start", progress=False)
    x = sdio.load_final_positions(res.run_dir, 25)
    path = hs.perturbed_start_file(res.run_dir, 1, tmp_path / "starts", 25)
    with np.load(path) as z:
        dx = z["positions"] - x
    assert 0.5e-10 < dx.std() < 2e-10
    with pytest.raises(ValueError, match="unperturbed"):
        hs.perturbed_start_file(res.run_dir, 0, tmp_path / "starts", 25)
    run = po._data(res)
    start = po.OrderedStart(run, 10.0, 25, "lattice (quick fidelity)", "n", po.ordered_eta(run))
    assert po._for_history(po.OnsetConfig("quick", runs=tmp_path), start) is start
    s1 = po._for_history(po.OnsetConfig("quick", runs=tmp_path, history=1), start)
    assert s1.run.path == path and "history 1" in s1.source and s1.eta0 == start.eta0
    kw = po._source(s1.run)
    assert kw["init"] == "file" and po._source(start.run)["init"] == "run"
    scene = Scene.from_dict(rs.paper_scene(12.0, "quick", **kw, disordered=True, duration=1.0))
    state = build_initial_state(scene)
    h = scene.box.hx                                  # square cell, strain 0: periodic in x and y
    dd = np.asarray(state.positions) - x
    assert state.strain == 0.0 and np.max(np.abs(dd - h * np.round(dd / h))) < 1e-9
    with pytest.raises(ValueError, match="history"):
        po.OnsetConfig("quick", history=-1)
    short = rs.ensure_run(dict(d, duration=0.55, name="short"), tmp_path / "short", progress=False)
    with pytest.raises(ValueError, match="whole Lees-Edwards period"):
        hs.perturbed_start_file(short.run_dir, 1, tmp_path / "starts", 25)


@pytest.mark.reproduction
def test_quick_ensemble_of_two_histories_on_two_workers(tmp_path):
    """figure3.py --histories 2 --workers 2 at quick fidelity with short runs: each
    history in its folder with its own seeds, history 0 on today's scenes, the ensemble
    table in the issue's layout, the figure with the spread."""
    import json
    import runpy

    script = Path(__file__).resolve().parents[1] / "reproductions" / "figure3.py"
    main = runpy.run_path(str(script))["main"]
    argv = ["--fidelity", "quick", "--results", str(tmp_path), "--rates", "0.1,10", "--no-hard-spheres",
            "--duration-ordered", "0.5", "--quiet", "--histories", "2", "--workers", "2"]
    assert main(argv) in (0, 1)
    folder = tmp_path / "ensemble" / "figure3-quick"
    table = json.loads((folder / "verdicts.json").read_text())
    v1 = table["verdicts"]["V1_eta_0p1"]
    assert v1["histories"] == 2 and len(v1["values"]) == 2 and v1["values"][0] != v1["values"][1]
    assert set(v1) >= {"median", "interval", "values", "pass_fraction", "histories", "verdict", "reason"}
    assert table["verdicts"]["V2_eta_1"]["verdict"] == "not run"
    assert (folder / "figure3.png").is_file() and len(table["eta_bar"]["0.1"]) == 2
    assert "distribution" in table["verdicts"]["V4_critical_shear_rate_N25"]
    for k, seed in ((0, 1997), (1, 1999)):
        h = json.loads((folder / f"h{k:02d}" / "verdicts.json").read_text())
        assert h["meta"]["history"] == k and h["meta"]["seeds"][0] == seed
        assert h["verdicts"]["V1_eta_0p1"]["value"] == v1["values"][k]
    from sdrepro.protocols import sequential as sq

    spec = sq.SequentialSpec("quick", (0.1, 10.0), hard_spheres=False, duration_ordered=0.5)
    today = _hashes(spec, folder / "h00")   # what figure3.py --histories 1 runs, in h00's place
    for label in ("gdot_0p1", "gdot_10"):
        meta = json.loads((folder / "h00" / "runs" / label / "metadata.json").read_text())
        assert meta["scene_hash"] == today[label]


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


def test_a_failed_task_is_named_and_the_others_go_on_with_keep_going(tmp_path):
    """keep_going: the task that raises becomes a TaskFailed with its error, the others
    finish; without it the failure raises."""
    from sdrepro.ensemble import TaskFailed

    ok = {"path": str(tmp_path / "ok.txt"), "steps": 2, "delay": 0.0}
    bad = {"path": str(tmp_path / "bad.txt"), "steps": -1, "delay": 0.0}
    logged = []
    results = run_tasks(_failing_canary, [ok, bad], cluster=ClusterSpec(workers=2, retries=0),
                        progress=False, log=logged.append, desc="canary", keep_going=True)
    assert results[0]["steps"] == 2
    assert isinstance(results[1], TaskFailed) and results[1].index == 1
    assert "ValueError: jammed (stand-in)" in results[1].error
    assert any("task 1 failed" in s for s in logged)
    with pytest.raises(ValueError, match="jammed"):
        run_tasks(_failing_canary, [bad], cluster=ClusterSpec(workers=1, retries=0),
                  progress=False, log=lambda s: None, desc="canary")


def _failing_canary(spec):
    """canary_task, raising for ``steps < 0`` (a history that fails)."""
    from sdrepro.ensemble import canary_task as task

    if spec["steps"] < 0:
        raise ValueError("jammed (stand-in)")
    return task(spec)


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


def test_report_finished_judges_the_finished_histories_and_runs_nothing(tmp_path):
    """--report-finished: the ensemble table over the histories with a verdicts.json (two
    of four here), marked partial in the table, its summary and the report; no cluster is
    started (no history runs); none finished is a clear error."""
    import argparse
    import json

    from sdrepro.protocols import histories as hs
    from sdrepro.validation import VerdictTable, collect_report, judge

    p = argparse.ArgumentParser()
    p.add_argument("--fidelity", default="quick")
    p.add_argument("--results", default=str(tmp_path))
    hs.add_history_options(p)
    args = p.parse_args(["--histories", "4", "--report-finished"])
    cid = "S3_critical_shear_rate"
    with pytest.raises(ValueError, match="no history under .* has finished"):
        hs.dispatch(args, [], script="x.py", figure="fig", log=lambda s: None)
    for k, x in ((0, 40.0), (2, 60.0)):
        d = hs.history_dir("fig", "quick", k, tmp_path)
        d.mkdir(parents=True)
        VerdictTable("fig", [judge(cid, x, claims=CLAIMS, deviations={})]).write_json(d / "verdicts.json")
    lines = []
    ens = hs.dispatch(args, [], script="x.py", figure="fig", log=lines.append)
    assert [h.name for h in ens.history_dirs] == ["h00", "h02"]
    meta = ens.table["meta"]
    assert meta["partial"] is True and meta["histories"] == 2 and meta["histories_requested"] == 4
    assert meta["scheduler"] is None and not any("dask:" in s for s in lines)
    assert ens.table["verdicts"][cid]["values"] == [40.0, 60.0]
    assert any("partial: 2 of 4 finished" in s for s in lines)
    saved = json.loads((hs.ensemble_dir("fig", "quick", tmp_path) / "verdicts.json").read_text())
    assert saved["meta"]["partial"] is True
    assert f"| fig-quick (partial: 2 of 4) | {cid} |" in collect_report(tmp_path)
    with pytest.raises(ValueError, match="--report-finished: give --histories"):
        hs.check_history_options(p.parse_args(["--report-finished"]))


def test_a_failed_history_is_named_and_left_out_of_the_verdicts(tmp_path, monkeypatch):
    """dispatch: a history whose task failed (a jammed layer) is listed in the table's meta
    and its report, the verdicts are over the others (partial); all failing is an error."""
    import argparse

    from sdrepro import ensemble
    from sdrepro.protocols import histories as hs
    from sdrepro.validation import VerdictTable, judge

    cid = "S3_critical_shear_rate"
    p = argparse.ArgumentParser()
    p.add_argument("--fidelity", default="quick")
    p.add_argument("--results", default=str(tmp_path))
    hs.add_history_options(p)
    args = p.parse_args(["--histories", "2"])

    def fake_run_tasks(fn, tasks, *, keep_going=False, **kw):
        assert keep_going
        out = []
        for i, t in enumerate(tasks):
            if i == 1:
                out.append(ensemble.TaskFailed(i, "RuntimeError: history 1 exited 2; ...\nlikely cause: the layer jammed"))
                continue
            d = Path(t.folder)
            d.mkdir(parents=True, exist_ok=True)
            VerdictTable("fig", [judge(cid, 40.0, claims=CLAIMS, deviations={})]).write_json(d / "verdicts.json")
            out.append({"k": i, "folder": t.folder, "exit_code": 0, "wall_s": 0.0})
        return out

    monkeypatch.setattr(ensemble, "run_tasks", fake_run_tasks)
    lines = []
    ens = hs.dispatch(args, [], script="x.py", figure="fig", log=lines.append)
    meta = ens.table["meta"]
    assert [h.name for h in ens.history_dirs] == ["h00"] and meta["partial"] is True
    assert meta["failed"] == [{"history": "h01", "error": "RuntimeError: history 1 exited 2; ...\n"
                                                         "likely cause: the layer jammed"}]
    assert ens.table["verdicts"][cid]["values"] == [40.0]
    assert any("history h01 FAILED and is not counted: likely cause: the layer jammed" in s for s in lines)
    from sdrepro.ensemble import failure_line
    err = "junk |███| 50/150\nfigure3.py: x: the run failed at strain 89.1: 53 pairs overlap\nfigure3.py: a rerun would replay"
    assert failure_line(err) == "the run failed at strain 89.1: 53 pairs overlap"

    def all_fail(fn, tasks, **kw):
        return [ensemble.TaskFailed(i, "RuntimeError: boom") for i in range(len(tasks))]

    monkeypatch.setattr(ensemble, "run_tasks", all_fail)
    with pytest.raises(RuntimeError, match="every history failed"):
        hs.dispatch(args, [], script="x.py", figure="fig2", log=lambda s: None)
