"""The opt-in stepping solve by preconditioned conjugate gradients (``engine.PCGSolver``)
against the direct Cholesky solve: agreement to its tolerance and exact iteration counts."""
import numpy as np
import pytest

from sdrepro.engine import PCGSolver, Simulation
from sdrepro.scene import Electrostatic, FarField, Flow, Integrator, Lubrication, Particles, Scene


def _scene(n=25, t_inv=0.1):
    return Scene(name="pcg", particles=Particles(n=n, phi_a=0.74, init="random", seed=4),
                 flow=Flow(shear_rate=20.0), far_field=FarField(t_inv=t_inv),
                 lubrication=Lubrication(form="exact", cutoff=4.0), electrostatic=Electrostatic(),
                 integrator=Integrator(name="ab4", dt=1e-4), duration=1.0, sample_every=1.0)


def _spd(n, rng, scale=1.0):
    a = rng.normal(size=(n, n))
    return np.asfortranarray(a @ a.T / n + np.eye(n)) * scale


def test_exact_preconditioner_takes_one_iteration_and_a_stale_one_more():
    rng = np.random.default_rng(0)
    A = _spd(60, rng)
    b = rng.normal(size=60)
    ref = np.linalg.solve(A, b)
    s = PCGSolver(rtol=1e-12, max_iter=50)
    v0 = s.solve(A.copy(order="F"), b, anchor="a")  # no factor yet: a refresh (direct)
    assert (s.n_factor, s.n_pcg, s.last) == (1, 0, 0)
    np.testing.assert_allclose(v0, ref, rtol=1e-12, atol=1e-13)
    v1 = s.solve(A.copy(order="F"), b, anchor="a")  # the same matrix: exactly one CG iteration
    assert (s.n_factor, s.n_pcg, s.last, s.iterations) == (1, 1, 1, 1)
    np.testing.assert_allclose(v1, ref, rtol=1e-12, atol=1e-13)
    B = A + 0.05 * _spd(60, rng)  # a perturbed matrix: more iterations, same tolerance
    v2 = s.solve(np.asfortranarray(B), b, anchor="a")
    assert s.n_pcg == 2 and 2 <= s.last <= 50 and s.iterations == 1 + s.last
    assert np.linalg.norm(B @ v2 - b) <= 1e-12 * np.linalg.norm(b)
    s.solve(np.asfortranarray(B), b, anchor="b")  # a new far-field anchor refreshes the factor
    assert (s.n_factor, s.last) == (2, 0)
    with pytest.raises(ValueError, match="rtol"):
        PCGSolver(rtol=0.0)


def test_pcg_run_agrees_with_the_direct_run_and_counts_every_solve():
    """AB4 on a disordered N = 25 state (near contacts; far field refreshed every 30 steps):
    positions within 1e-9 a of the direct run after 60 steps (the scenes' adaptive atol is 1e-6);
    every stepping evaluation is either a refresh or a converged CG solve; the warm start (CG
    from the previous V) takes fewer iterations than a cold one (from V = 0) on the same steps;
    cold and with ``max_iter = 1`` no stale factor converges (each is refreshed), so the run
    is bitwise the direct run."""
    sc = _scene(t_inv=0.003)
    direct = Simulation(sc)
    pcg = Simulation(sc, solver="pcg", pcg_rtol=1e-10, pcg_max_iter=12, pcg_refresh_iterations=10**6)
    cold = Simulation(sc, solver="pcg", pcg_rtol=1e-10, pcg_max_iter=12, pcg_refresh_iterations=10**6,
                      pcg_warm_start=False)
    one = Simulation(sc, solver="pcg", pcg_max_iter=1, pcg_warm_start=False)
    for _ in range(60):
        a, b, c, d = direct.step(), pcg.step(), one.step(), cold.step()
    assert np.max(np.abs(b.positions - a.positions)) < 1e-9
    assert np.max(np.abs(d.positions - a.positions)) < 1e-9
    w, k = pcg.cache.pcg, cold.cache.pcg
    assert w.n_pcg >= 40 and k.n_pcg >= 40 and w.iterations < k.iterations
    assert b.n_evals == a.n_evals == 3 * 4 + 57  # RK4 start-up, then one evaluation per AB4 step
    s = pcg.cache.pcg
    assert s.n_factor + s.n_pcg == b.n_evals
    assert s.n_factor >= 2 and s.n_pcg >= 40 and s.n_pcg <= s.iterations <= 12 * s.n_pcg
    assert pcg.cache.n_far_builds == direct.cache.n_far_builds == 2  # the refresh at 0.003 refactors
    t = one.cache.pcg
    assert (t.n_factor, t.n_pcg) == (c.n_evals, 0)
    assert np.array_equal(c.positions, a.positions)


def test_solver_name_is_checked():
    with pytest.raises(ValueError, match="solver"):
        Simulation(_scene(), solver="gmres")


def test_refresh_rule_counts_exactly():
    """The rent-or-buy rule: a CG solve is tried only while the iterations since the last
    refresh are below ``refresh_iterations``; once they reach it the next evaluation refreshes."""
    sc = _scene(t_inv=1.0)  # one anchor: every refresh comes from the rule or a failed try
    sim = Simulation(sc, solver="pcg", pcg_max_iter=20, pcg_refresh_iterations=25)
    for _ in range(40):
        sim.step()
    s = sim.cache.pcg
    assert s.budget(75) == 25 and PCGSolver(max_iter=20).budget(4800) == 133  # default 3N/36
    log = s.log
    assert log[0] == 0 and log.count(0) == s.n_factor and log.count(-1) == s.n_failed
    assert sum(k for k in log if k > 0) == s.iterations and len([k for k in log if k > 0]) == s.n_pcg
    assert s.n_factor + s.n_pcg == sim.state.n_evals
    since, refreshes_by_rule = 0, 0
    for prev, k in zip(log, log[1:]):
        if k > 0:
            assert since < 25  # tried only under the budget
            since += k
        elif k == -1:
            assert since < 25
        else:  # a refresh: the budget reached, or right after a failed try
            assert since >= 25 or prev == -1
            refreshes_by_rule += since >= 25
            since = 0
    assert refreshes_by_rule >= 2
