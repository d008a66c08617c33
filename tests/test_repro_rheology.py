"""The sequential and system-size protocols (``sdrepro.protocols``) and the figure
3/4/5/14 scripts: plumbing and quick physics (the run store: ``test_runs.py``).

Three kinds of test:

* protocol logic (chained rates, resume, extension) with the deterministic stand-in
  engine of ``conftest.py`` (the ``stub`` fixture; fast; also runs with
  NUMBA_DISABLE_JIT=1);
* the scripts (loaded from their files, never imported from each other): outputs,
  exit codes, and one results root from any working directory;
* quick physics with the real engine (marked ``reproduction``): ordered eta at
  5 and 10 s^-1 from a lattice start in claim V3's band, hard spheres far more
  viscous than sliding layers, g(y) layered at 10 s^-1, and the sequential
  protocol on three rates with an interruption and a resume.

Reference numbers are the paper's (Dratler, Schowalter & Hoffman 1997,
J. Fluid Mech. 353), copied here with their place in the paper.
"""
from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from conftest import interrupt_after_checkpoints
from sdrepro import paths
from sdrepro import runs as rs
from sdrepro.evaluate import evaluate_viscosity
from sdrepro.protocols import sequential as sq

ROOT = Path(__file__).resolve().parents[1]
JIT_OFF = os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0")

# Section 3.1: "eta oscillates about a mean value of approximately 4 when the
# microstructure consists of layers" -> claim V3, band [3.0, 5.5] of
# reference_data/claims.toml (copied, not read).
V3_BAND = (3.0, 5.5)
# Section 3.1 / figure 4(a): at 10 s^-1 "Between these peaks, g(y) = 0" ->
# claim G1, between-layer fraction band [0, 0.01].
G1_BAND = (0.0, 0.01)
# Figure 3: eta ~ 20 for gdot >= 20 and at gdot* = inf vs ~4 on the ordered
# plateau, i.e. about five-fold.


INF = math.inf


def load_script(name: str):
    """A reproduction script as a module, from its file (for its ``main``; no sys.path)."""
    path = ROOT / "reproductions" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"repro_{name}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def run_protocol(folder, fidelity, rates, *, hard_spheres=True, durations=(None, None),
                 progress=False, log=lambda s: None, jobs=1):
    """:func:`sq.run_sequential` on a spec built from these arguments; rate -> run."""
    spec = sq.SequentialSpec(fidelity, tuple(rates), hard_spheres=hard_spheres,
                             duration_ordered=durations[0], duration_disordered=durations[1])
    return sq.run_sequential(spec, folder, progress=progress, log=log, jobs=jobs).runs


def tiny(rate, **kw):
    kw.setdefault("duration", 1.0)
    return rs.paper_scene(rate, "quick", n=25, **kw)


def test_protocol_chains_rates_and_resumes(tmp_path, stub):
    res = run_protocol(tmp_path, "quick", (1.0, 2.0, 5.0), hard_spheres=False,
                            durations=(1.0, 1.0), progress=False, log=lambda s: None)
    assert [r.action for r in res.values()] == ["started"] * 3
    assert res[1.0].scene.particles.init == "random"
    for a, b in ((1.0, 2.0), (2.0, 5.0)):
        assert Path(res[b].scene.particles.path) == res[a].run_dir.resolve()
        np.testing.assert_array_equal(res[b].trajectory.positions[0], res[a].final_positions)
    # an interrupted script: the last run lost its summary
    (res[5.0].run_dir / "summary.json").unlink()
    calls = stub.calls
    again = run_protocol(tmp_path, "quick", (1.0, 2.0, 5.0), hard_spheres=False,
                              durations=(1.0, 1.0), progress=False, log=lambda s: None)
    assert [r.action for r in again.values()] == ["reused", "reused", "resumed"]
    assert stub.calls == calls  # the resumed run was already at its end: nothing recomputed


