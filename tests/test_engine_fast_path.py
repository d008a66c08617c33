"""The engine's hot assembly path equals the public resistance builder.

``sdrepro.engine.assemble_ewald_exact`` (far field + exact two-sphere pairs,
R2B∞ from the Chebyshev interpolant, no argument checks) must give the matrix of
``sdrepro.hydro.resistance.build_resistance(far_field="ewald",
lubrication="exact")`` built with the *direct* R2B∞ (the 12 × 12 inverse), up to
the interpolant's documented accuracy.
"""

import numpy as np
import pytest

from sdrepro.box import LeesEdwardsBox
from sdrepro.engine import assemble_ewald_exact
from sdrepro.hydro import pair_correction
from sdrepro.hydro import resistance as res_mod
from sdrepro.hydro.two_body_far import CHEB_ACCURACY, r2b_inf_table


def test_fast_assembly_equals_build_resistance_with_direct_r2b_inf(monkeypatch):
    rng = np.random.default_rng(3)
    box = LeesEdwardsBox(12.0, 12.0)
    # a jittered 5 x 5 lattice: gaps from ~0.05 a to beyond the cutoff, one pair at contact
    g = (np.arange(5) + 0.5) * 12.0 / 5
    x = np.column_stack([np.tile(g, 5), np.repeat(g, 5)]) + rng.uniform(-0.15, 0.15, (25, 2))
    x[1] = x[0] + np.array([2.0, 0.0])  # exact contact: floored pair
    strain = 0.37
    n = len(x)
    a = rng.normal(size=(6 * n, 6 * n))
    r_inf = a @ a.T / (6 * n) + np.eye(6 * n)  # any SPD stand-in for (M∞)⁻¹
    R, (i, j, dr) = assemble_ewald_exact(x, box, strain, r_inf, 4.0)
    # the reference: the public builder with the direct (inverse) R2B∞ in the pair correction
    with monkeypatch.context() as m:
        m.setattr(pair_correction, "r2b_inf_cheb_table", r2b_inf_table)
        ref = res_mod.build_resistance(x, box, strain, far_field="ewald", lubrication="exact",
                                       cutoff=4.0, r_inf=r_inf)
    assert ref.n_floored == 1 and len(i) == len(ref.i) > 40
    np.testing.assert_array_equal(i, ref.i)
    np.testing.assert_array_equal(dr, ref.dr)
    # each pair touches 4 blocks; the interpolant error enters with SD factors <= 4/3
    np.testing.assert_allclose(R, ref.matrix, rtol=0, atol=8 * CHEB_ACCURACY)
    assert np.max(np.abs(R - r_inf)) > 1.0  # the pair terms are really there


