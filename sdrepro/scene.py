"""Scenes: what one simulation run computes, declared, typed and validated.

A scene is a frozen :class:`Scene` built from a TOML file (:func:`load_scene`)
or from a nested ``dict`` (:meth:`Scene.from_dict`); both go through the same
checks, and :meth:`Scene.to_dict` gives back a dict that rebuilds an equal
scene. Every problem raises :class:`SceneError` (a ``ValueError``) whose message
starts with the dotted path of the offending field and says how to fix it.

TOML layout (every table and key is listed in ``_SCHEMA`` below)::

    name = "ordered-n25"
    duration = 500.0          # [strain]
    equilibration = 2.0       # [strain], T_e: summary averages use t >= T_e
    equilibration = 0.0       # [strain], T_e of the summary averages
    sample_every = 0.1        # [strain]
    checkpoint_every = 10.0   # [strain]
    observers = ["positions", "velocities", "viscosity", "gaps", "steps"]

    [particles]
    n = 25
    phi_a = 0.74
    init = "lattice"          # lattice | random | file | run
    seed = 1                  # required for init = "random"
    path = "..."              # required for init = "file" | "run"

    [flow]
    shear_rate = 10.0         # [1/s]; or gdot_star = 6.575; or gdot_star = "inf"

    [effects]
    stresslets = true         # only with the "viscosity" observer (default: follows it)
    [effects.far_field]       # absent, or kind = "none": no M_inf is ever built
    kind = "ewald"
    t_inv = 0.1
    # xi_cell_factor = 3.0    # Ewald splitting lambda = xi_cell_factor / h [1/a]
    [effects.lubrication]     # absent, or form = "none": no pair resistance
    form = "exact"            # exact | lubrication | singular
    cutoff = 4.0
    # min_gap = 1e-12         # gap floor [a]: closer pairs are evaluated at r = 2 + min_gap
    [effects.electrostatic]   # eq. (6) first term; kind = "none" / enabled = false: off
    tau = 47.656
    [effects.overlap_repulsion]   # eq. (6) second term
    tau1 = 1e6
    gdot1_star = 1.0

    [integrator]
    name = "ab4"              # ab4 | adaptive (| ab2 | euler baselines)
    dt = 1e-3                 # [strain]; adaptive: the first trial step
    # adaptive only: dt_min, dt_max [strain], gap_fraction [-], atol [a]
    # solver = "direct"       # direct | pcg (far field + exact lubrication, large N)

An effect that is absent, or switched off with ``kind = "none"`` or
``enabled = false`` (the same two switches in every effect table; lubrication
also ``form = "none"``), is ``None`` on the scene and is not computed at all
(issue 5 item 1); the other keys of a switched-off table are ignored.

Every problem of a scene is reported at once: :class:`SceneErrors` (a
:class:`SceneError`) lists them all when there are several. What the engine
cannot run although the scene is well formed (a memory need, an ignored
option, an indefinite resistance) is checked by :func:`sdrepro.driver.check_runnable`
before a run and by ``sdrepro validate``.

Units: SD units of the package (lengths by a, time by 1/gdot = strain); only
``flow.shear_rate`` is dimensional [1/s], converted with the paper's
gdot* = 0.6575 gdot [s] (paper section 2, :func:`sdrepro.parameters.paper_values`).
"""
from __future__ import annotations

import difflib
import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any, Mapping

from sdrepro import parameters

__all__ = [
    "SceneError",
    "SceneErrors",
    "Particles",
    "Flow",
    "FarField",
    "Lubrication",
    "Electrostatic",
    "OverlapRepulsion",
    "Integrator",
    "Scene",
    "load_scene",
    "parse_overrides",
    "check_no_overlap",
    "INIT_KINDS",
    "INTEGRATOR_NAMES",
    "OBSERVER_NAMES",
]

#: Initial configurations (issue 5 item 1): square lattice of spacing R0,
#: random non-overlapping (seeded), positions from a file, final state of a run.
INIT_KINDS = ("lattice", "random", "file", "run")
#: Integrators known to the engine (``sdrepro.integrate.INTEGRATORS``).
INTEGRATOR_NAMES = ("ab4", "adaptive", "rosenbrock", "ab2", "euler")
#: The stepping solve of R_VV V = b (``sdrepro.engine.Simulation``'s ``solver``).
SOLVER_NAMES = ("direct", "pcg")
#: Observers a scene may declare (``sdrepro.observers.OBSERVERS``).
OBSERVER_NAMES = ("positions", "velocities", "viscosity", "gaps", "steps")
FAR_FIELD_KINDS = ("ewald", "none")
LUBRICATION_FORMS = ("exact", "lubrication", "singular", "none")
#: ``kind`` of the other effect tables: a name of the model, or "none" (the effect is off).
#: Every effect is switched off the same way: ``kind = "none"`` or ``enabled = false``.
LUBRICATION_KINDS = ("two_sphere", "none")
ELECTROSTATIC_KINDS = ("double_layer", "none")
OVERLAP_KINDS = ("exponential", "none")


class SceneError(ValueError):
    """A scene field is missing, mistyped or non-physical.

    The message starts with the dotted field path (e.g.
    ``effects.overlap_repulsion.tau1``) and ends with the fix.
    """

    def __init__(self, path: str, problem: str, fix: str):
        self.path = path
        self.problem = problem
        self.fix = fix
        super().__init__(f"{path}: {problem}; {fix}")

    def __reduce__(self):  # picklable (it crosses a process pool)
        return (type(self), (self.path, self.problem, self.fix))


class SceneErrors(SceneError):
    """Several scene problems found at once (every one names its field and its fix).

    Attributes:
        errors: the :class:`SceneError` s, in the order found. ``path``,
            ``problem`` and ``fix`` are the first one's; the message lists all.
    """

    def __init__(self, errors):
        flat: list[SceneError] = []
        for e in errors:
            flat.extend(e.errors if isinstance(e, SceneErrors) else [e])
        self.errors = flat
        first = flat[0]
        ValueError.__init__(self, f"{len(flat)} problems:\n" + "\n".join(f"  {e}" for e in flat))
        self.path, self.problem, self.fix = first.path, first.problem, first.fix

    def __reduce__(self):
        return (type(self), (self.errors,))

    @staticmethod
    def raise_if_any(errors) -> None:
        """Raise nothing (empty), the one error, or a :class:`SceneErrors` of them all."""
        errors = list(errors)
        if len(errors) == 1 and not isinstance(errors[0], SceneErrors):
            raise errors[0]
        if errors:
            raise SceneErrors(errors)