def test_protocol_runs_hard_spheres_in_a_second_process(tmp_path):
    """jobs=2: the gdot* = inf run goes to a second process beside the sequence; its scene
    is the sequential loop's (a jobs=1 rerun reuses it)."""
    lines = []
    res = run_protocol(tmp_path, "quick", (5.0,), hard_spheres=True, durations=(0.3, 0.3),
                            progress=False, log=lines.append, jobs=2)
    assert sorted(res) == [5.0, INF]
    assert res[INF].action == "started" and res[INF].scene.particles.init == "random"
    assert res[INF].scene.particles.seed == sq.SEED_HARD_SPHERE
    assert any("second process" in line for line in lines)
    again = run_protocol(tmp_path, "quick", (5.0,), hard_spheres=True, durations=(0.3, 0.3),
                              progress=False, log=lines.append, jobs=1)
    assert [again[g].action for g in (5.0, INF)] == ["reused", "reused"]


# ---------------------------------------------------------------------------
# figure 3 verdict logic on synthetic numbers
# ---------------------------------------------------------------------------


def _rows(eta: dict, disordered=lambda g: g > 10):
    return {g: {"eta_mean": v, "eta_err": 0.1, "disordered": bool(disordered(g)),
                "ordered": not disordered(g)} for g, v in eta.items()}


def test_figure3_verdicts_pass_on_the_papers_numbers_and_miss_otherwise():
    # the paper's statements (section 3.1): ~10 at 0.1, ~4 from 1 to 10, ~20 from 20 to 200,
    # hard spheres agreeing with 20..200
    paper = {0.1: 10.0, 0.5: 6.0, 1.0: 4.0, 5.0: 4.0, 10.0: 4.0, 12.0: 10.0, 15.0: 15.0,
             20.0: 20.0, 100.0: 20.0, math.inf: 20.0}
    t, missing = evaluate_viscosity(_rows(paper))
    got = {v.claim_id: v.verdict for v in t}
    assert missing == []
    assert set(got) == {"V1_eta_0p1", "V2_eta_1", "V3_eta_plateau", "V4_critical_shear_rate_N25",
                        "V5_thickening_ratio", "V6_eta_high", "V7_eta_hard_sphere",
                        "V8_shear_thinning"}
    assert all(v == "pass" for v in got.values()), got
    bad = {**paper, 0.5: 12.0, 20.0: 5.0}  # thinning broken, no thickening
    got = {v.claim_id: v.verdict for v in evaluate_viscosity(_rows(bad, lambda g: g > 50))[0]}
    assert got["V8_shear_thinning"] != "pass" and got["V5_thickening_ratio"] != "pass"
    assert got["V4_critical_shear_rate_N25"] != "pass" and got["V6_eta_high"] != "pass"
    few, missing = evaluate_viscosity(_rows({5.0: 4.0, 10.0: 4.0}))
    assert "V1_eta_0p1" in missing
    # a claim whose rates were not run is "not run", neither a pass nor a miss
    got = {v.claim_id: v.verdict for v in few}
    assert got["V1_eta_0p1"] == got["V5_thickening_ratio"] == "not run"
    assert got["V3_eta_plateau"] == "pass" and len(got) == 8


# ---------------------------------------------------------------------------
# quick physics with the real engine
# ---------------------------------------------------------------------------

needs_jit = pytest.mark.skipif(JIT_OFF, reason="real-engine runs take minutes without numba's "
                               "JIT; run them with the JIT on")
#: strain of the short lattice-start runs and the part left out as the start transient
ORDERED_T, ORDERED_TE = 8.0, 2.0


#: the lattice start of the ordered runs is perturbed in y (rms [a], seed): a perfect
#: lattice stays in its rows by symmetry (|dy| ~ 1e-14), so its layering cannot fail
ORDERED_PERTURBATION, ORDERED_SEED = 0.02, 5


def _perturbed_lattice_scene(g, base):
    from sdrepro.driver import build_initial_state

    scene = rs.paper_scene(g, "standard", init="lattice", duration=ORDERED_T,
                           equilibration=ORDERED_TE)
    x = np.array(build_initial_state(Scene.from_dict(scene)).positions, dtype=float)
    x[:, 1] += ORDERED_PERTURBATION * np.random.default_rng(ORDERED_SEED).standard_normal(len(x))
    start = base / f"start_{rs.rate_label(g)}.npz"
    np.savez(start, positions=x)
    scene["particles"] = {**scene["particles"], "init": "file", "path": str(start)}
    return scene


