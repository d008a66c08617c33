"""``sdrepro.runs``: fidelity levels, the paper's scenes, the run store (reuse / resume /
restart, upstream changes), the TOML round trip and the run-failure error.

The store tests run the deterministic stand-in engine of ``conftest.py`` (the ``stub``
fixture). Reference numbers are the paper's (Dratler, Schowalter & Hoffman 1997,
J. Fluid Mech. 353), copied here with their place in the paper, not read from the package.
"""
from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from conftest import interrupt_after_checkpoints
from sdrepro import runs as rs
from sdrepro.scene import Scene, SceneError

# Paper section 3, opening paragraph: "Simulations of ordered suspensions were
# performed using a time step of Delta t = 10^-3 ... a much smaller time step,
# Delta t = 7.8125 x 10^-6, was required for simulations of disordered
# suspensions. For all simulations, T_inv = 0.1." and "Simulations were
# typically run for 500 dimensionless time units (T_s = 500) when the
# suspension remained ordered, and for about 100-150 time units when the
# suspension was disordered."
PAPER_DT_ORDERED = 1e-3
PAPER_DT_DISORDERED = 7.8125e-6
PAPER_T_INV = 0.1
PAPER_TS_ORDERED = 500.0
PAPER_TS_DISORDERED_RANGE = (100.0, 150.0)


def tiny(rate, **kw):
    """The paper's N = 25 scene at ``rate`` [1/s], quick fidelity, 1 strain unit unless told."""
    kw.setdefault("duration", 1.0)
    return rs.paper_scene(rate, "quick", n=25, **kw)


# ---------------------------------------------------------------------------
# fidelity levels and the disordered rule
# ---------------------------------------------------------------------------


def test_paper_fidelity_is_the_papers_protocol():
    p = rs.FIDELITY["paper"]
    assert p.integrator_ordered == {"name": "ab4", "dt": PAPER_DT_ORDERED}
    assert p.integrator_disordered == {"name": "ab4", "dt": PAPER_DT_DISORDERED}
    assert p.t_inv == PAPER_T_INV
    assert p.duration_ordered == PAPER_TS_ORDERED
    lo, hi = PAPER_TS_DISORDERED_RANGE
    assert lo <= p.duration_disordered <= hi
    s = rs.FIDELITY["standard"]
    assert s.integrator_ordered["name"] == s.integrator_disordered["name"] == "adaptive"
    assert (s.t_inv, s.duration_ordered, s.duration_disordered) == \
        (p.t_inv, p.duration_ordered, p.duration_disordered)
    q = rs.FIDELITY["quick"]
    assert q.quick and q.duration_ordered < s.duration_ordered
    assert set(rs.FIDELITY) == {"paper", "standard", "quick"}


def test_disordered_rule_follows_section_3_1():
    # "For gdot > 10 s^-1 ... an additional repulsive force"; figure 3 caption: gdot >= 12
    assert [rs.is_disordered_rate(g) for g in rs.PAPER_RATES] == [g > 10.0 for g in rs.PAPER_RATES]
    assert rs.is_disordered_rate(12.0) and not rs.is_disordered_rate(10.0)
    assert rs.is_disordered_rate(math.inf)
    d10, d12 = rs.paper_scene(10.0, "paper"), rs.paper_scene(12.0, "paper")
    assert "overlap_repulsion" not in d10["effects"]
    assert d12["effects"]["overlap_repulsion"] == {"tau1": 1e6, "gdot1_star": 1.0}
    assert d10["integrator"]["dt"] == PAPER_DT_ORDERED and d10["duration"] == PAPER_TS_ORDERED
    assert d12["integrator"]["dt"] == PAPER_DT_DISORDERED
    hs = Scene.from_dict(rs.paper_scene(math.inf, "standard", init="random", seed=3))
    assert hs.flow.hard_spheres and hs.electrostatic is None and hs.overlap_repulsion is not None
    # the rule can be overridden (figure 14's N = 36 at 12 and 15 1/s)
    n36 = rs.paper_scene(15.0, "paper", n=36, disordered=False)
    assert "overlap_repulsion" not in n36["effects"]