class _Collect:
    """Runs independent checks and keeps every SceneError (``with errs: ...`` per check)."""

    def __init__(self):
        self.errors: list[SceneError] = []

    def __enter__(self):
        return self

    def __exit__(self, kind, exc, tb):
        if isinstance(exc, SceneErrors):
            self.errors.extend(exc.errors)
            return True
        if isinstance(exc, SceneError):
            self.errors.append(exc)
            return True
        return False

    def raise_if_any(self) -> None:
        SceneErrors.raise_if_any(self.errors)


# ---------------------------------------------------------------------------
# field checkers
# ---------------------------------------------------------------------------


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _float(path: str, value, *, positive=False, nonnegative=False, allow_inf=False) -> float:
    if not _is_number(value):
        raise SceneError(path, f"expected a number, got {value!r} ({type(value).__name__})",
                         "write a plain number such as 1.0")
    value = float(value)
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise SceneError(path, f"expected a finite number, got {value!r}", "write a finite number")
    if positive and not value > 0:
        raise SceneError(path, f"must be > 0, got {value!r}", "give a positive value")
    if nonnegative and value < 0:
        raise SceneError(path, f"must be >= 0, got {value!r}", "give a non-negative value")
    return value


def _int(path: str, value, *, positive=False) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise SceneError(path, f"expected an integer, got {value!r} ({type(value).__name__})",
                         "write a whole number without a decimal point, e.g. 25")
    if positive and value <= 0:
        raise SceneError(path, f"must be a positive integer, got {value!r}", "give an integer >= 1")
    return int(value)


def _str(path: str, value) -> str:
    if not isinstance(value, str):
        raise SceneError(path, f"expected a string, got {value!r} ({type(value).__name__})",
                         'write it in quotes, e.g. "lattice"')
    return value


def _choice(path: str, value, choices) -> str:
    value = _str(path, value)
    if value not in choices:
        hint = difflib.get_close_matches(value, choices, n=1)
        did = f"did you mean {hint[0]!r}? " if hint else ""
        raise SceneError(path, f"unknown value {value!r}",
                         f"{did}choose one of {', '.join(map(repr, choices))}")
    return value


def _bool(path: str, value) -> bool:
    if not isinstance(value, bool):
        raise SceneError(path, f"expected true or false, got {value!r}",
                         "write true or false (TOML booleans, lower case)")
    return value


def _gdot_star(path: str, value) -> float:
    """gdot* as a number > 0 or the string "inf" (hard spheres, paper section 3)."""
    if isinstance(value, str):
        if value.strip().lower() in ("inf", "infinity", "+inf"):
            return math.inf
        raise SceneError(path, f"expected a positive number or \"inf\", got {value!r}",
                         'write e.g. 6.575, or "inf" for hard spheres')
    return _float(path, value, positive=True, allow_inf=True)


def _json_float(value: float):
    """Floats for JSON/TOML dumps: infinity as the string "inf" (round-trips)."""
    return "inf" if value == math.inf else value


# ---------------------------------------------------------------------------
# scene parts
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Particles:
    """The particles and their initial configuration.

    Attributes:
        n: number of particles N in the cell [-], >= 1.
        phi_a: areal fraction N pi a^2 / h^2 [-], in (0, pi/(2 sqrt 3)] = (0, 0.9069].
        init: "lattice" (square lattice of spacing R0 = (pi/phi_a)^(1/2), which
            fills the cell exactly, so N must be a perfect square), "random"
            (random non-overlapping, needs ``seed``), "file" (an ``.npz`` or text
            file of (N, 2) positions [a], needs ``path``) or "run" (the final
            state of another run's output directory, needs ``path``).
        seed: integer seed of ``numpy.random.default_rng`` for "random".
        path: file or run directory for "file"/"run"; relative paths in a TOML
            file are resolved against the directory of that file.
    """

    n: int = 25
    phi_a: float = parameters.PAPER_PHI_A
    init: str = "lattice"
    seed: int | None = None
    path: str | None = None

    def __post_init__(self):
        p = "particles"
        errs = _Collect()
        with errs:
            _int(f"{p}.n", self.n, positive=True)
        with errs:
            phi = _float(f"{p}.phi_a", self.phi_a)
            if not 0.0 < phi <= parameters.PHI_A_MAX:
                raise SceneError(f"{p}.phi_a",
                                 f"must be in (0, {parameters.PHI_A_MAX:.4f}], got {phi!r}",
                                 "0.9069 is hexagonal close packing of a monolayer; "
                                 "the paper uses 0.74")
            object.__setattr__(self, "phi_a", phi)
        with errs:
            _choice(f"{p}.init", self.init, INIT_KINDS)
        errs.raise_if_any()
        if self.seed is not None:
            _int(f"{p}.seed", self.seed)
            if self.seed < 0:
                raise SceneError(f"{p}.seed", f"must be >= 0, got {self.seed}",
                                 "give a non-negative integer")
        if self.path is not None:
            _str(f"{p}.path", self.path)
        if self.init == "random" and self.seed is None:
            raise SceneError(f"{p}.seed", "init = \"random\" needs a seed",
                             "add e.g. seed = 1 to [particles] (runs must be reproducible)")
        if self.init in ("file", "run") and not self.path:
            raise SceneError(f"{p}.path", f"init = {self.init!r} needs a path",
                             "add path = \"...\" (a positions file or a run directory)")
        if self.init == "lattice":
            m = math.isqrt(self.n)
            if m * m != self.n:
                raise SceneError(f"{p}.n",
                                 f"init = \"lattice\" needs a perfect square N, got {self.n}",
                                 f"use N = {m * m} or {(m + 1) ** 2}, or another init")

    @property
    def cell_size(self) -> float:
        """h = (N pi / phi_a)^(1/2) [a], side of the square cell."""
        return parameters.cell_size(self.n, self.phi_a)


