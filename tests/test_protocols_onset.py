"""``sdrepro.protocols.onset``: the section 3.2/3.4 protocol's rules, inputs and small helpers.

The rules are checked against ``reference_data/rules.toml`` read here with ``tomllib``
(the ``[onset]`` table and the shared ``[evaluators]`` entries); the growth fit against a
synthetic exponential of known rate; the start-run paths against the results layout of
:mod:`sdrepro.paths`. The protocol's runs (extension, start rate, missing starts, pair
choice, Fourier windows) are tested in ``test_repro_onset.py``.
"""
from __future__ import annotations

import csv
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from sdrepro import paths
from sdrepro.protocols import onset as po

RULES = Path(__file__).resolve().parents[1] / "reference_data" / "rules.toml"


def test_rules_are_the_rules_table_with_the_shared_evaluator_entries():
    with open(RULES, "rb") as f:
        table = tomllib.load(f)
    r = po.rules()
    for field, value in vars(r).items():
        if field in po.SHARED_RULES:
            want = table["evaluators"][po.SHARED_RULES[field]]["value"]
        else:
            want = table["onset"][field]["value"]
        assert value == (tuple(want) if isinstance(value, tuple) else want), field
    c = r.criterion
    assert (c.high_factor, c.low_factor, c.min_duration, c.reference_duration) == \
        (r.onset_high_factor, r.onset_low_factor, r.onset_min_duration, r.onset_reference_duration)
    with pytest.raises(KeyError, match=r"\[onset\]: missing eta0_skip"):
        po.OnsetRules.from_table({})


def test_config_checks_its_level_and_places_its_runs(tmp_path):
    with pytest.raises(ValueError, match="^fidelity: unknown level 'fast'"):
        po.OnsetConfig("fast")
    assert po.OnsetConfig("quick").quick and not po.OnsetConfig("paper").quick
    assert po.OnsetConfig("quick", runs=tmp_path).runs_dir == tmp_path
    cfg = po.OnsetConfig("quick", results=tmp_path)
    assert cfg.runs_dir == paths.figure_dir(po.RUNS_FOLDER, "quick", tmp_path)


def test_start_runs_and_their_make_targets():
    r = Path("/r")
    assert po.sequential_run(25, 10.0, "standard", r) == \
        paths.figure_dir("figure3", "standard", r) / "runs" / "gdot_10"
    assert po.sequential_run(36, 15.0, "quick", r) == \
        paths.figure_dir("figure14", "quick", r) / "runs" / "n36_gdot_15"
    assert po.make_target(25, "standard") == "make figure3"
    assert po.make_target(100, "quick") == "make figure14 FIG14_SIZES=25,100 FIDELITY=quick"


def test_growth_fit_finds_a_known_exponential_rate():
    t = np.arange(0.0, 20.0, 0.1)
    rate = 0.156  # of the order of the section 3.3 eigenvalue at 100 1/s (figure 12)
    y = 1e-4 * np.exp(rate * t)
    fit = po.fit_growth(t, y)
    assert fit is not None and math.isclose(fit.rate, rate, rel_tol=1e-9)
    assert po.fit_growth(t[:3], y[:3]) is None  # fewer points than the rules' floor

    class Track:
        t = np.array([0.0, 1.0, 2.0, 3.0])
        delta_y = np.array([0.0, 1e-3, 0.0, 2e-3])

    tt, yy = po.growth_series(Track())
    assert tt.tolist() == [1.0, 3.0] and yy.tolist() == [1e-3, 2e-3]


def test_finite_or_none_and_write_csv(tmp_path):
    assert [po.finite_or_none(x) for x in (None, math.nan, math.inf, 2, np.float32(0.5))] == \
        [None, None, None, 2.0, 0.5]
    path = tmp_path / "sub" / "a.csv"
    po.write_csv(path, ["rate", "value", "note"], [(12.0, 1 / 3, "x"), (15, None, np.float64(2.5))])
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    assert rows == [["rate", "value", "note"], ["12", "0.3333333333", "x"], ["15", "", "2.5"]]