def test_paper_scene_physics_and_bad_input():
    s = Scene.from_dict(rs.paper_scene(10.0, "standard"))
    # table 1 / section 2: tau = 47.656, gdot* = 0.6575 gdot, phi_a = 0.74, N = 25
    assert s.electrostatic.tau == 47.656
    assert s.flow.gdot_star == pytest.approx(0.6575 * 10.0)
    assert s.particles.phi_a == 0.74 and s.particles.n == 25
    assert s.far_field.t_inv == PAPER_T_INV and s.lubrication.form == "exact"
    with pytest.raises(ValueError, match="shear_rate"):
        rs.paper_scene(0.0)
    with pytest.raises(ValueError, match="fidelity"):
        rs.paper_scene(1.0, "fast")
    with pytest.raises(SceneError, match="particles.seed"):
        rs.paper_scene(1.0, init="random")


def test_rate_labels_are_distinct_and_safe():
    labels = [rs.rate_label(g) for g in rs.PAPER_RATES + (math.inf,)]
    assert len(set(labels)) == len(labels)
    assert rs.rate_label(0.1) == "gdot_0p1" and rs.rate_label(math.inf) == "gdot_inf"
    assert all(all(c.isalnum() or c == "_" for c in x) for x in labels)


@pytest.mark.parametrize("rate", [0.1, 12.0, math.inf])
def test_scene_toml_round_trip(rate):
    d = rs.paper_scene(rate, "paper", init="random", seed=5)
    text = rs.scene_to_toml(d)
    assert tomllib.loads(text) == d
    assert Scene.from_dict(tomllib.loads(text)).hash() == Scene.from_dict(d).hash()


# ---------------------------------------------------------------------------
# run store with the stand-in engine
# ---------------------------------------------------------------------------


def test_store_starts_then_reuses_then_restarts_on_change(tmp_path, stub):
    d = tiny(5.0)
    r = rs.ensure_run(d, tmp_path / "a", progress=False)
    assert r.action == "started" and r.summary["complete"]
    assert (tmp_path / "a" / "scene.toml").is_file()
    calls = stub.calls
    again = rs.ensure_run(d, tmp_path / "a", progress=False)
    assert again.action == "reused" and stub.calls == calls  # nothing computed
    np.testing.assert_array_equal(again.final_positions, r.final_positions)
    # another scene in the same directory is a fresh run
    other = tiny(5.0, duration=1.0)
    other["effects"]["lubrication"]["cutoff"] = 3.5
    assert rs.plan_run(other, tmp_path / "a") == "start"
    r2 = rs.ensure_run(other, tmp_path / "a", progress=False)
    assert r2.action == "started" and r2.scene.lubrication.cutoff == 3.5
    # a longer duration extends the run, a shorter one restarts it
    assert rs.plan_run(tiny(5.0, duration=2.0) | {"effects": other["effects"]},
                       tmp_path / "a") == "resume"
    assert rs.plan_run(tiny(5.0, duration=0.5) | {"effects": other["effects"]},
                       tmp_path / "a") == "start"


def test_store_extends_a_complete_run_to_the_same_result(tmp_path, stub):
    short = rs.ensure_run(tiny(5.0, duration=1.0), tmp_path / "x", progress=False)
    assert short.final_strain == pytest.approx(1.0)
    longer = rs.ensure_run(tiny(5.0, duration=2.0), tmp_path / "x", progress=False)
    assert longer.action == "resumed"
    straight = rs.ensure_run(tiny(5.0, duration=2.0), tmp_path / "y", progress=False)
    assert straight.action == "started"
    np.testing.assert_array_equal(longer.final_positions, straight.final_positions)
    np.testing.assert_array_equal(longer.timeseries["eta"], straight.timeseries["eta"])


def test_store_resumes_an_interrupted_run_and_rejects_a_changed_upstream(tmp_path, stub):
    up = rs.ensure_run(tiny(5.0), tmp_path / "up", progress=False)
    down = tiny(10.0, init="run", path="../up", duration=2.0)
    down["checkpoint_every"] = 0.5
    # interrupt the downstream run after its second checkpoint (Ctrl-C in the engine)
    with interrupt_after_checkpoints(3), pytest.raises(rs.RunFailed) as info:
        rs.ensure_run(down, tmp_path / "down", progress=False)
    assert info.value.exit_code == 1
    assert not (tmp_path / "down" / "summary.json").exists()
    assert rs.plan_run(down, tmp_path / "down") == "resume"
    res = rs.ensure_run(down, tmp_path / "down", progress=False)
    assert res.action == "resumed" and res.metadata["resumes"] == 1
    # the continuation started from the upstream run's final configuration
    first = res.trajectory.positions[0]
    np.testing.assert_array_equal(first, up.final_positions)
    # an uninterrupted copy gives the same samples bitwise
    (tmp_path / "b").mkdir()
    rs.ensure_run(tiny(5.0), tmp_path / "b" / "up", progress=False)
    straight = rs.ensure_run(down, tmp_path / "b" / "down", progress=False)
    assert straight.action == "started"
    np.testing.assert_array_equal(straight.timeseries["eta"], res.timeseries["eta"])
    np.testing.assert_array_equal(straight.final_positions, res.final_positions)
    # a changed upstream run invalidates the downstream one
    assert rs.plan_run(down, tmp_path / "down") == "reuse"
    rs.ensure_run(tiny(5.0, duration=2.0), tmp_path / "up", progress=False)
    assert rs.plan_run(down, tmp_path / "down") == "start"


