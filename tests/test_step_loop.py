"""The compiled multi-step AB4 loop (``engine._ab4_loop_nb``, issue 17 item 3) and its LAPACK.

* ``hydro.lapack_nb``: dpotrf / dpotrs called from numba are bitwise scipy's wrappers.
* ``Simulation.run`` taking its AB4 steps in the loop gives bitwise the run stepped one
  step at a time, both by the composed path (``integrator.step`` calling ``_evaluate``,
  scipy's LAPACK) and by ``Simulation.step``: positions, strain, history, every counter and
  the samples, over 300 steps with y-boundary crossings and far-field anchor refreshes
  inside the loop's calls; a resumed run stays bitwise; the steps the loop took are
  counted exactly from the scheme.
* A failing solve stops the loop before the step, and the composed path raises its diagnosis.
"""
import os
from dataclasses import replace

import numpy as np
import pytest

from conftest import SampleRecord, assert_same_run, run_fingerprint
from sdrepro import engine
from sdrepro.engine import SDState, Simulation
from sdrepro.hydro.lapack_nb import _factor_solve_nb, dpotrf_lower, dpotrs_lower
from sdrepro.hydro.system import ResistanceError
from sdrepro.scene import Electrostatic, FarField, Flow, Integrator, Lubrication, Particles, Scene

#: the 300-step runs (four of them per test): a platform condition, not a guard of unlanded code:
#: with NUMBA_DISABLE_JIT=1 (``make test-nojit``) a step of the pure-Python kernels takes ~2.5 s
#: (N = 25, busy 2-core machine), ~40 min for these tests; ``make test`` (JIT on) always runs them
jit_only = pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"),
                              reason="jit-only: ~40 min with NUMBA_DISABLE_JIT=1 (pure-Python kernels)")


def test_numba_lapack_is_bitwise_scipys_lapack():
    from scipy.linalg.lapack import dpotrf, dpotrs

    rng = np.random.default_rng(0)
    for m in (1, 7, 75, 150):
        a = rng.normal(size=(m, m))
        A = np.asfortranarray(a @ a.T / m + np.eye(m))
        b = rng.normal(size=m)
        c, info = dpotrf(A, lower=1, clean=0)
        x, info2 = dpotrs(c, b, lower=1)
        assert info == info2 == 0
        a2, b2 = A.copy(order="F"), b.copy()
        assert _factor_solve_nb(a2, b2) == 0  # the compiled dpotrf + dpotrs, in place
        assert np.array_equal(a2, c) and np.array_equal(b2, x)
        a3, b3 = A.copy(order="F"), b.copy()  # the same entry points called from Python
        assert dpotrf_lower(a3) == 0 and dpotrs_lower(a3, b3) == 0
        assert np.array_equal(a3, c) and np.array_equal(b3, x)
        np.testing.assert_allclose(A @ x, b, rtol=0, atol=1e-12 * m)
    bad = -np.eye(4, order="F")
    bad[1, 1] = 1.0
    assert _factor_solve_nb(bad.copy(order="F"), np.ones(4)) == 1  # LAPACK info: minor 1 not PD
    with pytest.raises(ValueError, match="Fortran-ordered"):
        _factor_solve_nb(np.eye(4), np.ones(4))


def _scene(duration=0.3, t_inv=0.04):
    return Scene(name="ab4-loop", particles=Particles(n=25, phi_a=0.74, init="lattice"),
                 flow=Flow(shear_rate=20.0), far_field=FarField(t_inv=t_inv),
                 lubrication=Lubrication(form="exact", cutoff=4.0), electrostatic=Electrostatic(),
                 integrator=Integrator(name="ab4", dt=1e-3), duration=duration, sample_every=0.1,
                 checkpoint_every=0.05, observers=("viscosity",))


