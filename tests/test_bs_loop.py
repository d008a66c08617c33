"""The compiled adaptive (Bogacki–Shampine 3(2)) step loop (``engine._bs_loop_nb``).

``Simulation.run`` taking its adaptive steps in the loop gives bitwise the run whose every
step is the composed path (``Simulation.step`` -> ``integrate.BogackiShampine.step`` calling
``_evaluate``, scipy's LAPACK, the gap controls of ``Simulation._controls``): positions,
strain, step count, history, dt and dt_next, n_evals, n_rejected, n_forced, every cache
counter, the samples and the checkpoints. Scenes: the standard disordered N = 25 run at
20 1/s (random start, electrostatics + overlap repulsion, T_inv = 0.01, sampled every 0.1,
checkpointed every 0.05) over 0.3 strain, where rejected tries, gap-limited steps, y-boundary
crossings and far-field anchor refreshes inside the loop's calls occur (counted here); the
same with dt_min raised so that steps are forced; an ordered lattice run; a resume from a
checkpoint. A step the loop cannot finish (a non-SPD R_VV, more than max_tries rejections)
is left to the composed path, which raises its usual error.

Not skipped with NUMBA_DISABLE_JIT=1 (the loop is then plain Python and must still be bitwise:
that is how CPython's math.hypot, which is not libm's hypot, was caught): the file took 7 min
there (the three disordered 0.3-strain tests 100-140 s each, the lattice 31 s; busy 2-core
machine), 5-12 s with the JIT.
"""
import math
from dataclasses import replace

import numpy as np
import pytest

from conftest import SampleRecord, assert_same_run, run_fingerprint
from sdrepro import engine, integrate
from sdrepro.engine import SDState, Simulation
from sdrepro.hydro.system import ResistanceError
from sdrepro.runs import paper_scene
from sdrepro.scene import Scene


def _disordered(duration=0.3, **integ):
    d = paper_scene(20.0, "standard", n=25, init="random", seed=5, disordered=True, duration=duration)
    d["checkpoint_every"] = 0.05
    d["integrator"].update(integ)
    return Scene.from_dict(d)


def _near_the_boundary(sc):
    """The random start moved up so that its lowest sphere is 1e-3 a above y = 0 (it crosses
    the y boundary within the run: the FSAL history is re-imaged)."""
    st = engine.initial_state(sc)
    x = st.positions.copy()
    x[:, 1] -= x[:, 1].min() - 1e-3
    return replace(st, positions=sc.box.wrap(x, 0.0), far_positions=None, far_strain=None)


def _ordered(duration=0.5):
    d = paper_scene(5.0, "standard", n=25, init="lattice", disordered=False, duration=duration)
    d["checkpoint_every"] = 0.25
    return Scene.from_dict(d)


def _spy_controls(sim, log):
    """Record, per composed step, whether gap_dt bound the trial step, and per try the gap ratio."""
    real = sim._controls
    integ = sim.scene.integrator

    def controls(state, x0):
        c = real(state, x0)
        gdt, grat = c["gap_dt"], c["gap_ratio"]
        dt = state.dt_next if math.isfinite(state.dt_next) else integ.dt
        bound = min(max(dt, integ.dt_min), integ.dt_max)

        def gap_dt(x, v):
            val = gdt(x, v)
            log["gap_limited"] += int(max(val, integ.dt_min) < bound)
            return val

        def gap_ratio(xa, xb, h):
            val = grat(xa, xb, h)
            log["gap_rejected"] += int(val > 1.0)
            return val

        c.update(gap_dt=gap_dt, gap_ratio=gap_ratio)
        return c

    sim._controls = controls