def test_kinematic_path_equals_the_solve_of_the_assembled_matrix():
    """The stepping evaluations (``kinematics_ewald_exact``: R_VV and R_VE.E built from the
    cached far field's kinematic part plus the pairs' kinematic blocks, no 6N x 6N matrix)
    give the velocities of ``solve_kinematics`` on ``assemble_ewald_exact``'s matrix, with
    the interparticle forces, near contact (gap 1e-4 a) and across the sheared boundary (lattice spacing 2.4 a <
    the 4 a cutoff)."""
    from sdrepro.engine import EngineCache, kinematics_ewald_exact, solve_kinematics
    from sdrepro.forces import PairForceParams, interparticle_forces
    from sdrepro.neighbors import pairs_within

    rng = np.random.default_rng(5)
    box = LeesEdwardsBox(12.0, 12.0)
    g = (np.arange(5) + 0.5) * 12.0 / 5
    x = np.column_stack([np.tile(g, 5), np.repeat(g, 5)]) + rng.uniform(-0.15, 0.15, (25, 2))
    x[1] = x[0] + np.array([2.0001, 0.0])
    n = len(x)
    a = rng.normal(size=(6 * n, 6 * n))
    r_inf = a @ a.T / (6 * n) + np.eye(6 * n)
    params = PairForceParams(tau=47.656, gdot_star=6.575, tau1=1e6, gdot1_star=1.0)
    cache = EngineCache()
    i, j, dr = pairs_within(x, box, 0.37, 4.0)
    assert np.any(np.abs(x[j, 1] - x[i, 1]) > 6.0)  # pairs across the sheared boundary
    for strain in (0.37, 0.52):
        v, fres = kinematics_ewald_exact(x, box, strain, r_inf, 4.0, params, cache)
        R, _ = assemble_ewald_exact(x, box, strain, r_inf, 4.0)
        ref_f = interparticle_forces(x, box, strain, params)
        np.testing.assert_allclose(fres.forces, ref_f.forces, rtol=1e-13, atol=1e-13)
        ref_v, _ = solve_kinematics(R, ref_f.forces)
        rvv = np.linalg.cond(R.reshape(n, 6, n, 6)[:, :3, :, :3].reshape(3 * n, 3 * n))
        np.testing.assert_allclose(v, ref_v, rtol=0, atol=1e-15 * rvv * np.max(np.abs(ref_v)))
        assert np.max(np.abs(fres.forces)) > 1.0  # the near-contact pair pushes
    kept = cache.kin_inf[1]
    kinematics_ewald_exact(x, box, 0.6, r_inf, 4.0, params, cache)
    assert cache.kin_inf[1] is kept  # same far field: its kinematic part is reused
    r_inf2 = r_inf + np.eye(6 * n)
    v2, _ = kinematics_ewald_exact(x, box, 0.6, r_inf2, 4.0, params, cache)
    assert cache.kin_inf[0] is r_inf2  # a new anchor: taken out again
    ref2, _ = solve_kinematics(assemble_ewald_exact(x, box, 0.6, r_inf2, 4.0)[0],
                               interparticle_forces(x, box, 0.6, params).forces)
    np.testing.assert_allclose(v2, ref2, rtol=0, atol=1e-15 * rvv * np.max(np.abs(ref2)))
    # not SPD: None, so that the caller's full path raises its diagnosis
    assert kinematics_ewald_exact(x, box, 0.6, -np.eye(6 * n), 4.0, params, EngineCache()) is None


def test_kinematic_path_beyond_the_r2b_inf_interpolant():
    """Pairs farther than the R2B_inf interpolant's 16 a (a cutoff of 17 a in a 36 a cell)
    take the direct inverse in the kinematic path too."""
    from sdrepro.engine import EngineCache, kinematics_ewald_exact, solve_kinematics
    from sdrepro.forces import PairForceParams
    from sdrepro.hydro.two_body_far import CHEB_EDGES

    rng = np.random.default_rng(11)
    box = LeesEdwardsBox(36.0, 36.0)
    g = (np.arange(3) + 0.5) * 12.0
    x = np.column_stack([np.tile(g, 3), np.repeat(g, 3)]) + rng.uniform(-2.0, 2.0, (9, 2))
    n = len(x)
    a = rng.normal(size=(6 * n, 6 * n))
    r_inf = a @ a.T / (6 * n) + np.eye(6 * n)
    v, _ = kinematics_ewald_exact(x, box, 0.2, r_inf, 17.0, PairForceParams(), EngineCache())
    R, (i, j, dr) = assemble_ewald_exact(x, box, 0.2, r_inf, 17.0)
    assert np.max(np.hypot(dr[:, 0], dr[:, 1])) > CHEB_EDGES[-1]
    ref, _ = solve_kinematics(R, np.zeros((n, 2)))
    np.testing.assert_allclose(v, ref, rtol=0, atol=1e-13 * np.max(np.abs(ref)))


def test_gap_control_kernels_equal_their_array_formulas():
    """The adaptive step's gap controls (``gap_dt_nb``, ``gap_ratio_nb``) give the values
    of the array expressions they replaced (same operations per pair)."""
    from sdrepro.engine import gap_dt_nb, gap_ratio_nb

    rng = np.random.default_rng(2)
    n, m = 25, 40
    x, xb, v = rng.normal(size=(n, 2)), rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
    i = rng.integers(0, n, m)
    j = (i + rng.integers(1, n, m)) % n
    dr0 = rng.normal(size=(m, 2)) + 2.0
    r0 = np.hypot(dr0[:, 0], dr0[:, 1])
    h0 = r0 - 2.0
    allow = 0.1 * np.maximum(np.abs(h0), 1e-6)
    dv = v[j] - v[i]
    dv[:, 0] += dr0[:, 1] - (x[j, 1] - x[i, 1])
    rate = np.abs(np.einsum("ij,ij->i", dr0, dv) / r0)
    assert gap_dt_nb(x, v, i, j, dr0, r0, allow) == np.min(allow / rate)
    shift = rng.normal(size=m)
    dr = dr0 + (xb[j] - xb[i]) - (x[j] - x[i])
    dr[:, 0] += shift * 0.3
    ref = np.max(np.abs(np.hypot(dr[:, 0], dr[:, 1]) - 2.0 - h0) / allow)
    np.testing.assert_allclose(gap_ratio_nb(x, xb, 0.3, i, j, dr0, shift, h0, allow), ref,
                               rtol=1e-14)
    assert gap_dt_nb(x, np.zeros_like(v) + 0.0, i[:0], j[:0], dr0[:0], r0[:0], allow[:0]) == np.inf