@dataclass(frozen=True)
class Flow:
    """The imposed simple shear u = (y, 0, 0) and its strength.

    Attributes:
        shear_rate: dimensional shear rate gdot [1/s], or None when the scene
            gives ``gdot_star`` directly.
        gdot_star: dimensionless shear rate gdot* = 6 pi eta_s a^2 gdot /
            (2 pi eps eps0 psi0^2) [-] of eq. (6) (paper section 2). When built
            from ``shear_rate`` it is 0.6575 * shear_rate (the paper's value);
            ``math.inf`` means hard spheres (the electrostatic term vanishes).
    """

    shear_rate: float | None = None
    gdot_star: float | None = None

    def __post_init__(self):
        if self.shear_rate is None and self.gdot_star is None:
            raise SceneError("flow", "neither shear_rate nor gdot_star is given",
                             "add shear_rate = 10.0 (1/s) or gdot_star = 6.575 "
                             "(or \"inf\") to [flow]")
        if self.shear_rate is not None:
            rate = _float("flow.shear_rate", self.shear_rate)
            if not rate > 0:
                raise SceneError("flow.shear_rate", f"must be > 0 [1/s], got {rate!r}",
                                 "give a positive shear rate; the flow direction is fixed "
                                 "by u = (y, 0, 0)")
            object.__setattr__(self, "shear_rate", rate)
            resolved = parameters.paper_values().gdot_star_per_gdot * rate
            if self.gdot_star is not None:
                given = _gdot_star("flow.gdot_star", self.gdot_star)
                if not math.isclose(given, resolved, rel_tol=1e-12):
                    raise SceneError("flow",
                                     f"shear_rate = {rate} 1/s gives gdot_star = {resolved}, "
                                     f"but gdot_star = {given} is also given",
                                     "give only one of shear_rate and gdot_star")
            object.__setattr__(self, "gdot_star", resolved)
        else:
            object.__setattr__(self, "gdot_star", _gdot_star("flow.gdot_star", self.gdot_star))

    @property
    def hard_spheres(self) -> bool:
        """True for gdot* = inf (paper section 3: non-Brownian hard spheres)."""
        return self.gdot_star == math.inf


@dataclass(frozen=True)
class FarField:
    """Far-field hydrodynamics (M_inf by Ewald sums, paper section 2).

    Attributes:
        kind: "ewald" (the only far field; "none" in a file means no far field).
        t_inv: strain interval T_inv between rebuilds of (M_inf)^-1 [strain];
            the paper uses 0.1 (section 3).
        tol: Ewald truncation tolerance [-] passed to ``far_field.mobility``.
        z_cell_factor: z-period as a multiple of h (paper section 2: 100).
        xi_cell_factor: the Ewald splitting parameter in units of 1/h [-]:
            λ = xi_cell_factor / sqrt(h_x h_y) [1/a] (``far_field.mobility``'s ``xi``).
            None (the default, and what a given ``far_field.XI_CELL_FACTOR`` = 3
            becomes) is that default. Accepted from ``far_field.XI_CELL_FACTOR_MIN``
            (0.25, cost) up to λ = ``far_field.XI_MAX`` (0.6/a, checked against the
            scene's cell: 6.2 at N = 25, phi_a = 0.74), where M_inf does not depend on
            it to ``tol``. Not stated by the paper; a numerical knob of the Ewald sum
            only (cost, not physics).
    """

    kind: str = "ewald"
    t_inv: float = 0.1
    tol: float = 1e-10
    z_cell_factor: float = 100.0
    xi_cell_factor: float | None = None

    def __post_init__(self):
        p = "effects.far_field"
        _choice(f"{p}.kind", self.kind, ("ewald",))
        object.__setattr__(self, "t_inv", _float(f"{p}.t_inv", self.t_inv, positive=True))
        object.__setattr__(self, "tol", _float(f"{p}.tol", self.tol, positive=True))
        if self.tol >= 1e-2:
            raise SceneError(f"{p}.tol", f"{self.tol} is too loose for an Ewald sum",
                             "use e.g. 1e-10")
        object.__setattr__(self, "z_cell_factor",
                           _float(f"{p}.z_cell_factor", self.z_cell_factor, positive=True))
        if self.xi_cell_factor is not None:
            from sdrepro.hydro.far_field import XI_CELL_FACTOR, XI_CELL_FACTOR_MIN

            factor = _float(f"{p}.xi_cell_factor", self.xi_cell_factor)
            if not factor >= XI_CELL_FACTOR_MIN:
                raise SceneError(f"{p}.xi_cell_factor",
                                 f"{factor} is below {XI_CELL_FACTOR_MIN}: the real-space cutoff "
                                 "grows as 1/xi_cell_factor, a far-field build costs tens of "
                                 "times the default's",
                                 f"use a value >= {XI_CELL_FACTOR_MIN}, or leave it out "
                                 f"(default {XI_CELL_FACTOR})")
            # the default given explicitly is the default: same canonical scene, same hash
            object.__setattr__(self, "xi_cell_factor", None if factor == XI_CELL_FACTOR else factor)

    def splitting(self, hx: float, hy: float) -> float | None:
        """``far_field.mobility``'s ``xi``: λ [1/a] for a cell h_x x h_y [a], None for the default."""
        if self.xi_cell_factor is None:
            return None
        return self.xi_cell_factor / math.sqrt(hx * hy)