def test_run_main_maps_a_missing_start_to_2_and_an_interrupted_run_to_1(capsys):
    from sdrepro import runs

    def missing():
        raise po.MissingStart(Path("/tmp/start"), "make figure3")

    def interrupted():
        raise runs.RunFailed(Path("/tmp/x"), 1, "/tmp/x: interrupted")

    assert po.run_main(lambda: 0) == 0
    assert po.run_main(missing) == 2 and "run `make figure3` first" in capsys.readouterr().err
    assert po.run_main(interrupted) == 1 and "rerun the same command to resume" in \
        capsys.readouterr().err


def _serial_run_tasks(calls):
    """A stand-in for sdrepro.ensemble.run_tasks that runs the tasks here, in order, and
    records them (in-process, so the shortened run lengths below reach the tasks)."""
    def run_tasks(fn, items, *, cluster=None, desc="", **kw):
        calls.append((fn.__name__, list(items), cluster, desc))
        return [fn(item) for item in items]
    return run_tasks


def test_independent_rates_run_first_as_tasks_and_the_serial_pass_reuses_them(tmp_path, monkeypatch):
    """Issue 14 item 3: with a cluster, figure 6's rates go out as one task each (from the
    start made first), and the protocol's own pass then reuses every run: the same runs,
    in the same folders, as the serial path's."""
    import sdrepro.ensemble as ens

    monkeypatch.setitem(po.ORDERED_DURATION, "quick", 0.2)
    monkeypatch.setitem(po.DURATIONS, "quick", {12.0: 0.2, 15.0: 0.2, 20.0: 0.2, 100.0: 0.2})
    calls = []
    monkeypatch.setattr(ens, "run_tasks", _serial_run_tasks(calls))
    cfg = po.OnsetConfig("quick", runs=tmp_path / "par")
    spec = ens.ClusterSpec(workers=2)
    par = po.run_onset(cfg, (12.0, 20.0), cluster=spec)
    [(name, items, cluster, _)] = calls
    assert name == "_rate_task" and cluster is spec and [g for _, g in items] == [12.0, 20.0]
    assert all(r.reused for r in par.runs.values())           # made by the tasks, reused here
    ser = po.run_onset(po.OnsetConfig("quick", runs=tmp_path / "ser"), (12.0, 20.0))
    assert len(calls) == 1 and not any(r.reused for r in ser.runs.values())
    for g in (12.0, 20.0):
        assert par.runs[g].name == ser.runs[g].name
        assert np.array_equal(par.runs[g].traj.eta, ser.runs[g].traj.eta)   # bitwise
    # figure 7's first-onset pass never sends its later rates out
    po.run_onset(cfg, (12.0, 20.0), first_onset=True, cluster=spec)
    assert len(calls) == 1
    # no cluster: nothing is sent
    from sdrepro.protocols.histories import run_independent

    assert run_independent(po._rate_task, [(cfg, 12.0)], None, "x") == []


def test_sizes_run_first_as_tasks(tmp_path, monkeypatch):
    """Figure 15's sizes: one task per N, each with its own start, then reused."""
    import sdrepro.ensemble as ens

    monkeypatch.setitem(po.ORDERED_DURATION, "quick", 0.2)
    monkeypatch.setitem(po.DURATIONS, "quick", {**po.DURATIONS["quick"], po.SIZE_RATE: 0.2})
    calls = []
    monkeypatch.setattr(ens, "run_tasks", _serial_run_tasks(calls))
    cfg = po.OnsetConfig("quick", runs=tmp_path)
    out = po.run_sizes(cfg, [25, 36], cluster=ens.ClusterSpec(workers=2))
    [(name, items, _, _)] = calls
    assert name == "_size_task" and [(n, r) for _, n, r in items] == \
        [(25, po.SIZE_START_RATE[25]), (36, po.SIZE_START_RATE[36])]
    assert set(out) == {25, 36}