@pytest.fixture(scope="module")
def ordered_runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("ordered")
    return {g: rs.ensure_run(_perturbed_lattice_scene(g, base), base / rs.rate_label(g),
                             progress=False) for g in (5.0, 10.0)}


@needs_jit
@pytest.mark.reproduction
@pytest.mark.parametrize("rate", [5.0, 10.0])
def test_ordered_eta_from_a_lattice_start_is_in_the_plateau_band(ordered_runs, rate):
    r = ordered_runs[rate]
    assert r.summary["eta_samples"] > 10
    assert V3_BAND[0] <= r.summary["eta_mean"] <= V3_BAND[1], r.summary
    assert r.summary["overlaps"] == 0


@needs_jit
@pytest.mark.reproduction
def test_g_of_y_is_layered_at_10(ordered_runs):
    from sdrepro.analysis import microstructure as micro

    r = ordered_runs[10.0]
    tr = r.trajectory
    idx = tr.index_range(ORDERED_TE, None)
    r0 = r.scene.cell_size / 5  # R0 = (pi / phi_a)^(1/2), 5 layers for N = 25
    # the start is off its rows (a perfect lattice gives 0 here): the layering below is kept,
    # not given by symmetry
    assert micro.layer_fraction(tr, r0, [0], half_width=0.01) > 0.1
    frac = micro.layer_fraction(tr, r0, idx)
    assert G1_BAND[0] <= frac <= G1_BAND[1]
    assert float(np.min(micro.layer_order_parameter(tr, 5)[idx])) > 0.9
    g = micro.g_of_y(tr, idx, bin_width=0.1)
    peak = g.g[np.argmin(np.abs(g.centers - r0))]
    assert peak > 5.0  # a sharp layer peak at y = R0 (uniform positions give g = 1)


@needs_jit
@pytest.mark.reproduction
def test_hard_spheres_are_far_more_viscous_than_sliding_layers(ordered_runs, tmp_path):
    hs = rs.ensure_run(rs.paper_scene(math.inf, "standard", init="random", seed=1998,
                                      duration=2.0, equilibration=0.5),
                       tmp_path / "hs", progress=False)
    assert hs.summary["overlaps"] == 0
    assert hs.summary["eta_mean"] > 2.5 * ordered_runs[10.0].summary["eta_mean"]


@needs_jit
@pytest.mark.reproduction
def test_sequential_protocol_on_three_rates_resumes_and_reuses(tmp_path, monkeypatch):
    fid = dataclasses.replace(rs.FIDELITY["quick"], checkpoint_every=0.5, sample_every=0.1)
    rates = (0.1, 0.2, 0.5)
    kw = dict(hard_spheres=False, durations=(1.0, 1.0), progress=False, log=lambda s: None)
    with interrupt_after_checkpoints(2, only="gdot_0p2"), pytest.raises(rs.RunFailed):
        run_protocol(tmp_path, fid, rates, **kw)
    assert (tmp_path / "runs" / "gdot_0p1" / "summary.json").is_file()
    assert not (tmp_path / "runs" / "gdot_0p2" / "summary.json").exists()
    res = run_protocol(tmp_path, fid, rates, **kw)
    assert [r.action for r in res.values()] == ["reused", "resumed", "started"]
    assert res[0.2].metadata["resumes"] == 1
    for r in res.values():
        assert r.summary["complete"] and r.summary["overlaps"] == 0
        t, eta = r.eta
        assert t[-1] == pytest.approx(1.0) and np.all(np.isfinite(eta))
    np.testing.assert_array_equal(res[0.5].trajectory.positions[0], res[0.2].final_positions)
    rows = {g: sq.analyse_run(r) for g, r in res.items()}
    assert all(np.isfinite(rows[g]["eta_mean"]) for g in rates)
    again = run_protocol(tmp_path, fid, rates, **kw)
    assert [r.action for r in again.values()] == ["reused"] * 3
    assert json.loads((res[0.1].run_dir / "runstore.json").read_text())["complete"]