def test_one_call_system_is_bitwise_the_composed_system(monkeypatch):
    """``_kinematic_system_nb`` (search, forces and R_VV in one numba call) gives bitwise the
    velocities and forces of the step-by-step ``_composed_system`` (the path for N >=
    CELL_MIN_N and for force ranges beyond the pair cutoff), with pairs in the fused
    table's range, one below it (gap 1e-7 a: the two-sum branch), one at contact (floored)
    and pairs across the sheared boundary; forces on and off."""
    from sdrepro import engine
    from sdrepro.engine import EngineCache, kinematics_ewald_exact
    from sdrepro.forces import PairForceParams, interparticle_forces
    from sdrepro.hydro.near_correction import XI_MIN

    rng = np.random.default_rng(8)
    box = LeesEdwardsBox(12.0, 12.0)
    g = (np.arange(5) + 0.5) * 12.0 / 5
    x = np.column_stack([np.tile(g, 5), np.repeat(g, 5)]) + rng.uniform(-0.15, 0.15, (25, 2))
    x[1] = x[0] + np.array([2.0 + 1e-7, 0.0])
    x[6] = x[5] + np.array([0.0, 2.0])
    assert 1e-7 < XI_MIN
    n = len(x)
    a = rng.normal(size=(6 * n, 6 * n))
    r_inf = a @ a.T / (6 * n) + np.eye(6 * n)
    for params in (PairForceParams(tau=47.656, gdot_star=6.575, tau1=1e6, gdot1_star=1.0), PairForceParams()):
        for strain in (0.37, 0.81):
            cache = EngineCache()
            v1, f1 = kinematics_ewald_exact(x, box, strain, r_inf, 4.0, params, cache)
            with monkeypatch.context() as m:
                m.setattr(engine, "CELL_MIN_N", 0)  # force the composed path
                cache2 = EngineCache()
                v2, f2 = kinematics_ewald_exact(x, box, strain, r_inf, 4.0, params, cache2)
            np.testing.assert_array_equal(v1, v2)
            np.testing.assert_array_equal(f1.forces, f2.forces)
            assert f1.virial == f2.virial and f1.n_pairs == f2.n_pairs
            assert cache.n_force_evals == cache2.n_force_evals == (1 if params.active else 0)
    # a force range beyond the pair cutoff takes the composed path (its own force search)
    soft = PairForceParams(tau=15.0, gdot_star=1.0)
    assert 4.0 < soft.range_cutoff < 6.0
    v, f = kinematics_ewald_exact(x, box, 0.37, r_inf, 4.0, soft, EngineCache())
    ref = interparticle_forces(x, box, 0.37, soft)
    np.testing.assert_array_equal(f.forces, ref.forces)
    assert np.all(np.isfinite(v)) and f.n_pairs == ref.n_pairs > 0


def _fast_path_scene(t_inv):
    from sdrepro.scene import Electrostatic, FarField, Flow, Integrator, Lubrication, Particles, Scene

    return Scene(name="ab4-fast", particles=Particles(n=25, phi_a=0.74, init="lattice"),
                 flow=Flow(shear_rate=20.0), far_field=FarField(t_inv=t_inv),
                 lubrication=Lubrication(form="exact", cutoff=4.0), electrostatic=Electrostatic(),
                 integrator=Integrator(name="ab4", dt=1e-3), duration=1.0, sample_every=1.0)