def test_store_needs_a_complete_source(tmp_path, stub):
    with pytest.raises(SceneError, match="particles.path"):
        rs.ensure_run(tiny(10.0, init="run", path="../missing"), tmp_path / "d", progress=False)
    with pytest.raises(ValueError, match="run_dir"):
        rs.load_run(tmp_path / "nothing")



def test_run_failed_crosses_a_process_boundary():
    """RunFailed pickles with its fields (figure3 --jobs gets it back from the second process;
    unpicklable, the pool reported a BrokenProcessPool instead of the resume hint)."""
    import pickle

    exc = rs.RunFailed(Path("/tmp/run"), 1, "/tmp/run: sdrepro run exited with code 1")
    back = pickle.loads(pickle.dumps(exc))
    assert isinstance(back, rs.RunFailed)
    assert (back.run_dir, back.exit_code, str(back)) == (exc.run_dir, 1, str(exc))


def test_run_failed_says_resume_only_where_a_resume_helps():
    assert rs.RunFailed(Path("/r"), 1, "interrupted").advice == "rerun the same command to resume"
    assert "would replay" in rs.RunFailed(Path("/r"), 2, "jammed").advice


def test_fidelity_levels_by_name_and_their_scene_overrides():
    assert rs.get_fidelity("quick") is rs.FIDELITY["quick"]
    assert rs.get_fidelity(rs.FIDELITY["paper"]) is rs.FIDELITY["paper"]
    with pytest.raises(ValueError, match="^fidelity: unknown level 'fast'; choose one of paper"):
        rs.get_fidelity("fast")
    p = rs.FIDELITY["paper"]
    assert p.duration(True) == 150.0 and p.duration(False) == PAPER_TS_ORDERED
    assert p.overrides(True) == {"integrator.name": "ab4", "integrator.dt": PAPER_DT_DISORDERED,
                                 "effects.far_field.t_inv": PAPER_T_INV, "duration": 150.0,
                                 "checkpoint_every": 10.0, "sample_every": 0.1}
    # the standard level: the atlas's far field in disordered runs only; paper untouched
    std = rs.FIDELITY["standard"]
    assert std.far_field(False) == {"t_inv": PAPER_T_INV}
    assert std.far_field(True) == {"t_inv": 0.01, "tol": 1e-6} == rs.STANDARD_DISORDERED_FAR_FIELD
    assert rs.FIDELITY["quick"].far_field(True) == std.far_field(True)
    for rate, dis, ff in [(5.0, False, {"kind": "ewald", "t_inv": PAPER_T_INV}),
                          (20.0, True, {"kind": "ewald", "t_inv": 0.01, "tol": 1e-6})]:
        assert rs.paper_scene(rate, "standard")["effects"]["far_field"] == ff
        assert rs.paper_scene(rate, "paper")["effects"]["far_field"] == {"kind": "ewald", "t_inv": PAPER_T_INV}
        assert std.overrides(dis)["effects.far_field.t_inv"] == ff["t_inv"]


def test_completion_and_the_stored_duration_follow_the_store(tmp_path, stub):
    d = tmp_path / "r"
    assert not rs.is_complete(d) and rs.stored_duration(d) is None
    rs.ensure_run(tiny(5.0, duration=1.5), d, progress=False)
    assert rs.is_complete(d) and rs.stored_duration(d) == 1.5
    (d / "summary.json").unlink()  # an interrupted run keeps the duration it was asked for
    assert not rs.is_complete(d) and rs.stored_duration(d) == 1.5