@dataclass(frozen=True)
class Lubrication:
    """Pairwise near field R2B - R2B_inf (paper section 2; docs/theory.md section 5).

    Attributes:
        form: "exact" two-sphere functions, their "lubrication" asymptotic
            forms, or "singular" (only the 1/xi and ln(1/xi) parts, shifted to
            vanish at the cutoff; positive definite for dense scenes without
            far field). See ``sdrepro.hydro.resistance`` for what each form
            means with and without the far field.
        cutoff: centre distance r_c [a] beyond which a pair is not corrected, > 2.
        min_gap: gap floor [a]: a pair closer than r = 2 + min_gap (touching or
            overlapping) is evaluated at r = 2 + min_gap, in every form and solve
            path, and counted (``EngineCache.n_floored``). None (the default, and
            what a given ``two_sphere.MIN_GAP`` = 1e-12 becomes) is that default;
            accepted from MIN_GAP up to below cutoff - 2. A numerical regulariser of
            contact, not in the paper.
    """

    form: str = "exact"
    cutoff: float = 4.0
    min_gap: float | None = None

    def __post_init__(self):
        p = "effects.lubrication"
        _choice(f"{p}.form", self.form, LUBRICATION_FORMS[:-1])
        cutoff = _float(f"{p}.cutoff", self.cutoff)
        if not cutoff > 2.0:
            raise SceneError(f"{p}.cutoff", f"must exceed the contact distance 2 [a], got {cutoff}",
                             "use e.g. 4.0 (Townsend's r_c = 4a)")
        object.__setattr__(self, "cutoff", cutoff)
        if self.min_gap is not None:
            from sdrepro.hydro.two_sphere import MIN_GAP

            floor = _float(f"{p}.min_gap", self.min_gap)
            if not MIN_GAP <= floor < cutoff - 2.0:
                raise SceneError(f"{p}.min_gap",
                                 f"{floor} is outside [{MIN_GAP:g}, cutoff - 2 = {cutoff - 2.0:g}): "
                                 "below MIN_GAP the contact resistance is not positive definite "
                                 "in double precision, at cutoff - 2 every corrected pair is floored",
                                 f"use e.g. 1e-9 [a], or leave it out (default {MIN_GAP:g})")
            # the default given explicitly is the default: same canonical scene, same hash
            object.__setattr__(self, "min_gap", None if floor == MIN_GAP else floor)

    @property
    def gap_floor(self) -> float:
        """The gap floor in force [a]: ``min_gap``, or ``two_sphere.MIN_GAP`` by default."""
        if self.min_gap is not None:
            return self.min_gap
        from sdrepro.hydro.two_sphere import MIN_GAP

        return MIN_GAP


@dataclass(frozen=True)
class Electrostatic:
    """Double-layer repulsion, eq. (6) first term: (tau/gdot*) e^{-tau h}/(1+e^{-tau h}).

    Attributes:
        tau: a*kappa [-], > 0 (paper: 47.656).
        gdot_star: dimensionless shear rate of eq. (6) [-]; always equals the
            scene's ``flow.gdot_star`` (filled in from it).
    """

    tau: float = parameters.PAPER_TAU
    gdot_star: float | None = None

    def __post_init__(self):
        p = "effects.electrostatic"
        object.__setattr__(self, "tau", _float(f"{p}.tau", self.tau, positive=True))
        if self.gdot_star is not None:
            object.__setattr__(self, "gdot_star", _gdot_star(f"{p}.gdot_star", self.gdot_star))


@dataclass(frozen=True)
class OverlapRepulsion:
    """Short-range overlap repulsion, eq. (6) second term (paper: tau1 = 1e6, gdot1* = 1).

    Attributes:
        tau1: decay constant [-], > 0.
        gdot1_star: strength divisor [-], > 0.
    """

    tau1: float = parameters.PAPER_TAU1
    gdot1_star: float = parameters.PAPER_GDOT1_STAR

    def __post_init__(self):
        p = "effects.overlap_repulsion"
        object.__setattr__(self, "tau1", _float(f"{p}.tau1", self.tau1, positive=True))
        object.__setattr__(self, "gdot1_star", _float(f"{p}.gdot1_star", self.gdot1_star,
                                                      positive=True))


@dataclass(frozen=True)
class Integrator:
    """Time integrator (``sdrepro.integrate.INTEGRATORS``).

    Attributes:
        name: "ab4" (4th-order Adams-Bashforth, Conte & de Boor 1980, as the
            paper) or "adaptive".
        dt: time step [strain] (ab4), or the initial step (adaptive); > 0.
            The paper uses 1e-3 ordered and 7.8125e-6 disordered (section 3).
        dt_min: smallest step the adaptive scheme may take [strain].
        dt_max: largest step the adaptive scheme may take [strain].
        gap_fraction: adaptive scheme: bound on the per-step change of every
            near gap as a fraction of that gap [-], in (0, 1).
        atol: adaptive scheme: local error tolerance on positions per step [a].
        solver: the stepping solve of the kinematic system R_VV V = b: "direct" (a
            Cholesky factorisation every evaluation; bitwise resumable; the default) or
            "pcg" (conjugate gradients preconditioned by an earlier evaluation's factor,
            ``sdrepro.engine.PCGSolver``: for large N, where the factorisation is the step;
            agrees with "direct" to the solver's tolerance, not bitwise, and a resumed run
            is not bitwise the uninterrupted one). "pcg" needs the Ewald far field with
            exact lubrication, the scenes whose solve it replaces.

    "rosenbrock" is the adaptive ROS2 W-method with the pair-force Jacobian
    treated implicitly (``sdrepro.integrate``); it uses the same controls.
    "ab2" and "euler" are low-order baselines of ``sdrepro.integrate``.
    """

    name: str = "ab4"
    dt: float = 1e-3
    dt_min: float = 1e-9
    dt_max: float = 1e-2
    gap_fraction: float = 0.1
    atol: float = 1e-6
    solver: str = "direct"

    def __post_init__(self):
        p = "integrator"
        errs = _Collect()
        with errs:
            object.__setattr__(self, "atol", _float(f"{p}.atol", self.atol, positive=True))
        with errs:
            _choice(f"{p}.name", self.name, INTEGRATOR_NAMES)
        with errs:
            _choice(f"{p}.solver", self.solver, SOLVER_NAMES)
        for name in ("dt", "dt_min", "dt_max"):
            with errs:
                object.__setattr__(self, name, _float(f"{p}.{name}", getattr(self, name),
                                                      positive=True))
        with errs:
            frac = _float(f"{p}.gap_fraction", self.gap_fraction)
            if not 0.0 < frac < 1.0:
                raise SceneError(f"{p}.gap_fraction", f"must be in (0, 1), got {frac}",
                                 "use e.g. 0.1")
            object.__setattr__(self, "gap_fraction", frac)
        errs.raise_if_any()
        if self.name in ("adaptive", "rosenbrock"):
            if self.dt_min > self.dt_max:
                raise SceneError(f"{p}.dt_min",
                                 f"dt_min = {self.dt_min} exceeds dt_max = {self.dt_max}",
                                 "make dt_min <= dt <= dt_max")
            if not self.dt_min <= self.dt <= self.dt_max:
                raise SceneError(f"{p}.dt", f"initial dt = {self.dt} is outside [dt_min, dt_max] = "
                                 f"[{self.dt_min}, {self.dt_max}]", "make dt_min <= dt <= dt_max")


