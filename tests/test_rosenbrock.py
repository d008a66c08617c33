"""The "rosenbrock" integrator (ROS2 W-method) and the force Jacobian it uses.

Independent references: scipy's DOP853 at tight tolerances (smooth problems),
closed-form solutions (stiff linear problem, ROS2 stability function), central
finite differences (force Jacobian, Lees–Edwards time derivative), and the
existing ``"adaptive"`` Bogacki–Shampine scheme at a tight tolerance (stiff
two-sphere problem).
"""

import math
import os
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sdrepro.box import LeesEdwardsBox
from sdrepro.engine import EngineCache, SDState, Simulation, initial_state, velocities
from sdrepro.forces import (
    PairForceParams,
    interparticle_forces,
    pair_force_jacobian,
    pair_force_shift_rate_kernel,
    pair_forces,
)
from sdrepro.integrate import ROS2_GAMMA, History, Rosenbrock2, dense_jac_f, get_integrator
from sdrepro.neighbors import pairs_within
from sdrepro.scene import Integrator

from conftest import dense_hard_sphere_scene, make_scene as base_scene, pair_state, run_scene

# The one skip in this module is a platform condition, not a guard for missing code:
# with numba's JIT disabled (``make test-nojit``, NUMBA_DISABLE_JIT=1) the dense N = 9
# Ewald + exact-lubrication run below executes its kernels as pure Python and takes
# minutes. ``make test`` (JIT on) always runs it, so a regression there still fails.
jit_only = pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"),
                              reason="NUMBA_DISABLE_JIT is set: the pure-Python Ewald/two-sphere "
                                     "kernels make this run take minutes; it runs under make test")
ROS = Rosenbrock2()


# ---------------------------------------------------------------------------
# the scheme on plain ODEs
# ---------------------------------------------------------------------------

def _integrate(f, jac_f, x0, T, dt, fixed=True, atol=1.0):
    t, x, n = 0.0, np.array(x0, float), 0
    while t < T - 1e-14:
        res = ROS.step(f, t, x, dt, History(), jac_f=jac_f, atol=atol,
                       dt_min=dt if fixed else 1e-12, dt_max=dt if fixed else 1.0, dt_cap=T - t)
        x, t, n = res.x, res.t, n + 1
        dt = dt if fixed else res.dt_next
    return x, n


def _vdp(t, x):
    return np.array([x[1], -x[0] + 0.3 * (1 - x[0] ** 2) * x[1]])


def _vdp_jac(t, x):
    return np.array([[0.0, 1.0], [-1.0 - 0.6 * x[0] * x[1], 0.3 * (1 - x[0] ** 2)]])


@pytest.mark.parametrize("which", ["exact", "zero", "wrong"])
def test_order_two_for_any_jacobian(which):
    """W-method property (Verwer et al. 1999 §2): order 2 whatever matrix stands for J."""
    jac = {"exact": _vdp_jac, "zero": lambda t, x: np.zeros((2, 2)),
           "wrong": lambda t, x: np.array([[-5.0, 1.0], [0.0, -3.0]])}[which]
    ref = solve_ivp(_vdp, (0, 2), [1.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-13).y[:, -1]
    errs = [np.abs(_integrate(_vdp, dense_jac_f(_vdp, jac), [1.0, 0.0], 2.0, dt)[0] - ref).max()
            for dt in (0.02, 0.01, 0.005)]
    assert math.log2(errs[-2] / errs[-1]) == pytest.approx(2.0, abs=0.25), errs


def test_stability_function_is_l_stable():
    """One step on x' = z x: R(z) = (1 + (1 - 2γ) z + (γ² - 2γ + 1/2) z²)/(1 - γ z)² for ROS2.

    (From the two stages: k1 = z/(1 - γz), k2 = (z(1 + k1) - 2 k1)/(1 - γz), R = 1 + (3k1 + k2)/2.)
    |R| <= 1 on the negative axis and R(-inf) = (γ² - 2γ + 1/2)/γ² = 0 for γ = 1 + 1/√2.
    """
    g = ROS2_GAMMA
    assert g * g - 2 * g + 0.5 == pytest.approx(0.0, abs=1e-15)
    for z in (-0.5, -3.0, -1e3, -1e9):
        res = ROS.step(lambda t, x: z * x, 0.0, np.array([1.0]), 1.0, History(),
                       jac_f=dense_jac_f(lambda t, x: z * x, lambda t, x: np.array([[z]])),
                       atol=1e300, dt_min=1.0, dt_max=1.0)
        exact = (1 + (1 - 2 * g) * z + (g * g - 2 * g + 0.5) * z * z) / (1 - g * z) ** 2
        assert res.x[0] == pytest.approx(exact, rel=1e-12, abs=1e-15)
        assert abs(res.x[0]) <= 1.0
    assert abs(res.x[0]) < 1e-8  # z = -1e9: stiff component annihilated


def test_stiff_nonautonomous_linear_problem_needs_few_steps():
    """x' = λ (x − cos t) − sin t, λ = −1e6, x(0) = 1: exact x = cos t (Prothero–Robinson).

    With the ∂f/∂t term of the non-autonomous ROS2 the steps follow the smooth solution;
    an explicit scheme would need |λ| dt < ~2, i.e. > 5e5 steps.
    """
    lam = -1e6
    f = lambda t, x: lam * (x - np.cos(t)) - np.sin(t)  # noqa: E731
    jf = dense_jac_f(f, lambda t, x: np.array([[lam]]), lambda t, x: np.array([lam * np.sin(t) - np.cos(t)]))
    x, n = _integrate(f, jf, [1.0], 1.0, 0.1, fixed=False, atol=1e-6)
    assert abs(x[0] - math.cos(1.0)) < 1e-5
    assert n < 3000


def test_registered_and_explicit_without_jacobian():
    assert get_integrator("rosenbrock") is not None and get_integrator("rosenbrock").order == 2
    # J = 0: the scheme is Heun's method, x1 = x0 + h/2 (f(x0) + f(x0 + h f(x0)))
    f = lambda t, x: -x * x  # noqa: E731
    res = ROS.step(f, 0.0, np.array([1.0]), 0.1, History(), atol=1e300, dt_min=0.1, dt_max=0.1)
    assert res.x[0] == pytest.approx(1 + 0.05 * (-1 - 0.81), rel=1e-14)


# ---------------------------------------------------------------------------
# force Jacobian
# ---------------------------------------------------------------------------

def _three_particles():
    return np.array([[5.0, 5.0], [7.0005, 5.0003], [6.0, 6.7335]])


def test_force_jacobian_matches_finite_differences_and_is_symmetric():
    p = PairForceParams(tau=47.656, gdot_star=0.6575, tau1=1e3, gdot1_star=1.0)
    x = _three_particles()
    n = len(x)
    i, j = np.triu_indices(n, 1)

    def F(y):
        y = y.reshape(n, 2)
        return pair_forces(n, i, j, y[j] - y[i], p).forces.ravel()

    J = pair_force_jacobian(n, i, j, x[j] - x[i], p)
    e = 1e-7
    fd = np.column_stack([(F(x.ravel() + e * u) - F(x.ravel() - e * u)) / (2 * e) for u in np.eye(2 * n)])
    np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-6 * np.abs(J).max())
    assert np.array_equal(J, J.T)
    assert np.abs(J).max() > 1e3  # the stiff overlap term is really exercised


