"""Tests of sdrepro.integrate: measured order of accuracy against an independent reference.

The model problem: the relative position r of two force-free spheres in the shear
u = (y, 0, 0), with the leading far-field hindrance of the radial relative
velocity (Batchelor & Green 1972: A(r) ~ 5/r^3),

    dr/dt = (y, 0) - A(|r|) (d . E . d) r d,   E_xy = 1/2, d = r/|r|.

It is smooth (|r| > 2 throughout) and stands for "two spheres passing in shear".
The reference solution is scipy's DOP853 at rtol = atol = 1e-13 (independent code).
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sdrepro.integrate import (
    AB4_COEFFS,
    INTEGRATORS,
    History,
    get_integrator,
)

X0 = np.array([[-6.0, 1.2]])
T_END = 4.0


def rhs(t, x):
    x = np.asarray(x).reshape(-1, 2)
    r = np.linalg.norm(x, axis=1, keepdims=True)
    d = x / r
    dEd = d[:, :1] * d[:, 1:]  # d.E.d with E_xy = E_yx = 1/2
    a = 5.0 / r**3
    v = np.column_stack([x[:, 1], np.zeros(len(x))])
    return v - a * dEd * r * d


@pytest.fixture(scope="module")
def reference():
    sol = solve_ivp(lambda t, y: rhs(t, y).ravel(), (0, T_END), X0.ravel(), method="DOP853",
                    rtol=1e-13, atol=1e-13)
    assert sol.success
    return sol.y[:, -1].reshape(X0.shape)


def run(name, dt, **controls):
    integ = get_integrator(name)
    t, x, hist = 0.0, X0.copy(), History()
    n = int(round(T_END / dt))
    evals = 0
    for _ in range(n):
        res = integ.step(rhs, t, x, dt, hist, **controls)
        t, x, hist = res.t, res.x, res.history
        evals += res.n_evals
    assert t == pytest.approx(T_END, abs=1e-9)
    return x, evals


@pytest.mark.parametrize("name,expected", [("euler", 1), ("ab2", 2), ("ab4", 4)])
def test_order_of_accuracy(reference, name, expected):
    dts = [0.04, 0.02, 0.01]
    errs = [np.abs(run(name, dt)[0] - reference).max() for dt in dts]
    orders = [math.log2(errs[k] / errs[k + 1]) for k in range(len(errs) - 1)]
    assert orders[-1] == pytest.approx(expected, abs=0.3), (errs, orders)


def test_adaptive_method_is_third_order_at_fixed_step(reference):
    # dt_min = dt_max pins the step: Bogacki–Shampine's 3rd-order solution
    errs = []
    for dt in (0.08, 0.04, 0.02):
        x, _ = run("adaptive", dt, dt_min=dt, dt_max=dt, atol=1e-30)
        errs.append(np.abs(x - reference).max())
    order = math.log2(errs[1] / errs[2])
    assert order == pytest.approx(3.0, abs=0.3), errs


def test_adaptive_meets_tolerance(reference):
    integ = get_integrator("adaptive")
    errs = []
    for atol in (1e-6, 1e-9):
        t, x, hist, dt = 0.0, X0.copy(), History(), 1e-3
        while t < T_END:
            res = integ.step(rhs, t, x, dt, hist, atol=atol, dt_min=1e-8, dt_max=1.0, dt_cap=T_END - t)
            t, x, hist, dt = res.t, res.x, res.history, res.dt_next
        assert t == pytest.approx(T_END, abs=1e-12)
        errs.append(np.abs(x - reference).max())
    # global error tracks the tolerance (a few hundred steps of local error each)
    assert errs[0] < 1e-4 and errs[1] < 1e-7
    assert errs[1] < errs[0] / 100


def test_ab4_coefficients_are_conte_de_boor():
    # AB4 integrates polynomials of degree <= 3 exactly: sum b_k (-k)^m = 24/(m+1)
    for m in range(4):
        s = sum(b * (-k) ** m for k, b in enumerate(AB4_COEFFS))
        assert s == pytest.approx(24.0 / (m + 1))


def test_ab4_restarts_when_step_changes():
    integ = INTEGRATORS["ab4"]
    calls = []

    def f(t, x):
        calls.append(t)
        return np.ones_like(x)

    hist = History()
    x = np.zeros(1)
    for _ in range(4):
        res = integ.step(f, 0.0, x, 0.1, hist)
        hist = res.history
    assert len(hist.derivs) == 3 and res.n_evals == 1  # 4th step is AB4: one evaluation
    res = integ.step(f, 0.0, x, 0.05, hist)
    assert res.n_evals == 4  # changed step: RK4 restart


def test_gap_controls_shorten_the_step():
    integ = INTEGRATORS["adaptive"]
    res_free = integ.step(rhs, 0.0, X0, 0.5, History(), atol=1.0, dt_max=0.5)
    assert res_free.dt == 0.5
    res = integ.step(rhs, 0.0, X0, 0.5, History(), atol=1.0, dt_max=0.5, gap_dt=lambda x, v: 0.01)
    assert res.dt == pytest.approx(0.01)
    # a posteriori: reject while the "gap change" exceeds its allowance (ratio grows with dt)
    res = integ.step(rhs, 0.0, X0, 0.5, History(), atol=1.0, dt_max=0.5,
                     gap_ratio=lambda a, b, dt: float(np.abs(b - a).max()) / 0.05)
    assert np.abs(res.x - X0).max() <= 0.05 and res.n_rejected >= 1


def test_unknown_integrator():
    with pytest.raises(ValueError, match="integrator.name"):
        get_integrator("rk99")