def _run(mode, sc, state=None, calls=None, log=None, until=None):
    sim = Simulation(sc, state)
    assert sim._fast_bs and not sim._fast_ab4
    if mode == "composed":
        sim._fast_bs = False  # every step by Simulation.step -> BogackiShampine.step -> _evaluate
        if log is not None:
            _spy_controls(sim, log)
        real_step = sim.step

        def step(*args, **kw):  # y-boundary crossings, seen step by step
            prev = sim.state.positions
            new = real_step(*args, **kw)
            if log is not None and np.any(np.abs(new.positions[:, 1] - prev[:, 1]) > 0.5 * sc.box.hy):
                log["crossings"].append(new.step)
            return new

        sim.step = step
    else:
        sim.loop_max_steps = 17  # calls that end on the step budget too (LOOP_DONE)
        if calls is not None:
            real = sim._bs_steps

            def spy(state, max_steps, stops):
                new, status = real(state, max_steps, stops)
                calls.append((state.step, 0 if new is None else new.step - state.step, status, max_steps))
                return new, status

            sim._bs_steps = spy
    rec, cks = SampleRecord(), []
    sim.run(until, observers=[rec], checkpoint_cb=lambda s: cks.append(s.to_arrays()))
    return sim, rec, cks


def _assert_runs_same(a, b):
    (sa, ra, ca), (sb, rb, cb) = a, b
    assert_same_run(run_fingerprint(sa), run_fingerprint(sb))
    assert len(ra.rows) == len(rb.rows) > 0
    for x, y in zip(ra.rows, rb.rows):
        assert x[:2] == y[:2] and np.array_equal(x[2], y[2]) and np.array_equal(x[3], y[3])
        assert x[4] == y[4] or (np.isnan(x[4]) and np.isnan(y[4]))
    assert len(ca) == len(cb) > 0
    for x, y in zip(ca, cb):
        assert x.keys() == y.keys()
        for k in x:
            assert np.array_equal(x[k], y[k], equal_nan=True), k


def test_disordered_loop_run_is_bitwise_the_composed_run():
    sc = _disordered()
    st0 = _near_the_boundary(sc)
    calls, log = [], dict(gap_limited=0, gap_rejected=0, crossings=[])
    loop = _run("loop", sc, st0, calls=calls)
    composed = _run("composed", sc, st0, log=log)
    _assert_runs_same(loop, composed)
    st = loop[0].state
    # what the run went through (counted on the composed run): rejected tries, gap-limited
    # steps, rejections by the gap ratio, y-boundary crossings
    assert st.strain == 0.3 and st.n_rejected >= 5, st.n_rejected
    assert log["gap_limited"] >= 5 and log["gap_rejected"] >= 5, log
    assert any(c > 1 for c in log["crossings"]), log  # a crossing on a step the loop took
    # three evaluations a try, the first step's k1 from the sample at strain 0 (FSAL after it)
    assert st.n_evals == 3 * (st.step + st.n_rejected)
    # the loop took every step but the first (no FSAL history yet)
    assert sum(k for _, k, _, _ in calls) == st.step - 1
    status = {s for _, k, s, _ in calls if k}
    assert {engine.LOOP_DONE, engine.LOOP_TARGET, engine.LOOP_ANCHOR} <= status
    assert any(s == engine.LOOP_ANCHOR and 1 < k < m for _, k, s, m in calls)  # refresh mid-call
    # the far field rebuilt every T_inv = 0.01 (anchors at 0, 0.01, ..., 0.29 up to the grid)
    assert 25 <= loop[0].cache.n_far_builds <= 31
    assert [float(c["strain"]) for c in loop[2]] == [0.05, 0.1, 0.15, 0.2, 0.25, 0.3]
    assert [r[0] for r in loop[1].rows] == [0.0, 0.1, 0.2, 0.3]


def test_forced_steps_at_dt_min_are_bitwise_too():
    """dt_min = 6e-4 (above the steps the controls ask for near contacts): forced steps."""
    sc = _disordered(dt_min=6e-4, dt=6e-4)
    loop, composed = _run("loop", sc), _run("composed", sc)
    _assert_runs_same(loop, composed)
    assert loop[0].state.n_forced >= 1 and loop[0].state.n_rejected >= 1