def test_lees_edwards_force_time_derivative_matches_finite_differences():
    """dF/dt at fixed positions comes only from pairs across the y boundary (image offset)."""
    p = PairForceParams(tau=47.656, gdot_star=0.6575)
    box = LeesEdwardsBox(10.0, 10.0)
    x = np.array([[3.0, 9.2], [1.4, 0.75], [8.0, 5.0]])  # 0-1 interact across the top edge (gap 0.157)
    t0, e = 0.31, 1e-6
    i, j, dr = pairs_within(x, box, t0, p.range_cutoff)
    shift = dr[:, 1] - (x[j, 1] - x[i, 1])
    assert np.count_nonzero(shift) == 1
    out = np.empty((3, 2))
    pair_force_shift_rate_kernel(3, i, j, dr, shift, *p.kernel_constants, out)
    fd = (interparticle_forces(x, box, t0 + e, p).forces - interparticle_forces(x, box, t0 - e, p).forces) / (2 * e)
    np.testing.assert_allclose(out, fd, rtol=1e-6, atol=1e-8)
    assert np.abs(out).max() > 1.0


# ---------------------------------------------------------------------------
# in the engine
# ---------------------------------------------------------------------------

def make_scene(lub="exact", cutoff=4.0, frac=0.1, **kw):
    """conftest's scene factory with this module's defaults: exact lubrication to 4 a, gap fraction 0.1."""
    return base_scene(lub=lub, cutoff=cutoff, gap_fraction=frac, name="test-ros", **kw)


def run(scene, state=None, until=None, integrator="rosenbrock"):
    return run_scene(scene, state, until, integrator=integrator)


def test_measured_order_two_spheres_passing_in_shear():
    """The smooth two-sphere problem of the engine tests (exact hydrodynamics, electrostatics on,
    so the force Jacobian is active), fixed steps, against DOP853 on the same velocity field."""
    T = 4.0
    kw = dict(n=2, phi=0.01, cutoff=6.0, elec=True, gdot_star=6.575, duration=T, sample=T, stresslets=False)
    base = make_scene(**kw)
    h = base.box.hx
    x0 = np.array([[h / 2 - 2.5, h / 2 + 0.6], [h / 2 + 2.5, h / 2 - 0.6]])
    st0 = replace(initial_state(base), positions=x0)
    cache = EngineCache()

    def f(t, y):
        return velocities(base, replace(st0, positions=y.reshape(2, 2), strain=t), cache).U.ravel()

    ref = solve_ivp(f, (0, T), x0.ravel(), method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1].reshape(2, 2)
    errs = []
    for dt in (0.04, 0.02, 0.01):
        sc = make_scene(dt=dt, dt_min=dt, dt_max=dt, atol=1.0, frac=0.99, **kw)
        sim, _ = run(sc, replace(st0, dt_next=dt))
        errs.append(float(np.abs(sc.box.minimum_image(sim.state.positions - ref, T)).max()))
    assert math.log2(errs[-2] / errs[-1]) == pytest.approx(2.0, abs=0.3), errs