def test_an_ensemble_with_a_missing_start_stops_before_any_history(tmp_path):
    """--histories K at standard fidelity without figure 3's ordered run: MissingStart
    (exit 2) before a cluster is started, naming the make target."""
    args = po.parser("x", "figure6").parse_args(["--results", str(tmp_path), "--histories", "2"])
    with pytest.raises(po.MissingStart, match="make figure3"):
        po.dispatch_histories(args, [], "figure6.py")
    cfg = po.OnsetConfig("standard", results=tmp_path)
    with pytest.raises(po.MissingStart, match="figure14"):
        po.check_starts(cfg, {36: 10.0})
    po.check_starts(po.OnsetConfig("quick", results=tmp_path), {25: 10.0})     # quick: lattice
    po.check_starts(po.OnsetConfig("standard", results=tmp_path, lattice_fallback=True), {25: 10.0})


def test_workers_without_histories_only_where_a_protocol_has_independent_runs():
    """--workers with --histories 1: figure 6 (its rates) accepts it and gets a cluster;
    figure 7 (one rate after another) refuses it; inside a history there is none."""
    from sdrepro.protocols import histories as hs

    six = po.parser("x", "figure6", internal_runs="the four rates")
    args = six.parse_args(["--workers", "2"])
    hs.check_history_options(args)
    assert hs.internal_cluster(args).workers == 2
    assert hs.internal_cluster(six.parse_args([])) is None
    assert hs.internal_cluster(six.parse_args(["--workers", "2", "--history", "1"])) is None
    assert hs.internal_cluster(six.parse_args(["--workers", "2", "--histories", "3"])) is None
    seven = po.parser("x", "figure7").parse_args(["--workers", "2"])
    with pytest.raises(ValueError, match="give --histories K >= 2"):
        hs.check_history_options(seven)
    assert hs.internal_cluster(seven) is None


@pytest.mark.parametrize("fidelity", ["standard", "paper"])
def test_the_d4_rerun_changes_only_the_step_and_the_repulsion(tmp_path, monkeypatch, fidelity):
    """D4 (section 3.2) compares a supercritical run with its dt = 1e-3 rerun without the
    overlap repulsion: the rerun must keep the far field of the run it is compared with
    (the standard level rebuilds it every 0.01 strain in disordered runs, every 0.1 in
    ordered ones, so a rerun built as an ordered run compared T_inv as well)."""
    from types import SimpleNamespace

    from sdrepro.engine import lattice_positions

    path = tmp_path / "start.npz"  # any valid 25-particle start: the lattice at phi_a = 0.74
    np.savez(path, positions=lattice_positions(25, 5 * math.sqrt(math.pi / 0.74)))
    start = SimpleNamespace(name="start", path=path, traj=SimpleNamespace(n_particles=25))
    seen = {}

    def fake_ensure(runs, name, scene, quiet=True):
        seen[name] = scene
        return SimpleNamespace(name=name)

    monkeypatch.setattr(po, "ensure", fake_ensure)
    cfg = po.OnsetConfig(fidelity, runs=tmp_path)
    po.supercritical(cfg, 30.0, start, duration=10.0)
    po.d4_check(cfg, 30.0, start)
    ref, d4 = (seen[k] for k in sorted(seen, key=lambda k: "_d4_" in k))
    assert d4["effects"]["far_field"] == ref["effects"]["far_field"]
    assert d4["integrator"] == {"name": "ab4", "dt": 1e-3}
    assert "overlap_repulsion" in ref["effects"] and "overlap_repulsion" not in d4["effects"]
    differ = {k for k in ref["effects"] if ref["effects"][k] != d4["effects"].get(k)}
    assert differ == {"overlap_repulsion"}