def short_quick(monkeypatch):
    """The quick level with 2 / 1 strain runs (script plumbing only)."""
    monkeypatch.setitem(rs.FIDELITY, "quick", dataclasses.replace(
        rs.FIDELITY["quick"], duration_ordered=2.0, duration_disordered=1.0, checkpoint_every=1.0))


def exit_code_of(verdicts_json: Path) -> int:
    """What a script must exit with (``VerdictTable.exit_code``): 1 iff any claim misses."""
    v = json.loads(verdicts_json.read_text())["verdicts"]
    return int(any(x["verdict"] == "miss" for x in v.values()))


def test_figure_scripts_write_their_outputs_and_share_runs(tmp_path, stub, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    short_quick(monkeypatch)
    fig3, fig4, fig5 = load_script("figure3"), load_script("figure4"), load_script("figure5")
    f3 = tmp_path / "f3"
    # the stand-in's eta ~ 4 at every rate misses V1 (near 10 at 0.1 1/s): exit status 1
    assert fig3.main(["--fidelity", "quick", "--out", str(f3), "--quiet"]) == 1
    assert exit_code_of(f3 / "verdicts.json") == 1
    v3 = json.loads((f3 / "verdicts.json").read_text())
    assert v3["verdicts"]["V1_eta_0p1"]["verdict"] == "miss"
    assert {k[:2] for k in v3["verdicts"]} == {f"V{i}" for i in range(1, 9)}
    assert v3["meta"]["fidelity"] == "quick" and "wall_s_runs" in v3["meta"]
    assert (f3 / "figure3.png").stat().st_size > 0
    with open(f3 / "figure3.csv") as fh:
        assert len(fh.read().splitlines()) == 1 + len(sq.QUICK_RATES) + 1
    calls = stub.calls
    rc4 = fig4.main(["--fidelity", "quick", "--runs-from", str(f3), "--out",
                     str(tmp_path / "f4"), "--quiet"])
    rc5 = fig5.main(["--fidelity", "quick", "--runs-from", str(f3), "--out",
                     str(tmp_path / "f5"), "--quiet"])
    assert rc4 == exit_code_of(tmp_path / "f4" / "verdicts.json")
    assert rc5 == exit_code_of(tmp_path / "f5" / "verdicts.json")
    assert stub.calls == calls  # figures 4 and 5 reused figure 3's runs
    v4 = json.loads((tmp_path / "f4" / "verdicts.json").read_text())["verdicts"]
    v5 = json.loads((tmp_path / "f5" / "verdicts.json").read_text())["verdicts"]
    assert set(v4) == {"G1_layers_at_10", "G2_disordered_at_15", "G3_intermittent_at_12"}
    assert set(v5) == {"G4_clusters"}
    assert (tmp_path / "f4" / "figure4.png").is_file()
    assert (tmp_path / "f5" / "figure5.png").is_file()


def test_figure14_runs_the_history_test_and_judges_z1_to_z4(tmp_path, stub, monkeypatch):
    monkeypatch.chdir(tmp_path)
    short_quick(monkeypatch)
    fig14 = load_script("figure14")
    rc = fig14.main(["--fidelity", "quick", "--out", str(tmp_path / "f14"), "--sizes",
                     "36,100", "--quiet"])
    assert rc == exit_code_of(tmp_path / "f14" / "verdicts.json")
    v = json.loads((tmp_path / "f14" / "verdicts.json").read_text())
    assert set(v["verdicts"]) == {"Z1_eta_ordered_all_N", "Z2_eta_high_N36", "Z3_critical_N36",
                                  "Z4_metastability"}
    # without N = 25 and 81, Z1 (every N) is not shown: "not run" when N = 36 and 100 hold
    z1 = v["verdicts"]["Z1_eta_ordered_all_N"]
    assert z1["verdict"] == "not run" and "N = 25, 81" in z1["reason"]
    z4 = v["verdicts"]["Z4_metastability"]["value"]
    assert set(z4) == {"N=36,from=1", "N=36,from=5", "N=100,from=1", "N=100,from=5"}
    src = json.loads((tmp_path / "f14" / "runs" / "n100_from1_gdot_10" / "metadata.json")
                     .read_text())["scene"]["particles"]
    assert src["init"] == "run" and src["path"].endswith("n100_gdot_1")
    # overlap repulsion above 10 1/s for N = 36 too ([system_size.repulsion_from]: ours disorders
    # at 12 1/s, where the paper's N = 36 stayed ordered), none at 10 1/s
    s15 = json.loads((tmp_path / "f14" / "runs" / "n36_gdot_15" / "metadata.json").read_text())
    assert "overlap_repulsion" in s15["scene"]["effects"]
    s10 = json.loads((tmp_path / "f14" / "runs" / "n36_gdot_10" / "metadata.json").read_text())
    assert "overlap_repulsion" not in s10["scene"]["effects"]
    s20 = json.loads((tmp_path / "f14" / "runs" / "n36_gdot_20" / "metadata.json").read_text())
    assert "overlap_repulsion" in s20["scene"]["effects"]


def test_a_disordered_setup_that_stays_ordered_is_extended_and_then_reused(tmp_path, stub,
                                                                          monkeypatch):
    kw = dict(hard_spheres=False, durations=(3.0, 1.0), progress=False, log=lambda s: None)
    res = run_protocol(tmp_path, "quick", (12.0,), **kw)[12.0]
    # the stand-in never disorders: the 1-strain disordered run became a 3-strain one
    assert res.scene.overlap_repulsion is not None
    assert res.eta[0][-1] == pytest.approx(3.0) and res.metadata["resumes"] == 1
    calls = stub.calls
    again = run_protocol(tmp_path, "quick", (12.0,), **kw)[12.0]
    assert again.action == "reused" and stub.calls == calls
    # interrupted during an extension: the next call resumes it, not restarts it
    kw4 = dict(kw, durations=(4.0, 1.0))
    with interrupt_after_checkpoints(2), pytest.raises(rs.RunFailed):
        run_protocol(tmp_path, "quick", (12.0,), **kw4)
    assert not (res.run_dir / "summary.json").exists()
    done = run_protocol(tmp_path, "quick", (12.0,), **kw4)[12.0]
    assert done.action == "resumed" and done.eta[0][-1] == pytest.approx(4.0)
    assert done.metadata["resumes"] == 3


def test_figure4_continues_a_run_and_joins_the_trajectories(tmp_path, stub):
    """G3's longer 12 s^-1 record: a figure-3 run continued with the same scene to a
    given total length, joined to one trajectory with strictly increasing strain and
    no repeated sample; reused on a second call."""
    src = rs.ensure_run(tiny(12.0, duration=2.0), tmp_path / "src", progress=False)
    cont, joined = sq.continued(src, 5.0, tmp_path / "cont", progress=False)
    a = src.trajectory
    assert cont.scene.particles.init == "run" and cont.scene.duration == pytest.approx(3.0)
    a_d, c_d = src.scene.to_dict(), cont.scene.to_dict()
    assert {k: v for k, v in c_d.items() if k not in ("particles", "name", "duration")} == \
        {k: v for k, v in a_d.items() if k not in ("particles", "name", "duration")}
    assert np.all(np.diff(joined.t) > 0)
    assert joined.t[-1] - joined.t[0] == pytest.approx(5.0)
    assert joined.n_samples == a.n_samples + cont.trajectory.n_samples - 1
    assert np.array_equal(joined.positions[:a.n_samples], a.positions)
    calls = stub.calls
    again, _ = sq.continued(src, 5.0, tmp_path / "cont", progress=False)
    assert stub.calls == calls and again.action == "reused"


def test_a_script_run_from_another_directory_writes_under_the_same_results_root(
        tmp_path, stub, monkeypatch):
    """The results root is one rule (:func:`sdrepro.paths.results_root`), not the working
    directory: figure 3 run from two directories uses one run store (the second run reuses
    the first's runs) and writes nothing where it was started; ``--results`` moves it."""
    short_quick(monkeypatch)
    repo = tmp_path / "checkout"
    monkeypatch.setattr(paths, "checkout_root", lambda: repo)
    monkeypatch.delenv(paths.RESULTS_ENV, raising=False)
    fig3 = load_script("figure3")
    argv = ["--fidelity", "quick", "--rates", "5", "--no-hard-spheres", "--quiet", "--no-plot"]
    calls = []
    for where in ("a", "b/c"):
        cwd = tmp_path / where
        cwd.mkdir(parents=True)
        monkeypatch.chdir(cwd)
        fig3.main(argv)
        calls.append(stub.calls)
        assert list(cwd.iterdir()) == []  # nothing where it was started
        assert (repo / "results" / "figure3-quick" / "verdicts.json").is_file()
    assert calls[0] > 0 and calls[1] == calls[0]  # the second start reused the first's run
    assert rs.load_run(repo / "results" / "figure3-quick" / "runs" / "gdot_5").summary["complete"]
    other = tmp_path / "elsewhere"
    fig3.main(argv + ["--results", str(other)])
    assert (other / "figure3-quick" / "verdicts.json").is_file()
    assert stub.calls > calls[1]  # a new root: a new run store


def test_rules_table_is_complete_and_read_by_the_protocols():
    """Every rule has value, unit, meaning and source; the protocols and evaluators take
    their parameters from it (the disorder rule of the run store, the analysis rule)."""
    from sdrepro import evaluate
    from sdrepro.validation import Rule, load_rules

    rules = load_rules()
    assert {"sequential", "system_size", "evaluators"} <= set(rules)
    for table, entries in rules.items():
        for name, r in entries.items():
            assert isinstance(r, Rule) and r.meaning and r.source, (table, name)
    assert rs.ORDERED_RATE_LIMIT == rules["sequential"]["ordered_rate_limit"].value
    assert evaluate.MIN_GROWTH_DECADES == rules["evaluators"]["min_growth_decades"].value
    spec = sq.SequentialSpec("quick", (10.0, 12.0))
    assert [spec.is_disordered(g) for g in (10.0, 12.0, INF)] == [False, True, True]
    n36 = sq.SequentialSpec("quick", (10.0, 12.0), n=36,
                            disordered_from=rules["system_size"]["repulsion_from"].value)
    assert [n36.is_disordered(g) for g in (10.0, 12.0)] == [False, True]


def test_rules_loader_names_a_bad_entry(tmp_path):
    from sdrepro.validation import load_rules

    bad = tmp_path / "rules.toml"
    bad.write_text('[sequential.x]\nvalue = 1.0\nunit = ""\nmeaning = "m"\n')
    with pytest.raises(ValueError, match=r"\[sequential\.x\].*missing field\(s\) source"):
        load_rules(bad)
    bad.write_text('[sequential.x]\nvalue = 1.0\nunit = ""\nmeaning = "m"\nsource = "s"\n'
                   'extra = 2\n')
    with pytest.raises(ValueError, match="unknown field"):
        load_rules(bad)


def test_thin_scripts():
    """Figures 3, 4, 5, 14 and the parameter claims: under 150 lines, no sys.path, no
    script imported by another (issue 13 item 2)."""
    names = ("figure3", "figure4", "figure5", "figure14", "parameters")
    for name in names:
        text = (ROOT / "reproductions" / f"{name}.py").read_text()
        assert len(text.splitlines()) < 150, name
        assert "sys.path" not in text, name
        assert not any(line.startswith(("import figure", "from figure", "import _"))
                       for line in text.splitlines()), name


def test_parameter_claims_are_judged_by_their_script(tmp_path):
    params = load_script("parameters")
    assert params.main(["--out", str(tmp_path)]) == 0
    v = json.loads((tmp_path / "verdicts.json").read_text())["verdicts"]
    assert set(v) == {"tau", "gdot_star_per_gdot", "phi_a", "R0", "peclet_critical", "tau1",
                      "N3_protocol"}
    assert all(x["verdict"] == "pass" for x in v.values()), v