def test_stiff_pair_pushed_together_matches_adaptive_reference():
    """Two hard spheres on the compressional axis at gap 1e-4, overlap repulsion τ1 = 1e6 (eq. 6).

    Reference: the Bogacki–Shampine "adaptive" scheme at atol = 1e-9. The pair is pressed
    to a gap ~1.4e-5 (where the repulsion balances the shear), rotates, and separates.
    Measured (this configuration): rosenbrock at atol 1e-5 takes ~1200 steps over 3 strain
    units, adaptive at atol 1e-6 ~440; AB4 at the paper's dt = 7.8125e-6 would take 384 000.
    """
    T = 3.0
    kw = dict(n=2, phi=0.02, overlap=True, duration=T, sample=0.05, stresslets=False, dt=1e-5)
    ref_sc = make_scene(atol=1e-9, frac=0.1, dt_max=0.01, **kw)
    ros_sc = make_scene(atol=1e-5, frac=0.5, dt_max=0.05, **kw)
    st = pair_state(ref_sc, 1e-4)
    a, oa = run(ref_sc, st, integrator="adaptive")
    b, ob = run(ros_sc, st)
    ga, gb = oa["gaps"].series()["min_gap"], ob["gaps"].series()["min_gap"]
    assert gb.min() > 0 and ga.min() > 0
    assert ga.min() < 2e-5  # really pressed into the repulsion's range (1/τ1 = 1e-6 a)
    assert gb.min() == pytest.approx(ga.min(), rel=0.1)  # the contact plateau
    assert gb[-1] > 5e-3 and abs(gb[-1] - ga[-1]) < 2e-3  # separating again (error as the positions')
    np.testing.assert_allclose(b.state.positions, a.state.positions, atol=1e-3)
    assert b.state.step < (T / 7.8125e-6) / 100
    assert b.state.n_forced == 0


def _dense_hard_sphere_scene(n, cutoff, duration):
    sc = dense_hard_sphere_scene(n, cutoff, duration)
    return sc.replace(integrator=Integrator(name="adaptive", dt=1e-4, dt_min=1e-9, dt_max=0.02,
                                            gap_fraction=0.5, atol=1e-4))


@jit_only
def test_random_dense_hard_spheres_no_overlap_small():
    """phi_a = 0.74, gdot* = inf, overlap repulsion, Ewald + exact lubrication, N = 9, 2 strain units."""
    sc = _dense_hard_sphere_scene(9, 3.0, 2.0)
    sim, obs = run(sc)
    g = obs["gaps"].series()
    assert g["min_gap"].min() > 0 and g["n_overlap"].max() == 0
    assert np.all(np.isfinite(obs["viscosity"].series()["eta"]))
    assert sim.state.n_forced == 0 and sim.state.strain == pytest.approx(2.0)


def test_resumed_equals_uninterrupted():
    sc = make_scene(n=4, phi=0.3, init="random", seed=3, far=True, cutoff=3.0, dt=0.002, duration=0.3, sample=0.05,
                    elec=True, gdot_star=6.575, checkpoint=0.1, overlap=True, atol=1e-5, frac=0.5)
    full, _ = run(sc)
    part, _ = run(sc, until=0.15)
    resumed = Simulation(sc, SDState.from_arrays(part.state.to_arrays()), integrator="rosenbrock")
    resumed.run(0.3)
    assert np.array_equal(resumed.state.positions, full.state.positions)
    assert resumed.state.step == full.state.step and full.state.step > 10


@pytest.mark.parametrize("gh", [1e-3, 10.0])  # SPD (Cholesky) and indefinite (LU) modified matrix
def test_w_solver_solves_the_linearised_system(gh):
    """k = (I − gh J)⁻¹ rhs with J = P R_VV⁻¹ Pᵀ J_F, checked against the dense 2N × 2N algebra."""
    from sdrepro.engine import _WSolver

    rng = np.random.default_rng(7)
    n = 4
    a = rng.normal(size=(3 * n, 3 * n))
    rvv = a @ a.T + 3 * n * np.eye(3 * n)
    b = rng.normal(size=(2 * n, 2 * n))
    jf = 5.0 * (b + b.T)  # symmetric, indefinite: large gh makes R_VV − gh Ĵ indefinite
    solver = _WSolver(rvv, jf)
    rhs = rng.normal(size=(n, 2))
    k = solver(gh, rhs)
    P = np.zeros((3 * n, 2 * n))
    for p in range(n):
        P[3 * p, 2 * p] = P[3 * p + 1, 2 * p + 1] = 1.0
    J = P.T @ np.linalg.solve(rvv, P @ jf)
    np.testing.assert_allclose((np.eye(2 * n) - gh * J) @ k.ravel(), rhs.ravel(), rtol=1e-10, atol=1e-10)
    assert solver.n_lu == (1 if gh > 1 else 0)