def test_ab4_fast_step_is_bitwise_the_composed_step(monkeypatch):
    """``Simulation.step``'s AB4 fast path (``_ab4_fast``: one-call system, LAPACK, one-call
    finish) gives bitwise the trajectory of the composed path (``integrator.step`` calling
    ``_evaluate``): a jittered lattice whose bottom row straddles the y boundary (particles cross
    it, so the history is re-imaged), with far-field refreshes every 10 steps."""
    from dataclasses import replace

    from sdrepro.engine import Simulation

    sc = _fast_path_scene(t_inv=0.01)
    rng = np.random.default_rng(11)
    base = Simulation(sc)
    box = sc.box
    x0 = base.state.positions.copy()
    x0[:, 1] -= x0[:, 1].min()  # the lattice moved down by half a spacing: a row on y = 0
    x0 += rng.uniform(-0.02, 0.02, (25, 2))  # jitter: velocities with y components
    bottom = np.abs(x0[:, 1]) < 0.5
    x0[bottom, 1] = rng.uniform(-1e-8, 1e-8, int(bottom.sum()))  # that row straddles y = 0
    x0 = box.wrap(x0, 0.0)
    calls = {"fast": 0}
    orig = Simulation._ab4_fast

    def counting(self, state, dt):
        calls["fast"] += 1
        return orig(self, state, dt)

    monkeypatch.setattr(Simulation, "_ab4_fast", counting)
    runs = []
    for fast in (True, False):
        sim = Simulation(sc, replace(base.state, positions=x0.copy(), far_positions=None))
        sim._fast_ab4 = fast
        traj, crossed = [], 0
        for _ in range(40):
            prev = sim.state.positions
            st = sim.step()
            if st.step > 3:  # a crossing on a fast-path step
                crossed += int(np.any(np.abs(st.positions[:, 1] - prev[:, 1]) > 0.5 * box.hy))
            traj.append((st.positions, np.stack(st.history.derivs), st.strain, st.n_evals))
        runs.append((traj, crossed, sim.cache.n_assemblies, sim.cache.n_force_evals, sim.cache.n_far_builds))
    assert calls["fast"] == 40 - 3  # every step past the RK4 start-up took the fast path
    (ta, ca, *cnt_a), (tb, cb, *cnt_b) = runs
    assert ca == cb and ca >= 1  # the boundary was crossed (history re-imaged)
    assert cnt_a == cnt_b and cnt_a[2] == 4  # the same evaluations; anchors at 0, 0.01, 0.02, 0.03
    for (pa, ha, sa, ea), (pb, hb, sb, eb) in zip(ta, tb):
        assert np.array_equal(pa, pb) and np.array_equal(ha, hb) and sa == sb and ea == eb


# ---------------------------------------------------------------------------
# the scene's gap floor (effects.lubrication.min_gap) on every stepping path
# ---------------------------------------------------------------------------

#: a dyadic gap floor [a] above near_correction's XI_MIN: r = 2 + FLOOR is exact in binary
FLOOR = 2.0 ** -13


def _floor_scene(min_gap=None, xi=None):
    from sdrepro.scene import Electrostatic, FarField, Flow, Integrator, Lubrication, Particles, Scene

    return Scene(name="floor", particles=Particles(n=25, phi_a=0.74, init="lattice"),
                 flow=Flow(shear_rate=20.0), far_field=FarField(t_inv=0.1, xi_cell_factor=xi),
                 lubrication=Lubrication(form="exact", cutoff=4.0, min_gap=min_gap),
                 electrostatic=Electrostatic(), integrator=Integrator(name="ab4", dt=1e-4),
                 duration=1.0, sample_every=1.0, observers=("viscosity",))


def _pair_inside_the_floor(sc, gap=1e-5):
    """The scene's lattice, jittered, with particle 1 at surface gap ``gap`` from particle 0."""
    from dataclasses import replace

    from sdrepro.engine import initial_state

    st = initial_state(sc)
    x = st.positions + np.random.default_rng(2).uniform(-0.01, 0.01, st.positions.shape)
    x[1] = x[0] + np.array([2.0 + gap, 0.0])
    return replace(st, positions=sc.box.wrap(x, 0.0))


