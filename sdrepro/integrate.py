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

All integrators are pure: state in, state out (:class:`History` is immutable;
arrays are never modified in place), so a run can be checkpointed and resumed
bitwise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

#: Adams–Bashforth 4 coefficients (Conte & de Boor 1980), divide by 24; newest first.
AB4_COEFFS = (55.0, -59.0, 37.0, -9.0)

RHS = Callable[[float, np.ndarray], np.ndarray]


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
        max_tries: give up (RuntimeError) after this many rejections (default 60).
    """

    name = "adaptive"
    order = 3
    adaptive = True

    def step(self, f, t, x, dt, history, f0=None, *, atol=1e-6, dt_min=1e-12, dt_max=math.inf,
             dt_cap=math.inf, gap_dt=None, gap_ratio=None, max_tries=60, **unused):
        if not (atol > 0 and dt_min > 0 and dt_max >= dt_min):
            raise ValueError(f"need atol > 0 and 0 < dt_min <= dt_max; got atol={atol}, "
                             f"dt_min={dt_min}, dt_max={dt_max}")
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
            if not (math.isfinite(err) and math.isfinite(gr)):
                err = gr = math.inf
            fac_err = 5.0 if err == 0 else 0.9 * err ** (-1.0 / 3.0)
            fac_gap = 5.0 if gr == 0 else 0.9 / gr
            fac = min(5.0, fac_err, fac_gap)
            if err <= 1.0 and gr <= 1.0:
                break
            if h <= dt_min * (1 + 1e-12):
                if not math.isfinite(err):
                    raise FloatingPointError(
                        f"adaptive step at dt_min = {dt_min} gives a non-finite state at t = {t}; "
                        "lower integrator.dt_min or check the forces")
                forced = 1
                break
            rejected += 1
            if rejected > max_tries:
                raise RuntimeError(f"adaptive step rejected {rejected} times at t = {t} (dt = {h}); "
                                   "raise integrator.dt_min or the tolerance")
            proposal = max(h * max(0.1, min(0.5, fac)), dt_min)
        # a step shortened by dt_cap says nothing about the step size: keep the proposal
        dt_next = proposal if h < proposal else h * max(0.2, fac)
        dt_next = min(max(dt_next, dt_min), dt_max)
        return StepResult(x3, t + h, h, dt_next, History(h, (k4,)), evals, rejected, forced)


#: Integrators by scene name (``scene.integrator.name``).
INTEGRATORS: dict[str, Integrator] = {
    "ab4": AdamsBashforth(4),
    "ab2": AdamsBashforth(2),
    "euler": Euler(),
    "adaptive": BogackiShampine(),
}


def get_integrator(name: str) -> Integrator:
    """The integrator registered under ``name``; ValueError listing the choices otherwise."""
    try:
        return INTEGRATORS[name]
    except KeyError:
        raise ValueError(f"integrator.name: unknown integrator {name!r}; choose one of "
                         f"{sorted(INTEGRATORS)}") from None