def _straddling_state(sc):
    """The lattice moved down by half a spacing and jittered, its bottom row straddling y = 0:
    particles cross the y boundary within the first steps (the history is re-imaged)."""
    st = engine.initial_state(sc)
    rng = np.random.default_rng(11)
    x = st.positions.copy()
    x[:, 1] -= x[:, 1].min()
    x += rng.uniform(-0.02, 0.02, x.shape)
    bottom = np.abs(x[:, 1]) < 0.5
    x[bottom, 1] = rng.uniform(-1e-8, 1e-8, int(bottom.sum()))
    return replace(st, positions=sc.box.wrap(x, 0.0), far_positions=None, far_strain=None)


def _run(mode, sc, state, until=None, calls=None, checkpoints=None):
    sim = Simulation(sc, state)
    assert sim._fast_ab4
    if mode == "composed":
        sim._fast_ab4 = False  # every step by integrator.step and _evaluate (scipy's LAPACK)
    elif mode == "step":
        sim._ab4_run = lambda *args: 0  # every step by Simulation.step (its one-step fast path)
    else:
        sim.loop_max_steps = 17  # calls that end on the step budget too (LOOP_DONE)
    if calls is not None:
        real = sim._ab4_steps

        def spy(state, dt, max_steps, stops):
            new, status = real(state, dt, max_steps, stops)
            calls.append((state.step, 0 if new is None else new.step - state.step, status, max_steps))
            return new, status

        sim._ab4_steps = spy
    rec = SampleRecord()
    cb = None if checkpoints is None else (lambda s: checkpoints.append(s.to_arrays()))
    sim.run(until, observers=[rec], checkpoint_cb=cb)
    return sim, rec


@jit_only
def test_loop_run_is_bitwise_the_run_stepped_one_step_at_a_time():
    sc = _scene()
    st0 = _straddling_state(sc)
    calls = []
    loop, rec_loop = _run("loop", sc, st0, calls=calls)
    ref = {mode: _run(mode, sc, st0) for mode in ("composed", "step")}
    fp = run_fingerprint(loop)
    for mode, (sim, rec) in ref.items():
        assert_same_run(fp, run_fingerprint(sim))
        assert len(rec.rows) == len(rec_loop.rows) == 4  # samples at 0, 0.1, 0.2, 0.3
        for ra, rb in zip(rec_loop.rows, rec.rows):
            assert ra[:2] == rb[:2] and np.array_equal(ra[2], rb[2]) and np.array_equal(ra[3], rb[3])
            assert ra[4] == rb[4] or (np.isnan(ra[4]) and np.isnan(rb[4]))
    # the counts follow from the scheme: 300 fixed steps, 3 RK4 start-up steps of 4 evaluations,
    # the steps right after the samples at 0, 0.1, 0.2 reuse the sample's velocities; one far
    # build per T_inv = 0.04 (anchors at 0, 0.04, ..., 0.28); an assembly per evaluation and per sample
    steps, samples, startup = 300, 4, 3
    evals = startup * 4 + (steps - startup) - (samples - 1)
    st = loop.state
    assert (st.step, st.strain, st.n_evals) == (steps, 0.3, evals)
    assert fp["counters"][:2] == (evals + samples, evals + samples) and fp["counters"][3] == 8
    # the loop took every AB4 step but the two right after the samples at 0.1 and 0.2
    taken = sum(k for _, k, _, _ in calls)
    assert taken == steps - startup - 2
    status = {s for _, k, s, _ in calls if k}
    assert {engine.LOOP_DONE, engine.LOOP_TARGET, engine.LOOP_ANCHOR} <= status
    # anchors refreshed inside runs of the loop: a call stopped for the anchor mid-way
    assert any(s == engine.LOOP_ANCHOR and 1 < k < m for _, k, s, m in calls)
    # y-boundary crossings on steps the loop took (seen in the one-step reference run)
    sim = Simulation(sc, st0)
    crossings = []
    while sim.state.step < 60:
        prev = sim.state.positions
        new = sim.step()
        if np.any(np.abs(new.positions[:, 1] - prev[:, 1]) > 0.5 * sc.box.hy):
            crossings.append(new.step)
    inside = [c for c in crossings if any(s0 + 1 < c <= s0 + k for s0, k, _, _ in calls)]
    assert len(inside) >= 1, (crossings, calls[:5])