def test_gap_floor_reaches_every_solve_path_and_is_counted(monkeypatch):
    """A pair at gap 1e-5 a under min_gap = FLOOR (1.2e-4 a): the stepping solve (one-call
    system), the composed system (N >= CELL_MIN_N), PCG, and the dense 6N x 6N assembly of the
    sampled evaluations all floor it, giving one velocity field (to round-off times the
    conditioning of R_VV) and counting exactly one floored pair per evaluation; under the
    default floor (1e-12) nothing is floored and the squeeze velocity differs."""
    from sdrepro import engine
    from sdrepro.engine import EngineCache, PCGSolver, velocities

    sc = _floor_scene(min_gap=FLOOR)
    assert sc.lubrication.gap_floor == FLOOR
    st = _pair_inside_the_floor(sc)
    got = {}
    cache = EngineCache()
    got["one-call"] = velocities(sc, st, cache, stresslets=False).V
    got["dense"] = velocities(sc, st, cache, stresslets=True).V
    with monkeypatch.context() as m:
        m.setattr(engine, "CELL_MIN_N", 0)
        got["composed"] = velocities(sc, st, cache, stresslets=False).V
    pcg = EngineCache(pcg=PCGSolver())
    got["pcg"] = velocities(sc, st, pcg, stresslets=False).V
    assert cache.n_assemblies == 3 and cache.n_floored == 3 and pcg.n_floored == 1
    ref = got["dense"]
    for name, v in got.items():
        np.testing.assert_allclose(v, ref, rtol=0, atol=1e-9 * np.max(np.abs(ref)), err_msg=name)
    default = EngineCache()
    v0 = velocities(_floor_scene(), st, default, stresslets=False).V
    assert default.n_floored == 0
    # the pair's relative velocity along its line (x) under the same electrostatic push (forces
    # see the real gap): the squeeze resistance ~ 1/(4 xi) dominates, so the separation rate
    # scales as the gap the resistance is evaluated at, FLOOR against 1e-5 (measured 0.2 %)
    ratio = (ref[1, 0] - ref[0, 0]) / (v0[1, 0] - v0[0, 0])
    assert ratio == pytest.approx(FLOOR / 1e-5, rel=0.02)


def test_ab4_fast_path_with_a_gap_floor_is_bitwise_the_composed_path():
    """The AB4 fast path (``_ab4_fast``) passes the scene's floor to its one-call system: with
    a pair inside min_gap = FLOOR the trajectory and the floored-pair count are bitwise those
    of the composed path, and the floor is hit (count > 0)."""
    from sdrepro.engine import Simulation

    sc = _floor_scene(min_gap=FLOOR)
    st = _pair_inside_the_floor(sc)
    out = []
    for fast in (True, False):
        sim = Simulation(sc, st)
        assert sim._fast_ab4  # eligible; switched off by hand below
        sim._fast_ab4 = fast
        for _ in range(8):
            sim.step()
        out.append((sim.state.positions, sim.cache.n_floored, sim.cache.n_assemblies))
    (pa, fa, na), (pb, fb, nb) = out
    assert np.array_equal(pa, pb) and fa == fb and na == nb
    assert 0 < fa <= na


def test_default_floor_and_a_floor_no_pair_reaches_give_bitwise_one_trajectory():
    """The floor only acts at the floor: from the jittered lattice (smallest gap > 0.02 a) a run
    under the default scene and one under min_gap = 1e-9 a (never reached) are bitwise equal,
    with no floored pair; the default given explicitly is the default scene itself."""
    from dataclasses import replace

    from sdrepro.engine import Simulation, initial_state
    from sdrepro.scene import Lubrication

    base = _floor_scene()
    st = initial_state(base)
    st = replace(st, positions=st.positions + np.random.default_rng(4).uniform(-0.01, 0.01, (25, 2)))
    runs = []
    for sc in (base, _floor_scene(min_gap=1e-9)):
        sim = Simulation(sc, st)
        for _ in range(10):
            sim.step()
        runs.append((sim.state.positions, sim.cache.n_floored))
    assert np.array_equal(runs[0][0], runs[1][0]) and runs[0][1] == runs[1][1] == 0
    assert Lubrication(form="exact", min_gap=1e-12) == base.lubrication


