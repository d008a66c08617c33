"""Time integrators for dx/dt = f(t, x) (particle positions moved by their velocities).

The paper (Dratler, Schowalter & Hoffman 1997, section 2, after eq. 5) integrates
the particle velocities with the fourth-order Adams–Bashforth scheme of Conte &
de Boor (1980),

    x_{n+1} = x_n + dt/24 (55 f_n - 59 f_{n-1} + 37 f_{n-2} - 9 f_{n-3}),

at a fixed step (1e-3 ordered, 7.8125e-6 disordered; paper section 3). Here:

* ``"ab4"`` — that scheme. **Start-up:** the first three steps after a
  (re)start are classical fourth-order Runge–Kutta steps; each contributes its
  first stage f(t_n, x_n) to the history. RK4's local error is O(dt^5) like
  AB4's, so the global order stays 4 (verified in ``tests/test_integrate.py``).
  The history is restarted (three RK4 steps again) whenever the step size
  changes, e.g. for a shortened final step; AB4 needs equal steps.
* ``"ab2"`` and ``"euler"`` — cheap baselines (AB2 starts with one Heun step).
* ``"adaptive"`` — Bogacki–Shampine 3(2) embedded Runge–Kutta (Bogacki &
  Shampine 1989; the pair used by MATLAB ode23 and scipy's RK23) with first-same-
  as-last reuse (3 new evaluations per accepted step) and two step controls:

  1. local error: max |x_3 - x_2| <= atol (positions, in radii);
  2. gaps: a caller-supplied ``gap_ratio(x_old, x_new, dt)`` = max over near pairs
     of |h_new - h_old| / (gap_fraction * max(h_old, h_floor)) must be <= 1,
     i.e. no gap changes by more than a fraction of itself in one step; a
     caller-supplied ``gap_dt(x, v)`` caps the step *before* trying it, from
     the current approach rates.

  A rejected step is retried with a smaller step (never below ``dt_min``; a
  step at ``dt_min`` is accepted and counted in ``n_forced``). After an
  accepted step the next is grown by at most 5x (error exponent 1/3, safety
  0.9), never beyond ``dt_max``. Large steps while layers slide, small steps
  when a pair nears contact — without the stiffness limit that forces AB4 to
  dt = 7.8125e-6 with the overlap repulsion (the error control also keeps the
  explicit step inside its stability region).

* ``"rosenbrock"`` — the linearly implicit, L-stable, second-order two-stage
  Rosenbrock W-method ROS2 (Verwer, Spee, Blom & Hundsdorfer 1999, SIAM J. Sci.
  Comput. 20, 1456, eq. 2.3 with γ = 1 + 1/√2), adaptive, for the stiff gap
  dynamics of the overlap repulsion (paper eq. 6, τ1 = 1e6):

      W k1 = f(t_n, x_n),  W k2 = f(t_n + h, x_n + h k1) − 2 k1,
      x_{n+1} = x_n + (3/2) h k1 + (1/2) h k2,   W = I − γ h J.

  It is second order for *any* matrix J (the W-method property, Verwer et al.
  §2), so J need only capture the stiffness: the engine passes J = dV/dx with
  the resistance frozen at x_n and only the interparticle-force Jacobian
  differentiated (``sdrepro.forces.pair_force_jacobian``), and solves
  ``(R_VV − γ h J_F) w = ...`` (see ``sdrepro.engine``). With the exact
  Jacobian it is L-stable. Error estimate: the embedded first-order solution
  x_n + h k1 (Verwer et al. §2.2), err = max |x_{n+1} − x_n − h k1| / atol,
  and the same difference for every near gap relative to that gap over
  ``gap_rtol`` (a near-contact gap of ~1e-5 a is below any useful atol); step factor 0.9 err^(−1/2) in [0.2, 5]; the same gap controls as
  ``"adaptive"`` (``gap_ratio`` after the step, ``gap_dt`` before it from the
  linearly implicit velocity k1), meant with a looser ``gap_fraction`` since
  stability no longer limits the step. No history: the state (positions,
  strain, proposed step) holds everything, so a resumed run is bitwise the
  uninterrupted one. Two right-hand-side evaluations (one with the Jacobian)
  per try.

  Measured at N = 25 (2-core machine, ``benchmarks/bench_integrate.py``):
  hard spheres, eta over 1 strain unit vs ``adaptive`` at atol 1e-8 (24.348):
  ``adaptive`` atol 1e-6: -0.06 % at 0.63 strain/s; ``rosenbrock`` atol 1e-4,
  gap_fraction 0.5: -0.27 % at 0.42 strain/s (gap_rtol 0.1), -1.3 % at 1.1
  (gap_rtol 1). The step there is limited by accuracy, not stability, so
  ``adaptive`` is the better choice for disordered runs. Perturbed lattice,
  5 strain units, vs AB4 at dt = 2.5e-4: at 10 1/s ``rosenbrock`` (atol 1e-4)
  9.4 strain/s, eta within 2e-5, against 2.5 for AB4 at dt = 1e-3 and 5.4
  for ``adaptive``; at 0.1 1/s AB4 at dt = 1e-3 is off by +0.37 %,
  ``adaptive`` (atol 1e-6) by -0.01 % at 1.9 strain/s, ``rosenbrock`` by
  +0.08 % (atol 1e-4, 1.3 strain/s) or -0.01 % (atol 1e-5, 0.56 strain/s).

All integrators are pure: state in, state out (:class:`History` is immutable;
arrays are never modified in place), so a run can be checkpointed and resumed
bitwise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

#: Adams–Bashforth 4 coefficients (Conte & de Boor 1980), divide by 24; newest first.
AB4_COEFFS = (55.0, -59.0, 37.0, -9.0)

RHS = Callable[[float, np.ndarray], np.ndarray]


#: :func:`judge_core`'s verdicts: accept, forced (accepted at dt_min despite a failed control), retry
JUDGE_ACCEPT, JUDGE_FORCED, JUDGE_RETRY = 0, 1, 2
#: rejections of one adaptive step before it gives up (RuntimeError)
MAX_TRIES = 60


def judge_core(err: float, gr: float, exponent: float, h: float, dt_min: float):
    """The arithmetic of :func:`_judge_step` (float operations only, so numba compiles this
    same source for the engine's compiled adaptive loop, ``sdrepro.engine._bs_loop_nb``).

    Returns ``(verdict, fac, retry)``: :data:`JUDGE_ACCEPT`, :data:`JUDGE_FORCED` or
    :data:`JUDGE_RETRY`; the step-size factor the errors ask for; the next trial step
    (``h`` unless retry).
    """
    if not (math.isfinite(err) and math.isfinite(gr)):
        err = gr = math.inf
    fac_err = 5.0 if err == 0 else 0.9 * err ** (-exponent)
    fac_gap = 5.0 if gr == 0 else 0.9 / gr
    fac = min(5.0, fac_err, fac_gap)
    if err <= 1.0 and gr <= 1.0:
        return JUDGE_ACCEPT, fac, h
    if h <= dt_min * (1 + 1e-12):
        return JUDGE_FORCED, fac, h
    return JUDGE_RETRY, fac, max(h * max(0.1, min(0.5, fac)), dt_min)


def next_step(h: float, proposal: float, fac: float, dt_min: float, dt_max: float) -> float:
    """The adaptive step proposed after an accepted step ``h`` (growth factor ``fac``, at most
    5x, at least 0.2x); a step shortened by dt_cap (``h < proposal``) says nothing about the
    step size: the proposal is kept. Clipped to [dt_min, dt_max]. Float operations only (numba
    compiles it for ``sdrepro.engine._bs_loop_nb``)."""
    dt_next = proposal if h < proposal else h * max(0.2, fac)
    return min(max(dt_next, dt_min), dt_max)


def _judge_step(name: str, err: float, gr: float, exponent: float, h: float, t: float,
                dt_min: float, rejected: int, max_tries: int):
    """The accept/reject decision shared by the adaptive and rosenbrock steps.

    ``err`` is the scaled local error (accept at <= 1), ``gr`` the gap ratio
    (accept at <= 1), ``exponent`` 1/(order + 1) of the error estimate.
    Returns ``(verdict, fac, rejected, retry)``: verdict "accept", "forced"
    (rejected but already at dt_min) or "retry" (with the next trial step
    ``retry``); ``fac`` the step-size factor the errors ask for (:func:`judge_core`).

    Raises:
        FloatingPointError: a non-finite state at dt_min.
        RuntimeError: more than ``max_tries`` rejections.
    """
    verdict, fac, retry = judge_core(err, gr, exponent, h, dt_min)
    if verdict == JUDGE_ACCEPT:
        return "accept", fac, rejected, None
    if verdict == JUDGE_FORCED:
        if not (math.isfinite(err) and math.isfinite(gr)):
            raise FloatingPointError(
                f"{name} step at dt_min = {dt_min} gives a non-finite state at t = {t}; "
                "lower integrator.dt_min or check the forces")
        return "forced", fac, rejected, None
    rejected += 1
    if rejected > max_tries:
        raise RuntimeError(f"{name} step rejected {rejected} times at t = {t} (dt = {h}); "
                           "raise integrator.dt_min or the tolerance")
    return "retry", fac, rejected, retry


@dataclass(frozen=True)
class History:
    """Multistep / FSAL memory of an integrator.

    Attributes:
        dt: step size the stored derivatives were taken with (0 = empty).
        derivs: past derivatives f_{n-1}, f_{n-2}, ... (newest first) for the
            multistep schemes; (f_n,) = f at the current point for "adaptive".
    """

    dt: float = 0.0
    derivs: tuple = ()

    def shifted(self, add: np.ndarray) -> "History":
        """History with ``add`` added to every stored derivative (Lees–Edwards re-imaging)."""
        return History(self.dt, tuple(d + add for d in self.derivs))


@dataclass(frozen=True)
class StepResult:
    """One accepted step.

    Attributes:
        x: new state.
        t: new time (strain).
        dt: the step taken.
        dt_next: the step the integrator proposes next (adaptive), else ``dt``.
        history: memory for the next step.
        n_evals: right-hand-side evaluations spent (rejected tries included).
        n_rejected: rejected tries.
        n_forced: 1 if the step was accepted at ``dt_min`` despite failing a control.
    """

    x: np.ndarray
    t: float
    dt: float
    dt_next: float
    history: History
    n_evals: int
    n_rejected: int = 0
    n_forced: int = 0


class Integrator:
    """Base class. Subclasses implement :meth:`step`."""

    name = "base"
    order = 0
    adaptive = False

    def step(self, f: RHS, t: float, x: np.ndarray, dt: float, history: History,
             f0: np.ndarray | None = None, **controls) -> StepResult:  # pragma: no cover - abstract
        """Advance from (t, x) by (at most) dt.

        Args:
            f: right-hand side f(t, x) -> dx/dt (same shape as x).
            t, x: current time and state.
            dt: step (fixed schemes) or the trial step (adaptive).
            history: from the previous :class:`StepResult` (``History()`` at a start).
            f0: f(t, x) if the caller already has it (saves one evaluation).
            controls: scheme-specific options (adaptive: see :class:`BogackiShampine`).
        """
        raise NotImplementedError


def _rk4(f, t, x, dt, k1):
    k2 = f(t + 0.5 * dt, x + (0.5 * dt) * k1)
    k3 = f(t + 0.5 * dt, x + (0.5 * dt) * k2)
    k4 = f(t + dt, x + dt * k3)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


class Euler(Integrator):
    """Forward Euler (order 1), a baseline."""

    name = "euler"
    order = 1

    def step(self, f, t, x, dt, history, f0=None, **controls):
        fn = f(t, x) if f0 is None else f0
        return StepResult(x + dt * fn, t + dt, dt, dt, History(), int(f0 is None))


class AdamsBashforth(Integrator):
    """Adams–Bashforth of order 2 or 4; start-up (and restart on a change of dt) by RK steps.

    Order 4: three classical RK4 steps, then AB4 (coefficients 55, -59, 37, -9 over 24).
    Order 2: one Heun step, then AB2 (3/2, -1/2).
    """

    adaptive = False

    def __init__(self, order: int = 4):
        if order not in (2, 4):
            raise ValueError(f"AdamsBashforth order must be 2 or 4, got {order!r}")
        self.order = order
        self.name = f"ab{order}"

    def step(self, f, t, x, dt, history, f0=None, **controls):
        if not dt > 0:
            raise ValueError(f"dt must be > 0, got {dt!r}")
        fn = f(t, x) if f0 is None else f0
        evals = int(f0 is None)
        past = history.derivs if history.dt == dt else ()
        need = self.order - 1
        if len(past) < need:
            if self.order == 4:
                x_new = _rk4(f, t, x, dt, fn)
                evals += 3
            else:
                k2 = f(t + dt, x + dt * fn)
                x_new = x + (0.5 * dt) * (fn + k2)
                evals += 1
        elif self.order == 4:
            c0, c1, c2, c3 = AB4_COEFFS
            x_new = x + (dt / 24.0) * (c0 * fn + c1 * past[0] + c2 * past[1] + c3 * past[2])
        else:
            x_new = x + dt * (1.5 * fn - 0.5 * past[0])
        new_past = ((fn,) + tuple(past))[:need]
        return StepResult(x_new, t + dt, dt, dt, History(dt, new_past), evals)


# Bogacki–Shampine 3(2) tableau (Bogacki & Shampine 1989, Appl. Math. Lett. 2, 321).
_BS_C = (0.0, 0.5, 0.75, 1.0)
_BS_B3 = (2.0 / 9.0, 1.0 / 3.0, 4.0 / 9.0)
_BS_B2 = (7.0 / 24.0, 0.25, 1.0 / 3.0, 0.125)


class BogackiShampine(Integrator):
    """Adaptive embedded RK 3(2) with gap control; see the module docstring.

    Controls (keyword arguments of :meth:`step`):
        atol: absolute position tolerance per step [a] (default 1e-6).
        dt_min, dt_max: bounds on the step [strain].
        dt_cap: the step may not exceed this (to land on a sampling strain);
            the uncapped proposal is kept for the next step.
        gap_dt: callable (x, v) -> largest step allowed by the approach rates
            (or None).
        gap_ratio: callable (x_old, x_new, dt) -> gap change / allowance (or None).
        max_tries: give up (RuntimeError) after this many rejections (default :data:`MAX_TRIES`).
    """

    name = "adaptive"
    order = 3
    adaptive = True

    def step(self, f, t, x, dt, history, f0=None, *, atol=1e-6, dt_min=1e-12, dt_max=math.inf,
             dt_cap=math.inf, gap_dt=None, gap_ratio=None, max_tries=None, **unused):
        if not (atol > 0 and dt_min > 0 and dt_max >= dt_min):
            raise ValueError(f"need atol > 0 and 0 < dt_min <= dt_max; got atol={atol}, "
                             f"dt_min={dt_min}, dt_max={dt_max}")
        max_tries = MAX_TRIES if max_tries is None else max_tries  # read at call time (tunable)
        evals = 0
        if history.derivs:
            # FSAL: f at the current point from the last step (preferred over f0 so that a
            # run resumed from a checkpoint takes bitwise the same steps)
            k1 = history.derivs[0]
        elif f0 is not None:
            k1 = f0
        else:
            k1 = f(t, x)
            evals += 1
        proposal = min(max(dt, dt_min), dt_max)
        if gap_dt is not None:
            proposal = min(proposal, max(gap_dt(x, k1), dt_min))
        rejected = 0
        forced = 0
        while True:
            h = min(proposal, dt_cap)
            k2 = f(t + _BS_C[1] * h, x + (h * 0.5) * k1)
            k3 = f(t + _BS_C[2] * h, x + (h * 0.75) * k2)
            x3 = x + h * (_BS_B3[0] * k1 + _BS_B3[1] * k2 + _BS_B3[2] * k3)
            k4 = f(t + h, x3)
            evals += 3
            x2 = x + h * (_BS_B2[0] * k1 + _BS_B2[1] * k2 + _BS_B2[2] * k3 + _BS_B2[3] * k4)
            err = float(np.max(np.abs(x3 - x2))) / atol if x.size else 0.0
            gr = float(gap_ratio(x, x3, h)) if gap_ratio is not None else 0.0
            verdict, fac, rejected, retry = _judge_step("adaptive", err, gr, 1.0 / 3.0, h, t,
                                                        dt_min, rejected, max_tries)
            if verdict != "retry":
                forced = int(verdict == "forced")
                break
            proposal = retry
        dt_next = next_step(h, proposal, fac, dt_min, dt_max)
        return StepResult(x3, t + h, h, dt_next, History(h, (k4,)), evals, rejected, forced)


#: ROS2 parameter γ = 1 + 1/√2 (Verwer et al. 1999): L-stable, second order.
ROS2_GAMMA = 1.0 + 1.0 / math.sqrt(2.0)
#: largest growth of the step from one accepted ROS2 step to the next
ROS2_MAX_GROWTH = 2.0
#: default tolerance on the embedded error of each near gap relative to that gap (``gap_err``)
ROS2_GAP_RTOL = 0.1


def dense_jac_f(f: RHS, jac: Callable[[float, np.ndarray], np.ndarray], ft=None):
    """``jac_f`` for :class:`Rosenbrock2` from a right-hand side and a dense Jacobian.

    Args:
        f: f(t, x) -> dx/dt (any shape; flattened internally).
        jac: jac(t, x) -> (x.size, x.size) matrix J ≈ ∂f/∂x (any J keeps order 2).
        ft: optional ft(t, x) -> ∂f/∂t (same shape as x); None for autonomous f.

    Returns:
        ``jac_f(t, x) -> (f(t, x), solve, ∂f/∂t or None)`` with ``solve(gh, rhs)`` =
        (I − gh J)⁻¹ rhs.
    """
    def jac_f(t, x):
        fx = f(t, x)
        J = np.asarray(jac(t, x), dtype=float)

        def solve(gh, rhs):
            W = np.eye(J.shape[0]) - gh * J
            return np.linalg.solve(W, np.ravel(rhs)).reshape(np.shape(rhs))

        return fx, solve, (None if ft is None else np.asarray(ft(t, x), dtype=float))

    return jac_f


class Rosenbrock2(Integrator):
    """Adaptive ROS2 Rosenbrock W-method (order 2, L-stable); see the module docstring.

    Controls (keyword arguments of :meth:`step`):
        jac_f: callable (t, x) -> (f(t, x), solve, ft) with solve(gh, rhs) =
            (I − gh J)⁻¹ rhs for the frozen J of this step and ft = ∂f/∂t at
            fixed x (or None for an autonomous f); :func:`dense_jac_f` builds
            one from a dense Jacobian. Without it J = 0 and ft = 0 (the scheme
            is then explicit, Heun's method). Non-autonomous stages (Verwer et
            al. 1999): W k1 = f_n + γ h ft, W k2 = f(t+h, x+h k1) − 2 k1 − γ h ft.
        atol, dt_min, dt_max, dt_cap, gap_dt, gap_ratio, max_tries: as for
            :class:`BogackiShampine`.
        gap_err: callable (x_a, x_b, h) -> max over near pairs of |h_a − h_b| /
            max(h_old, h_floor) between two candidate states at t + h (or None);
            the embedded error of every near gap relative to the gap itself must
            stay below ``gap_rtol`` (default :data:`ROS2_GAP_RTOL`). Near contact the
            gap (~1e-5 a for hard spheres) is below any useful absolute tolerance,
            and the lubrication stresses go as 1/gap, so the gap needs a relative
            control.

    ``f0`` and ``history`` are not used: every step evaluates f(t_n, x_n) with
    its Jacobian, so the result depends only on (t, x, dt).
    """

    name = "rosenbrock"
    order = 2
    adaptive = True

    def step(self, f, t, x, dt, history, f0=None, *, jac_f=None, atol=1e-6, dt_min=1e-12,
             dt_max=math.inf, dt_cap=math.inf, gap_dt=None, gap_ratio=None, gap_err=None,
             gap_rtol=ROS2_GAP_RTOL, max_tries=None, **unused):
        if not (atol > 0 and dt_min > 0 and dt_max >= dt_min):
            raise ValueError(f"need atol > 0 and 0 < dt_min <= dt_max; got atol={atol}, "
                             f"dt_min={dt_min}, dt_max={dt_max}")
        max_tries = MAX_TRIES if max_tries is None else max_tries
        g = ROS2_GAMMA
        if jac_f is None:
            fx, solve, ft = f(t, x), (lambda gh, rhs: rhs), None
        else:
            fx, solve, ft = jac_f(t, x)
        evals = 1
        proposal = min(max(dt, dt_min), dt_max)
        rejected = 0
        forced = 0
        first = True
        while True:
            h = min(proposal, dt_cap)
            k1 = solve(g * h, fx if ft is None else fx + (g * h) * ft)
            if first and gap_dt is not None:
                cap = max(gap_dt(x, k1), dt_min)
                if cap < h:  # the a-priori gap bound from the implicit velocity
                    proposal = cap
                    h = min(proposal, dt_cap)
                    k1 = solve(g * h, fx if ft is None else fx + (g * h) * ft)
            first = False
            f2 = f(t + h, x + h * k1)
            evals += 1
            r2 = f2 - 2.0 * k1
            k2 = solve(g * h, r2 if ft is None else r2 - (g * h) * ft)
            x_new = x + (1.5 * h) * k1 + (0.5 * h) * k2
            x_low = x + h * k1
            err = float(np.max(np.abs(x_new - x_low))) / atol if x.size else 0.0
            if gap_err is not None:
                err = max(err, float(gap_err(x_new, x_low, h)) / gap_rtol)
            gr = float(gap_ratio(x, x_new, h)) if gap_ratio is not None else 0.0
            verdict, fac, rejected, retry = _judge_step("rosenbrock", err, gr, 0.5, h, t,
                                                        dt_min, rejected, max_tries)
            if verdict != "retry":
                forced = int(verdict == "forced")
                break
            proposal = retry
        if rejected:  # no growth right after a rejection (Hairer & Wanner 1996, IV.8)
            fac = min(fac, 1.0)
        dt_next = proposal if h < proposal else h * max(0.2, min(ROS2_MAX_GROWTH, fac))
        dt_next = min(max(dt_next, dt_min), dt_max)
        return StepResult(x_new, t + h, h, dt_next, History(), evals, rejected, forced)


#: Integrators by scene name (``scene.integrator.name``).
INTEGRATORS: dict[str, Integrator] = {
    "ab4": AdamsBashforth(4),
    "ab2": AdamsBashforth(2),
    "euler": Euler(),
    "adaptive": BogackiShampine(),
    "rosenbrock": Rosenbrock2(),
}


def get_integrator(name: str) -> Integrator:
    """The integrator registered under ``name``; ValueError listing the choices otherwise."""
    try:
        return INTEGRATORS[name]
    except KeyError:
        raise ValueError(f"integrator.name: unknown integrator {name!r}; choose one of "
                         f"{sorted(INTEGRATORS)}") from None