@jit_only
def test_loop_run_resumed_from_a_checkpoint_is_bitwise():
    sc = _scene()
    st0 = _straddling_state(sc)
    cks = []
    full, rec_full = _run("loop", sc, st0, checkpoints=cks)
    assert [float(c["strain"]) for c in cks] == [0.05, 0.1, 0.15, 0.2, 0.25, 0.3]
    mid = SDState.from_arrays(cks[2])  # strain 0.15: between anchors (0.12, 0.16) and samples
    assert float(cks[2]["far_strain"]) == pytest.approx(0.12)
    resumed, rec_res = _run("loop", sc, mid)
    a, b = run_fingerprint(full), run_fingerprint(resumed)
    a.pop("counters"), b.pop("counters")  # the cache counts the resumed part only
    assert_same_run(a, b)
    assert [r[0] for r in rec_res.rows] == [0.2, 0.3]
    for ra, rb in zip(rec_full.rows[2:], rec_res.rows):
        assert ra[:2] == rb[:2] and np.array_equal(ra[2], rb[2]) and np.array_equal(ra[3], rb[3])


def test_a_failing_solve_stops_the_loop_and_the_composed_path_raises(monkeypatch):
    """A far field that makes R_VV indefinite from the second anchor (strain 0.01) on: the loop
    stops before the step, the composed path raises its diagnosis, ``sim.state`` is the last
    completed step."""
    sc = _scene(duration=0.1, t_inv=0.01)
    real = engine.far_field_resistance

    def broken(scene, positions, strain):
        r = real(scene, positions, strain)
        return -r if strain > 0 else r

    monkeypatch.setattr(engine, "far_field_resistance", broken)
    sim = Simulation(sc)
    with pytest.raises(ResistanceError, match="not SPD"):
        sim.run()
    assert sim.state.step == 10 and sim.state.strain == pytest.approx(0.01)


def test_loop_kernel_leaves_the_state_untouched_when_it_cannot_step():
    """``_ab4_loop_nb`` on a non-SPD R_VV: no step, status LOOP_NOT_SPD, positions, history
    and counters as they were; a target closer than dt: LOOP_SHORT, no step."""
    from sdrepro.hydro.pair_blocks import KK_TO_SD
    from sdrepro.hydro.pair_correction import kinematic_tables

    sc = _scene()
    sim = Simulation(sc)
    for _ in range(4):
        sim.step()
    st = sim.state
    n = len(st.positions)
    rvv0 = -np.eye(3 * n, order="F")
    work = (np.empty((3 * n, 3 * n), order="F"), np.empty(3 * n)) + tuple(np.empty((n, 2)) for _ in range(4))
    tables = (sc.lubrication.gap_floor,) + tuple(kinematic_tables()) + (KK_TO_SD,)
    fc = sim.cache.force_params.kernel_constants
    for rvv, stops, want in ((rvv0, engine._SINGLE_STEP_STOPS, engine.LOOP_NOT_SPD),
                             (sim.cache.kin_inf[1], np.array([st.strain + 5e-4, 1e-3 * (1 - 1e-9), 1e-12,
                                                              np.inf, 0.0, np.inf, np.inf, 0.0, np.inf]),
                              engine.LOOP_SHORT)):
        pos = st.positions.copy()
        hist = np.stack(st.history.derivs)
        counts = np.zeros(3, np.int64)
        h = hist.copy()
        k, status, t = engine._ab4_loop_nb(pos, h, st.strain, 1e-3, 10, stops, counts,
                                           sc.box.hx, sc.box.hy, 4.0, fc, True, rvv, np.zeros(3 * n),
                                           *work, *tables)
        assert (k, status, t) == (0, want, st.strain)
        assert np.array_equal(pos, st.positions) and np.array_equal(h, hist) and not counts.any()