def test_scene_splitting_reaches_the_far_field_and_leaves_it_unchanged(monkeypatch):
    """``xi_cell_factor`` is passed as lambda = factor / sqrt(h_x h_y) [1/a] to
    ``far_field.resistance`` (None, its own default, when left out); the matrix it builds at
    factor 1.5 is not bitwise the default's (another split) but the same to the Ewald
    tolerance (an invariance of the Ewald sum: the far field of M_inf does not depend on lambda)."""
    from sdrepro import engine
    from sdrepro.hydro import far_field

    seen = []
    real = far_field.resistance

    def spy(*args, **kw):
        seen.append(kw["xi"])
        return real(*args, **kw)

    monkeypatch.setattr(far_field, "resistance", spy)
    base, split = _floor_scene(), _floor_scene(xi=1.5)
    st = _pair_inside_the_floor(base, gap=0.05)
    h = base.box.hx
    r0 = engine.far_field_resistance(base, st.positions, 0.3)
    r1 = engine.far_field_resistance(split, st.positions, 0.3)
    assert seen == [None, 1.5 / h]
    m0 = far_field.mobility(st.positions, (h, h), 0.3, z_cell=100 * h, tol=1e-10)
    m1 = far_field.mobility(st.positions, (h, h), 0.3, z_cell=100 * h, tol=1e-10, xi=1.5 / h)
    assert not np.array_equal(m0, m1) and np.max(np.abs(m1 - m0)) < 1e-10
    # R = M^-1: a mobility change dM moves R by about R dM R
    bound = 1e-10 * np.linalg.norm(r0, 2) ** 2 * r0.shape[0]
    assert not np.array_equal(r0, r1) and np.max(np.abs(r1 - r0)) < bound


def test_factored_far_field_gives_the_dense_engine_run(monkeypatch):
    """From FACTORED_FAR_MIN_N on the engine keeps the far field factored
    (``far_field.KinematicFarField``) and makes the stresslets by a solve with its factor
    plus the pairs' part. Lowered to 1 here, a random 16-sphere start at φ_a = 0.74 (far field,
    exact lubrication, electrostatics, viscosity samples) must give the dense engine's
    velocities, stresslets, viscosity and trajectory, and never form the 6N x 6N inverse."""
    import sdrepro.engine as eng
    from conftest import make_scene, run_scene
    from sdrepro.hydro.far_field import KinematicFarField

    sc = make_scene(n=16, phi=0.74, init="random", seed=3, far=True, lub="exact", cutoff=4.0, elec=True,
                    gdot_star=6.575, overlap=True, integ="adaptive", atol=1e-8, duration=0.03, sample=0.01,
                    t_inv=0.01)
    st = eng.initial_state(sc)
    dense = eng.velocities(sc, st, stresslets=True)
    dense_run, dense_obs = run_scene(sc)
    assert isinstance(dense_run.cache.r_inf, np.ndarray)
    monkeypatch.setattr(eng, "FACTORED_FAR_MIN_N", 1)
    cache = eng.EngineCache()
    fact = eng.velocities(sc, st, cache, stresslets=True)
    assert isinstance(cache.r_inf, KinematicFarField) and cache.r_inf.n_full == 0
    scale = np.abs(dense.stresslets).max()
    np.testing.assert_allclose(fact.V, dense.V, rtol=0, atol=1e-9 * np.abs(dense.V).max())
    np.testing.assert_allclose(fact.stresslets, dense.stresslets, rtol=0, atol=1e-9 * scale)
    assert fact.eta == pytest.approx(dense.eta, rel=1e-9)
    assert abs(dense.eta - 1.0) > 0.1  # the pair and far-field parts are really there
    run, obs = run_scene(sc)
    assert isinstance(run.cache.r_inf, KinematicFarField) and run.cache.r_inf.n_full == 0
    assert run.state.step == dense_run.state.step and run.cache.n_far_builds == dense_run.cache.n_far_builds
    np.testing.assert_allclose(run.state.positions, dense_run.state.positions, rtol=0, atol=1e-9)
    eta_d = dense_obs["viscosity"].series()["eta"]
    eta_f = obs["viscosity"].series()["eta"]
    assert len(eta_f) == len(eta_d) >= 3
    np.testing.assert_allclose(eta_f, eta_d, rtol=1e-8)