@dataclass(frozen=True)
class Scene:
    """One simulation run, fully declared (issue 5 item 1).

    Attributes:
        name: label used in outputs.
        particles: particles and initial configuration.
        flow: imposed shear, with ``gdot_star`` always resolved.
        far_field: far-field hydrodynamics, or None (no M_inf is built).
        lubrication: pairwise near field, or None (no pair resistance).
        electrostatic: eq. (6) first term, or None. Its ``gdot_star`` is filled
            from ``flow``; with gdot* = inf it is zero and may be left out.
        overlap_repulsion: eq. (6) second term, or None.
        stresslets: compute stresslets (eq. 8) at the sampling strains; true
            exactly when the "viscosity" observer is declared. None (the
            default, in Python as in TOML) follows the observers.
        integrator: time integrator and step.
        duration: length of the run [strain], > 0, counted from the strain of
            the initial state (0, or a continued run's final strain modulo the
            Lees-Edwards period).
        equilibration: strain T_e before which samples are left out of the
            summary averages [strain], >= 0 (paper section 2: the time average
            of eta is taken over T_e <= t <= T_s), counted like ``duration``
            from the initial strain. A run shorter than T_e has
            no summary average (``eta_mean`` None; the CLI warns).
        sample_every: sampling interval of the observers [strain], > 0.
        checkpoint_every: interval between checkpoints [strain], > 0.
        observers: declared observers, a subset of ``OBSERVER_NAMES``.
    """

    name: str
    particles: Particles
    flow: Flow
    far_field: FarField | None = None
    lubrication: Lubrication | None = None
    electrostatic: Electrostatic | None = None
    overlap_repulsion: OverlapRepulsion | None = None
    stresslets: bool | None = None
    integrator: Integrator = field(default_factory=Integrator)
    duration: float = 1.0
    equilibration: float = 0.0
    sample_every: float = 0.1
    checkpoint_every: float = 10.0
    observers: tuple[str, ...] = ()

    def __post_init__(self):
        errs = _Collect()
        with errs:
            name = _str("name", self.name)
            if not name.strip():
                raise SceneError("name", "is empty",
                                 'give the scene a name, e.g. name = "ordered-n25"')
        for attr, cls in (("particles", Particles), ("flow", Flow), ("integrator", Integrator)):
            got = type(getattr(self, attr)).__name__
            if not isinstance(getattr(self, attr), cls):
                errs.errors.append(SceneError(attr, f"expected a {cls.__name__}, got {got}",
                                              f"pass sdrepro.scene.{cls.__name__}(...)"))
        for attr, cls in (("far_field", FarField), ("lubrication", Lubrication),
                          ("electrostatic", Electrostatic), ("overlap_repulsion",
                                                             OverlapRepulsion)):
            value = getattr(self, attr)
            if value is not None and not isinstance(value, cls):
                errs.errors.append(SceneError(f"effects.{attr}", f"expected a {cls.__name__} or "
                                              f"None, got {type(value).__name__}",
                                              f"pass sdrepro.scene.{cls.__name__}(...)"))
        errs.raise_if_any()  # the cross-checks below need well-typed parts
        if self.stresslets is not None:
            with errs:
                _bool("effects.stresslets", self.stresslets)
        for attr in ("duration", "sample_every", "checkpoint_every"):
            with errs:
                object.__setattr__(self, attr, _float(attr, getattr(self, attr), positive=True))
        with errs:
            object.__setattr__(self, "equilibration", _float("equilibration", self.equilibration,
                                                             nonnegative=True))
        obs: tuple = ()
        with errs:
            if isinstance(self.observers, str) or not isinstance(self.observers, (tuple, list)):
                raise SceneError("observers", f"expected a list of names, got {self.observers!r}",
                                 'write e.g. observers = ["positions", "viscosity"]')
            checked = []
            for k, o in enumerate(self.observers):
                with errs:
                    checked.append(_choice(f"observers[{k}]", o, OBSERVER_NAMES))
            obs = tuple(checked)
            if len(set(obs)) != len(obs):
                raise SceneError("observers", f"a name is repeated in {list(obs)}",
                                 "list each observer once")
            object.__setattr__(self, "observers", obs)
        errs.raise_if_any()  # the checks below compare the fields checked above
        # stresslets follow the observers (as in TOML) unless given: on exactly with "viscosity"
        if self.stresslets is None:
            object.__setattr__(self, "stresslets", "viscosity" in obs)
        with errs:
            if self.sample_every > self.duration:
                raise SceneError("sample_every",
                                 f"{self.sample_every} exceeds duration = {self.duration}",
                                 "sample at least once per run: make sample_every <= duration")
        with errs:
            if self.integrator.dt > self.sample_every:
                raise SceneError("integrator.dt", f"dt = {self.integrator.dt} exceeds "
                                 f"sample_every = {self.sample_every}", "make dt <= sample_every")
        with errs:
            if self.stresslets and "viscosity" not in obs:
                raise SceneError("effects.stresslets",
                                 "stresslets are on but no \"viscosity\" observer "
                                 "samples them",
                                 "add \"viscosity\" to observers or set stresslets = false")
            if "viscosity" in obs and not self.stresslets:
                raise SceneError("effects.stresslets",
                                 "the \"viscosity\" observer needs stresslets (eq. 7-8)",
                                 "set stresslets = true in [effects]")
        with errs:
            if self.far_field is None and self.lubrication is None:
                raise SceneError("effects",
                                 "neither far_field nor lubrication is on: there is no "
                                 "hydrodynamics",
                                 "add [effects.lubrication] and/or [effects.far_field]")
        with errs:
            factor = None if self.far_field is None else self.far_field.xi_cell_factor
            if factor is not None:
                from sdrepro.hydro.far_field import XI_MAX

                lam = factor / self.cell_size
                if lam > XI_MAX:
                    raise SceneError("effects.far_field.xi_cell_factor",
                                     f"{factor} gives lambda = {lam:.4g}/a in this cell "
                                     f"(h = {self.cell_size:.4g} a), above XI_MAX = {XI_MAX}/a, "
                                     "where the Ewald cutoffs no longer hold tol",
                                     f"use xi_cell_factor <= {XI_MAX * self.cell_size:.4g} here, "
                                     "or leave it out")
        with errs:
            if self.integrator.solver == "pcg" and (
                    self.far_field is None or self.lubrication is None
                    or self.lubrication.form != "exact"):
                raise SceneError("integrator.solver",
                                 "\"pcg\" replaces the solve of the Ewald far field with exact "
                                 "lubrication, which this scene does not have",
                                 "use solver = \"direct\", or add [effects.far_field] and "
                                 "[effects.lubrication] with form = \"exact\"")
        with errs:
            if self.lubrication is not None and self.lubrication.cutoff > 0.5 * self.cell_size:
                raise SceneError("effects.lubrication.cutoff",
                                 f"{self.lubrication.cutoff} exceeds half the cell, "
                                 f"h/2 = {0.5 * self.cell_size:.4g}, "
                                 "so a pair's minimum image is not unique",
                                 "lower the cutoff, or raise particles.n / lower particles.phi_a")
        with errs:
            if self.electrostatic is not None:
                given = self.electrostatic.gdot_star
                if given is not None and not math.isclose(given, self.flow.gdot_star,
                                                          rel_tol=1e-12):
                    raise SceneError("effects.electrostatic.gdot_star",
                                     f"{given} differs from the flow's gdot_star = "
                                     f"{self.flow.gdot_star}",
                                     "leave it out; it is taken from [flow]")
                object.__setattr__(self, "electrostatic", Electrostatic(self.electrostatic.tau,
                                                                        self.flow.gdot_star))
        errs.raise_if_any()

    # -- derived ------------------------------------------------------------

    @property
    def cell_size(self) -> float:
        """h = (N pi / phi_a)^(1/2) [a] (``sdrepro.parameters.cell_size``)."""
        return self.particles.cell_size

    @property
    def box(self):
        """The sheared periodic cell, ``sdrepro.box.LeesEdwardsBox(h, h)``."""
        from sdrepro.box import LeesEdwardsBox

        h = self.cell_size
        return LeesEdwardsBox(h, h)

    def replace(self, **changes) -> "Scene":
        """A copy with top-level fields changed (re-validated)."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d.update(changes)
        if "electrostatic" not in changes and self.electrostatic is not None:
            d["electrostatic"] = Electrostatic(self.electrostatic.tau)  # gdot* follows the flow
        return Scene(**d)

    # -- dict / TOML round trip --------------------------------------------

    def to_dict(self) -> dict:
        """Nested dict in the TOML layout; ``Scene.from_dict(s.to_dict()) == s``.

        Infinite gdot* is written as the string "inf" so the dict is JSON-safe.
        """
        p = self.particles
        particles = {"n": p.n, "phi_a": p.phi_a, "init": p.init}
        if p.seed is not None:
            particles["seed"] = p.seed
        if p.path is not None:
            particles["path"] = p.path
        flow = ({"shear_rate": self.flow.shear_rate} if self.flow.shear_rate is not None
                else {"gdot_star": _json_float(self.flow.gdot_star)})
        effects: dict[str, Any] = {"stresslets": self.stresslets}
        if self.far_field is not None:
            f = self.far_field
            effects["far_field"] = {"kind": f.kind, "t_inv": f.t_inv, "tol": f.tol,
                                    "z_cell_factor": f.z_cell_factor}
            if f.xi_cell_factor is not None:  # the default is left out: older hashes hold
                effects["far_field"]["xi_cell_factor"] = f.xi_cell_factor
        if self.lubrication is not None:
            effects["lubrication"] = {"form": self.lubrication.form,
                                      "cutoff": self.lubrication.cutoff}
            if self.lubrication.min_gap is not None:  # the default is left out: older hashes hold
                effects["lubrication"]["min_gap"] = self.lubrication.min_gap
        if self.electrostatic is not None:
            effects["electrostatic"] = {"tau": self.electrostatic.tau}
        if self.overlap_repulsion is not None:
            o = self.overlap_repulsion
            effects["overlap_repulsion"] = {"tau1": o.tau1, "gdot1_star": o.gdot1_star}
        i = self.integrator
        integrator = {"name": i.name, "dt": i.dt, "dt_min": i.dt_min, "dt_max": i.dt_max,
                      "gap_fraction": i.gap_fraction, "atol": i.atol}
        if i.solver != "direct":  # the default is left out: older hashes hold
            integrator["solver"] = i.solver
        return {
            "name": self.name,
            "duration": self.duration,
            "equilibration": self.equilibration,
            "sample_every": self.sample_every,
            "checkpoint_every": self.checkpoint_every,
            "observers": list(self.observers),
            "particles": particles,
            "flow": flow,
            "effects": effects,
            "integrator": integrator,
        }

    @classmethod
    def from_dict(cls, d: Mapping, *, base_dir: str | Path | None = None) -> "Scene":
        """Build and validate a scene from a nested dict in the TOML layout.

        Args:
            d: the scene, as parsed from TOML.
            base_dir: directory against which a relative ``particles.path`` is
                resolved (the TOML file's directory); None leaves it as given.

        Raises:
            SceneError: unknown key (with a suggestion), wrong type, missing
                required field or non-physical value.
        """
        errs = _Collect()
        if not isinstance(d, Mapping):
            _check_keys(d, _SCHEMA, "")
        errs.errors += _key_errors(d, _SCHEMA, "")
        name = d.get("name")
        if name is None:
            errs.errors.append(SceneError("name", "is missing",
                                          'add name = "..." at the top of the scene'))
        for table in ("particles", "flow"):
            if table not in d:
                errs.errors.append(SceneError(table, "table is missing",
                                              f"add a [{table}] table (see sdrepro/scene.py)"))
        parts: dict[str, Any] = {}

        def table_of(key) -> dict:  # a table that is not a table is reported by the key check
            value = d.get(key, {})
            return dict(value) if isinstance(value, Mapping) else {}

        def build(key, make, *args):
            with errs:
                parts[key] = make(*args)

        particles = table_of("particles")
        if base_dir is not None and isinstance(particles.get("path"), str):
            path = Path(particles["path"]).expanduser()
            if not path.is_absolute():
                particles["path"] = str((Path(base_dir) / path).resolve())
        if "particles" in d:
            build("particles", lambda: Particles(**_known(particles, Particles)))
        if "flow" in d:
            build("flow", lambda: Flow(**_known(table_of("flow"), Flow)))
        effects = table_of("effects")
        # An effect is off when its table is absent, or has enabled = false, or kind = "none"
        # (lubrication: also form = "none"); its other keys are then ignored, so that
        # --set effects.X.kind=none (or effects.X.enabled=false) works on any scene.
        for key, part, switches in (("far_field", FarField, {"kind": FAR_FIELD_KINDS}),
                                   ("lubrication", Lubrication,
                                    {"kind": LUBRICATION_KINDS, "form": LUBRICATION_FORMS}),
                                   ("electrostatic", Electrostatic,
                                    {"kind": ELECTROSTATIC_KINDS}),
                                   ("overlap_repulsion", OverlapRepulsion,
                                    {"kind": OVERLAP_KINDS})):
            table = effects.get(key)
            parts[key] = None
            if table is None or not isinstance(table, Mapping):
                continue
            table = dict(table)
            on = True
            with errs:
                if "enabled" in table:
                    on = _bool(f"effects.{key}.enabled", table.pop("enabled"))
            for sw, choices in switches.items():
                if table.get(sw) == "none":
                    on = False
                elif sw == "kind" and key != "far_field" and sw in table:
                    with errs:  # a description only (far_field.kind, lubrication.form:
                        _choice(f"effects.{key}.{sw}", table[sw], choices)  # their classes)
                if sw == "kind" and key != "far_field":
                    table.pop(sw, None)
            if on:
                build(key, lambda part=part, table=table: part(**_known(table, part)))
        observers = d.get("observers", [])
        with errs:
            if not isinstance(observers, (list, tuple)):
                raise SceneError("observers", f"expected a list of names, got {observers!r}",
                                 'write e.g. observers = ["positions", "viscosity"]')
        build("integrator", lambda: Integrator(**_known(table_of("integrator"), Integrator)))
        errs.raise_if_any()
        top = {k: d[k] for k in ("duration", "equilibration", "sample_every",
                                 "checkpoint_every") if k in d}
        return cls(
            name=name,
            particles=parts["particles"],
            flow=parts["flow"],
            far_field=parts["far_field"],
            lubrication=parts["lubrication"],
            electrostatic=parts["electrostatic"],
            overlap_repulsion=parts["overlap_repulsion"],
            stresslets=effects.get("stresslets"),
            integrator=parts["integrator"],
            observers=tuple(observers),
            **top,
        )

    def to_json(self) -> str:
        """Canonical JSON of :meth:`to_dict` (sorted keys), used for hashing."""
        return json.dumps(self.to_dict(), sort_keys=True, separators=(",", ":"))

    def hash(self) -> str:
        """SHA-256 of everything that determines the trajectory.

        ``name``, ``duration`` and ``equilibration`` are left out (a run may be
        resumed and extended to a longer strain; T_e only affects the summary);
        every other field (including ``sample_every`` and ``checkpoint_every``)
        must match for a checkpoint to be accepted.
        """
        d = self.to_dict()
        d.pop("duration")
        d.pop("equilibration")
        d.pop("name")
        text = json.dumps(d, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()


def _known(table: dict, cls) -> dict:
    """The keys of ``table`` that ``cls`` takes (unknown ones are reported by the key check)."""
    names = {f.name for f in fields(cls)}
    return {k: v for k, v in table.items() if k in names}


# ---------------------------------------------------------------------------
# key schema, unknown keys with suggestions
# ---------------------------------------------------------------------------

#: The allowed keys; a nested dict is a TOML table.
_SCHEMA: dict[str, Any] = {
    "name": None,
    "duration": None,
    "equilibration": None,
    "sample_every": None,
    "checkpoint_every": None,
    "observers": None,
    "particles": {"n": None, "phi_a": None, "init": None, "seed": None, "path": None},
    "flow": {"shear_rate": None, "gdot_star": None},
    "effects": {
        "stresslets": None,
        "far_field": {"kind": None, "enabled": None, "t_inv": None, "tol": None,
                      "z_cell_factor": None, "xi_cell_factor": None},
        "lubrication": {"kind": None, "enabled": None, "form": None, "cutoff": None,
                        "min_gap": None},
        "electrostatic": {"kind": None, "enabled": None, "tau": None, "gdot_star": None},
        "overlap_repulsion": {"kind": None, "enabled": None, "tau1": None, "gdot1_star": None},
    },
    "integrator": {"name": None, "dt": None, "dt_min": None, "dt_max": None, "gap_fraction": None,
                   "atol": None, "solver": None},
}


def _all_paths(schema: Mapping, prefix: str = "") -> list[str]:
    out = []
    for key, sub in schema.items():
        path = f"{prefix}{key}"
        out.append(path)
        if isinstance(sub, dict):
            out += _all_paths(sub, path + ".")
    return out


def _check_keys(d, schema: Mapping, prefix: str) -> None:
    """Raise for every unknown key (each with a suggestion), all at once."""
    errors = _key_errors(d, schema, prefix)
    SceneErrors.raise_if_any(errors)


def _key_errors(d, schema: Mapping, prefix: str) -> list[SceneError]:
    where = prefix[:-1] if prefix else "scene"
    if not isinstance(d, Mapping):
        return [SceneError(where, f"expected a table, got {d!r}", f"write it as a [{where}] table")]
    errors = []
    for key, value in d.items():
        path = f"{prefix}{key}"
        if key not in schema:
            # the exact name in another table beats a near miss in this one
            elsewhere = [p for p in _all_paths(_SCHEMA) if p.rsplit(".", 1)[-1] == key]
            hint = difflib.get_close_matches(key, list(schema), n=1, cutoff=0.6)
            if elsewhere:
                fix = f"did you mean '{elsewhere[0]}'?"
            elif hint:
                fix = f"did you mean '{prefix}{hint[0]}'?"
            else:
                fix = f"allowed here: {', '.join(schema)}"
            errors.append(SceneError(path, "unknown key", fix))
            continue
        sub = schema[key]
        if isinstance(sub, dict):
            if prefix == "effects." and value == "none":
                errors.append(SceneError(path, "write the switch inside the table",
                                         f'use [{path}] kind = "none" or enabled = false, '
                                         "or leave the table out"))
                continue
            errors += _key_errors(value, sub, path + ".")
    return errors


# ---------------------------------------------------------------------------
# loading and overrides
# ---------------------------------------------------------------------------


def parse_overrides(items) -> dict:
    """Turn ``["integrator.dt=5e-4", "duration=20"]`` into ``{"integrator.dt": 5e-4, ...}``.

    Values are parsed as TOML values (numbers, booleans, quoted strings,
    arrays); a bare word that is not valid TOML is taken as a string, so
    ``integrator.name=adaptive`` works.

    Raises:
        SceneError: an item without ``=`` or with an empty key.
    """
    out = {}
    for item in items:
        if "=" not in item:
            raise SceneError(f"--set {item}", "expected key=value",
                             "write e.g. --set integrator.dt=5e-4")
        key, raw = item.split("=", 1)
        key, raw = key.strip(), raw.strip()
        if not key:
            raise SceneError(f"--set {item}", "empty key", "write e.g. --set duration=20")
        try:
            value = tomllib.loads(f"v = {raw}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw
        out[key] = value
    return out


def _apply_overrides(d: dict, overrides: Mapping[str, Any]) -> dict:
    d = json.loads(json.dumps(d))  # deep copy of plain TOML data
    for dotted, value in overrides.items():
        parts = dotted.split(".")
        # the key must exist in the schema (same suggestions as in a file)
        node_schema: Any = _SCHEMA
        for k, part in enumerate(parts):
            if not isinstance(node_schema, dict) or part not in node_schema:
                probe: dict = {}
                cur = probe
                for q in parts[:k]:
                    cur = cur.setdefault(q, {})
                cur[part] = value
                _check_keys(probe, _SCHEMA, "")
                raise SceneError(dotted, "unknown key",
                                 "see sdrepro/scene.py for the layout")  # pragma: no cover
            node_schema = node_schema[part]
        target = d
        for part in parts[:-1]:
            nxt = target.get(part)
            if not isinstance(nxt, dict):
                nxt = {}
                target[part] = nxt
            target = nxt
        target[parts[-1]] = value
        # choosing one way of giving the flow strength replaces the other
        if parts[0] == "flow" and len(parts) == 2:
            other = {"shear_rate": "gdot_star", "gdot_star": "shear_rate"}.get(parts[1])
            flow_keys = {q.split(".")[-1] for q in overrides if q.startswith("flow.")}
            if other is not None and other not in flow_keys:
                target.pop(other, None)
    return d


def load_scene(path: str | Path, overrides: Mapping[str, Any] | None = None) -> Scene:
    """Read, override and validate a TOML scene.

    Args:
        path: the ``.toml`` file.
        overrides: dotted keys to set before validation, e.g.
            ``{"duration": 20, "integrator.dt": 5e-4}`` (see
            :func:`parse_overrides`); they are type-checked like the file.

    Raises:
        SceneError: the file is missing or not TOML, or any field is invalid.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise SceneError(str(path), "no such scene file",
                         "check the path (scenes live in scenes/)") from None
    except OSError as exc:
        raise SceneError(str(path), f"cannot read the scene file ({exc})",
                         "check the path and permissions") from None
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(str(path), f"not valid TOML ({exc})",
                         "fix the syntax at the line given") from None
    if overrides:
        d = _apply_overrides(d, overrides)
    return Scene.from_dict(d, base_dir=path.parent)


def check_no_overlap(positions, box, strain: float = 0.0, *, field_name: str = "particles.init",
                     tol: float = 0.0) -> float:
    """Raise SceneError if two initial particles overlap; return the minimum gap.

    Args:
        positions: (N, 2) centres [a].
        box: a ``LeesEdwardsBox`` (anything with ``minimum_image(dr, strain)``).
        strain: strain of the configuration [-].
        field_name: dotted field named in the error.
        tol: gaps >= -tol are accepted [a].

    Returns:
        The smallest surface gap r - 2 over all minimum-image pairs [a]
        (``inf`` for a single particle).
    """
    import numpy as np

    x = np.asarray(positions, dtype=float)
    if x.ndim != 2 or x.shape[1] != 2 or not np.all(np.isfinite(x)):
        raise SceneError(field_name,
                         f"positions must be a finite (N, 2) array, got shape {x.shape}",
                         "give one (x, y) row per particle")
    n = len(x)
    if n < 2:
        return math.inf
    i, j = np.triu_indices(n, 1)
    dr = box.minimum_image(x[j] - x[i], strain)
    gap = np.hypot(dr[:, 0], dr[:, 1]) - 2.0
    k = int(np.argmin(gap))
    if gap[k] < -tol:
        raise SceneError(field_name, f"particles {i[k]} and {j[k]} overlap (gap {gap[k]:.3g} a) "
                         "in the initial configuration",
                         "move them apart, lower phi_a, or use another seed")
    return float(gap[k])