def test_ordered_lattice_loop_run_is_bitwise_the_composed_run():
    sc = _ordered()
    calls = []
    loop = _run("loop", sc, calls=calls)
    _assert_runs_same(loop, _run("composed", sc))
    assert sum(k for _, k, _, _ in calls) == loop[0].state.step - 1 >= 20


def test_loop_run_resumed_from_a_checkpoint_is_bitwise():
    sc = _disordered()
    full = _run("loop", sc)
    mid = SDState.from_arrays(full[2][2])  # strain 0.15
    assert mid.strain == 0.15
    resumed = _run("loop", sc, state=mid)
    a, b = run_fingerprint(full[0]), run_fingerprint(resumed[0])
    a.pop("counters"), b.pop("counters")  # the cache counts the resumed part only
    assert_same_run(a, b)
    assert [r[0] for r in resumed[1].rows] == [0.2, 0.3]


def test_a_failing_solve_leaves_the_step_to_the_composed_path_which_raises(monkeypatch):
    """A far field that makes R_VV indefinite from the second anchor (T_inv = 0.002 here) on:
    the loop takes the steps before it, then no step (LOOP_NOT_SPD), and the composed path
    raises its diagnosis, at the state the composed run reaches too."""
    d = paper_scene(20.0, "standard", n=25, init="random", seed=5, disordered=True, duration=0.05)
    d["effects"]["far_field"]["t_inv"] = 0.002
    sc = Scene.from_dict(d)
    real = engine.far_field_resistance
    monkeypatch.setattr(engine, "far_field_resistance",
                        lambda scene, positions, strain: -real(scene, positions, strain) if strain > 0
                        else real(scene, positions, strain))
    sims, calls = [], []
    for fast in (True, False):
        sim = Simulation(sc)
        sim._fast_bs = fast
        if fast:
            real_steps = sim._bs_steps

            def spy(state, max_steps, stops, real_steps=real_steps):
                new, status = real_steps(state, max_steps, stops)
                calls.append((0 if new is None else new.step - state.step, status))
                return new, status

            sim._bs_steps = spy
        with pytest.raises(ResistanceError, match="not SPD"):
            sim.run()
        sims.append(sim)
    assert calls[-1] == (0, engine.LOOP_NOT_SPD) and sum(k for k, _ in calls) == sims[0].state.step - 1 >= 1
    assert sims[0].state.strain >= 0.002 * (1 - 1e-9)
    assert_same_run(run_fingerprint(sims[0]), run_fingerprint(sims[1]))


def test_too_many_rejections_leave_the_step_to_the_composed_path_which_raises(monkeypatch):
    """atol = 1e-30 rejects every try until the step is below the positions' rounding (then
    x3 == x2: accepted), a few tries, hence MAX_TRIES = 1 here: the loop stops (LOOP_TRIES)
    before the step, the composed path raises its RuntimeError; the state is the last
    completed step."""
    monkeypatch.setattr(integrate, "MAX_TRIES", 1)
    sc = _disordered()
    sim = Simulation(sc)
    sim.run(0.002)
    assert sim.state.history.derivs
    tight = _disordered(atol=1e-30)
    sim2 = Simulation(tight, sim.state)
    calls = []
    real = sim2._bs_steps

    def spy(state, max_steps, stops):
        new, status = real(state, max_steps, stops)
        calls.append((new, status))
        return new, status

    sim2._bs_steps = spy
    with pytest.raises(RuntimeError, match=f"rejected {integrate.MAX_TRIES + 1} times"):
        sim2.run(0.01)
    assert calls == [(None, engine.LOOP_TRIES)]
    assert sim2.state.step == sim.state.step and np.array_equal(sim2.state.positions, sim.state.positions)


def test_eligibility_follows_the_integrator_and_the_solver():
    sc = _disordered()
    assert Simulation(sc)._fast_bs
    assert not Simulation(sc, solver="pcg")._fast_bs
    assert not Simulation(sc, integrator="rosenbrock")._fast_bs
    sim = Simulation(sc, integrator="ab4")
    assert sim._fast_ab4 and not sim._fast_bs
