"""The run driver: a scene run segment by segment, checkpointed, its outputs written.

The engine layer's entry point for a whole run (issue 13 item 4): the CLI
(``sdrepro run``, :mod:`sdrepro.cli_run`) and the run store
(:func:`sdrepro.runs.ensure_run`) both call :func:`run_scene`; neither builds
the other's arguments. Errors are typed exceptions, never exit codes; each
carries the exit code the CLI maps it to (:attr:`RunError.exit_code`).

The run advances in segments that end at the checkpoint strains
``k * checkpoint_every`` (and at the end strain, :func:`checkpoint_strains`);
after each segment the full engine state and the observer buffers are saved
atomically to ``OUT/checkpoint.npz`` and the partial trajectory / time series
are rewritten. ``summary.json`` is written only when the run reaches its
duration. The run covers ``duration`` strain units from the strain of its
initial state (0, except for a continuation of another run, which the engine
starts at that run's final strain modulo the Lees-Edwards period), and T_e
(``equilibration``) counts from there too. A resumed run (``resume=True``)
starts from the checkpoint and goes through the same segments as an
uninterrupted one, so it gives the same result bitwise. Ctrl-C (or SIGTERM)
stops the run and leaves the last checkpoint (at worst the one written at the
start); a SIGKILL loses at most the segment in progress.

Before any step (and before anything is written) :func:`preflight` refuses a
scene the engine cannot run (:func:`check_runnable`: a pairwise-additive
``exact``/``lubrication`` form without far field at a density where that R is
indefinite, a memory need above the machine's, an option the engine would
ignore: an adaptive control with a fixed-step integrator, electrostatics at
gdot* = inf), every problem in one :class:`sdrepro.scene.SceneErrors`.
:func:`estimate_cost` is the cost model ``sdrepro validate`` prints.

Units: SD units (lengths a, time = strain); memory in bytes, times in seconds.
"""
from __future__ import annotations

import datetime as _dt
import math
import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sdrepro import gsd_io, io as sio
from sdrepro.box import lees_edwards_offset
from sdrepro.observers import build_observers
from sdrepro.scene import Integrator, Scene, SceneError, SceneErrors, check_no_overlap

__all__ = [
    "EXIT_OK", "EXIT_FAILED", "EXIT_BAD_INPUT",
    "RunError", "RunInterrupted", "RunCrashed", "SceneRunError",
    "RunDriver", "run_scene", "preflight", "check_runnable", "estimate_cost", "Cost",
    "checkpoint_strains", "build_initial_state", "RUN_OVERLAP_TOL", "diagnose_resistance_failure",
    "LayerCollapse", "collapse_diagnosis", "FORCED_STEPS_PER_SAMPLE",
    "available_memory", "pairwise_translation_eigenvalue", "gib", "FIXED_STEP_INTEGRATORS",
]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2

#: Strains closer than this (relative to the checkpoint interval) count as equal.
STRAIN_EPS = 1e-9


def _engine_module():
    """The engine (imported lazily; tests substitute a stand-in here)."""
    from sdrepro import engine

    return engine


# ---------------------------------------------------------------------------
# errors of a run (bad input before the start is a SceneError / CheckpointError)
# ---------------------------------------------------------------------------


class RunError(RuntimeError):
    """A run stopped after it started; the checkpoint in ``out`` is kept.

    Attributes:
        out: the output directory.
        strain: the strain of the last completed step.
        exit_code: what ``sdrepro run`` exits with (1: resuming can help; 2: the
            scene is the cause, a resume would repeat the failure bitwise).
    """

    exit_code = EXIT_FAILED

    def __init__(self, message: str, *, out: Path, strain: float):
        self.out = Path(out)
        self.strain = float(strain)
        super().__init__(message)


class RunInterrupted(RunError):
    """Ctrl-C or SIGTERM: resume from the checkpoint (exit code 1)."""


class RunCrashed(RunError):
    """The engine raised something that is not a scene error (exit code 1, resumable)."""


class SceneRunError(RunError):
    """The run failed because of its scene (exit code 2): a non-SPD resistance.

    Attributes:
        cause: the likely cause, in words.
        fix: what to change in the scene.
    """

    exit_code = EXIT_BAD_INPUT

    def __init__(self, message: str, *, out: Path, strain: float, cause: str, fix: str):
        self.cause, self.fix = cause, fix
        super().__init__(message, out=out, strain=strain)


#: Steps forced at dt_min (accepted with a failed error control) between two samples above
#: which a run stops (:class:`LayerCollapse`). None of 187 stored runs (figures 3-9, 14, 15
#: at the standard, the pre-atlas ensembles) had a single forced step; the two jammed layers
#: of the current standard's figure-3 ensemble took ~1e4 per 0.1 strain (docs/findings.md,
#: "Hard cases: a jammed layer").
FORCED_STEPS_PER_SAMPLE = 1000


class LayerCollapse(RuntimeError):
    """A sample found pairs overlapping deeper than :data:`RUN_OVERLAP_TOL`, or more than
    :data:`FORCED_STEPS_PER_SAMPLE` steps forced at dt_min since the previous sample (the
    state jammed)."""

    def __init__(self, strain: float, min_gap: float | None, n_overlap: int | None, forced: int = 0):
        self.strain, self.n_overlap, self.forced = float(strain), n_overlap, int(forced)
        self.min_gap = None if min_gap is None else float(min_gap)
        pairs = f"{n_overlap} pairs overlap" if n_overlap is not None else "pairs overlap"
        deep = "" if self.min_gap is None else f", the deepest by {-self.min_gap:.3g} a"
        if self.forced:
            what = (f"{self.forced} steps were forced at dt_min since the previous sample ({pairs}{deep}) "
                    f"at strain {self.strain:.6g} (a run stops above {FORCED_STEPS_PER_SAMPLE})")
        else:
            what = (f"{pairs}{deep}, at strain {self.strain:.6g} "
                    f"(a run stops below -{RUN_OVERLAP_TOL:g} a)")
        super().__init__(what)


def collapse_diagnosis(scene: Scene) -> tuple[str, str]:
    """``(cause, fix)`` of a :class:`LayerCollapse` in a run of ``scene``."""
    rep = scene.overlap_repulsion
    if rep is not None:
        cause = ("the layer jammed: a compressed force chain overcame the overlap repulsion of eq. (6), "
                 f"which is bounded (at most tau1/gdot1* = {rep.tau1 / rep.gdot1_star:.3g} per pair), "
                 "and the gaps reached the lubrication floor; the run would go on at dt_min without end")
        fix = ("a resume replays the collapse bitwise: run another history (another seed or "
               "perturbation), or raise effects.overlap_repulsion.tau1 / gdot1_star")
    else:  # only the forced-step stall stops a run without repulsion
        cause = ("the integrator is stuck at dt_min: pairs were pressed into overlap with no "
                 "overlap repulsion to stop them (effects.overlap_repulsion is off)")
        fix = "switch effects.overlap_repulsion on (paper: tau1 = 1e6, gdot1* = 1)"
    return cause, fix


def _is_resistance_error(exc: BaseException) -> bool:
    """True for the engine's non-SPD resistance errors, by name so a unified type still matches.

    Today ``sdrepro.engine.ResistanceError`` (a RuntimeError) and
    ``sdrepro.hydro.resistance.NotPositiveDefiniteError`` (a ValueError).
    """
    names = {"ResistanceError", "NotPositiveDefiniteError"}
    return any(c.__name__ in names for c in type(exc).__mro__)


def diagnose_resistance_failure(scene: Scene, state, exc: BaseException) -> tuple[str, str]:
    """``(cause, fix)`` of a non-SPD resistance in a run of ``scene`` at ``state``.

    A non-SPD resistance is deterministic: a resume replays the same steps
    bitwise and fails at the same strain, so every cause is the scene's.
    """
    lub = scene.lubrication
    if scene.far_field is None and lub is not None and lub.form in ("exact", "lubrication"):
        return (f"the pairwise-additive {lub.form!r} resistance without far field is indefinite "
                "when a particle has several near neighbours (it over-counts the drag reduction "
                "of collective motion)",
                'set effects.lubrication.form = "singular" (positive definite), or add '
                "[effects.far_field]")
    step = int(getattr(state, "step", 0) or 0)
    gap = _min_gap(scene, state)
    if step == 0:
        return (f"the initial configuration (minimum gap {gap:.3g} a) gives a resistance that "
                "is not positive definite", "move the particles apart (particles.*), or lower "
                "particles.phi_a")
    if gap < 0:
        return (f"overlapping particles (minimum gap {gap:.3g} a at the last completed step)",
                "add [effects.overlap_repulsion], lower integrator.dt, or use "
                'integrator.name = "adaptive"')
    return ("the far-field matrix refreshed too rarely for the configuration, or a "
            "lubrication cutoff beyond the cell",
            "lower effects.far_field.t_inv or effects.lubrication.cutoff")


def _min_gap(scene: Scene, state) -> float:
    try:
        from sdrepro.observers import surface_gaps

        gaps = surface_gaps(np.asarray(state.positions), scene.box, float(state.strain))
        return float(gaps.min()) if gaps.size else math.inf
    except Exception:  # noqa: BLE001 - a diagnosis must not hide the primary error
        return math.nan


# ---------------------------------------------------------------------------
# segments, initial state
# ---------------------------------------------------------------------------


def checkpoint_strains(start: float, duration: float, every: float) -> list[float]:
    """Segment ends after ``start``: multiples of ``every`` below ``duration``, then ``duration``.

    Computed as ``k * every`` (not by repeated addition) so an uninterrupted
    and a resumed run use the same floating-point strains.
    """
    eps = STRAIN_EPS * every
    k = math.floor(start / every + STRAIN_EPS) + 1
    out = []
    while k * every < duration - eps:
        out.append(k * every)
        k += 1
    if duration > start + eps:
        out.append(float(duration))
    return out


def _rng_for(scene: Scene) -> np.random.Generator:
    seed = scene.particles.seed
    return np.random.default_rng(0 if seed is None else seed)


#: Deepest overlap [a] accepted in the initial state of a continuation (``particles.init =
#: "run"``): a run's final state, not user input (module comment in :func:`build_initial_state`).
#: A run whose sample finds a deeper overlap stops (:class:`LayerCollapse`): its state could
#: not seed a continuation, and a jammed layer goes on only at dt_min (docs/findings.md,
#: "Hard cases: a jammed layer").
RUN_OVERLAP_TOL = 1e-3


def build_initial_state(scene: Scene):
    """Initial engine state, checked for overlaps (``SceneError`` naming ``particles.*``)."""
    engine = _engine_module()
    try:
        state = engine.initial_state(scene, _rng_for(scene))
    except SceneError:
        raise
    except (ValueError, OSError) as exc:  # the engine names the field in its message
        field, _, problem = str(exc).partition(": ")
        if not problem or " " in field:
            field, problem = "particles", str(exc)
        raise SceneError(field, problem, "fix the [particles] table of the scene") from None
    positions = np.asarray(state.positions)
    if positions.shape != (scene.particles.n, 2):
        raise SceneError("particles.n", f"the initial state has {positions.shape[0]} particles, "
                         f"the scene {scene.particles.n}", "make particles.n match the source")
    # A continuation (init = "run") starts from the engine's own final state, which may hold
    # the tiny overlaps a run tolerates (floored at effects.lubrication.min_gap, default
    # two_sphere.MIN_GAP, and counted in EngineCache.n_floored; with the overlap
    # repulsion of eq. 6 gaps of -1e-7 .. -1e-5 a occur): accepted down to -RUN_OVERLAP_TOL.
    tol = RUN_OVERLAP_TOL if scene.particles.init == "run" else 0.0
    check_no_overlap(positions, scene.box, float(state.strain),
                     field_name=f"particles.init ({scene.particles.init})", tol=tol)
    return state


# ---------------------------------------------------------------------------
# what the engine cannot run, and what a run costs
# ---------------------------------------------------------------------------

#: Integrators that take fixed steps: the adaptive controls are ignored by them.
FIXED_STEP_INTEGRATORS = ("ab4", "ab2", "euler")
#: The adaptive-only controls of :class:`sdrepro.scene.Integrator`.
ADAPTIVE_OPTIONS = ("dt_min", "dt_max", "gap_fraction", "atol")


def pairwise_translation_eigenvalue(phi_a: float, form: str, cutoff: float,
                                    min_gap: float | None = None) -> float:
    """Rayleigh quotient of uniform translation for a pairwise-additive R without far field.

    For the hexagonal arrangement at areal fraction ``phi_a`` (nearest-neighbour
    distance ``r = (2 pi / (sqrt 3 phi_a))^(1/2)`` [a], six neighbours) and
    ``R = R_iso + sum_pairs (R2B - R_iso,pair)`` (``sdrepro.hydro.resistance``,
    ``far_field = "none"``), every particle moving with the same in-plane U
    gives per particle and per |U|^2

        lambda = 1 + sum_nb [(X^A_11 + X^A_12 - 1) cos^2 th + (Y^A_11 + Y^A_12 - 1) sin^2 th]
               = 1 + 3 (X^A_11 + X^A_12 - 1) + 3 (Y^A_11 + Y^A_12 - 1)

    (rotations cancel by symmetry; six neighbours at 60 degrees have
    sum cos^2 = sum sin^2 = 3). lambda <= 0 proves R indefinite for that
    arrangement at the scene's density (it bounds the smallest eigenvalue from
    above). At contact the pair sums are the Stimson-Jeffery values, 0.645 and
    0.725 (resistance module docstring), so lambda -> 1 - 6 * 0.315 < 0. The
    next-shell neighbours (r sqrt 3 and beyond, within the cutoff) make lambda
    smaller still and are included. ``min_gap``: the scene's gap floor [a] (None:
    ``two_sphere.MIN_GAP``), which matters only when it exceeds the gap r - 2.
    """
    from sdrepro.hydro import two_sphere

    floor = two_sphere.MIN_GAP if min_gap is None else min_gap

    r1 = math.sqrt(2.0 * math.pi / (math.sqrt(3.0) * phi_a))
    # hexagonal shells: (distance / r1, number of neighbours); cos^2 and sin^2 sum to n/2 each
    shells = [(1.0, 6), (math.sqrt(3.0), 6), (2.0, 6), (math.sqrt(7.0), 12), (3.0, 6)]
    lam = 1.0
    for factor, count in shells:
        r = factor * r1
        if r >= cutoff:
            continue
        s = two_sphere.resistance_scalars(r, form, min_gap=floor)
        lam += 0.5 * count * ((s["XA11"] + s["XA12"] - 1.0) + (s["YA11"] + s["YA12"] - 1.0))
    return float(lam)


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (``MemAvailable``), or None if unknown.

    Linux's ``/proc/meminfo`` ``MemAvailable`` (free plus reclaimable cache);
    elsewhere ``os.sysconf`` free pages times the page size.
    """
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


#: Per-step time model [s] of the full SD step (Ewald far field cached, exact lubrication,
#: AB4): t(N) = A1 N + A3 N^3, fitted exactly to the README's measured 67 us at N = 25 and
#: 556 us at N = 100 (``benchmarks/bench_engine.py``, single-threaded BLAS; it gives 104 us at
#: N = 36 against the measured 93 us). The N^3 term is the 3N x 3N Cholesky.
STEP_A1, STEP_A3 = 2.488e-6, 3.072e-10
#: Adaptive (and Rosenbrock) steps cost this many AB4 steps. Measured with the compiled adaptive
#: loop (``engine._bs_loop_nb``): a disordered N = 25 run at 20 1/s, the standard's numerics,
#: 6 strain, one BLAS thread, idle machine, took 6969 steps, the loop 1.68 ms per 0.01 strain
#: for ~11.6 steps, i.e. ~145 us per step against the model's 67 us AB4 step (2.2x; it was
#: 5x, 256-333 us per step, before the loop was compiled). Together with the lower bound
#: duration / dt_max on the steps, the estimate stays below the measured cost where the gap
#: control, not the cap, sets the step (disordered runs: ~3x the bound).
ADAPTIVE_STEP_FACTOR = 2.2
#: One far-field rebuild [s] at N = 25, scaled as N^2 (the Ewald pair sums; an assumption,
#: not a fit) and made every T_inv strain units: 2.1 ms in a run at the default Ewald
#: tolerance 1e-10 (1.3 ms at 1e-6; docs/findings.md, "Accuracy atlas"), measured with the
#: restructured reciprocal sum (it was 2.5-3.5 ms before).
FAR_BUILD_25 = 2.1e-3


#: The name of the observers' share in :attr:`Cost.memory_parts`.
OBSERVER_BUFFERS = "observer buffers"


@dataclass(frozen=True)
class Cost:
    """Estimated cost of a run (:func:`estimate_cost`); every number is an estimate.

    Attributes:
        steps: time steps (fixed-step integrators: exact; adaptive: the lower
            bound duration / dt_max).
        steps_exact: True for a fixed-step integrator.
        step_s: seconds per step from the benchmark model, None where the model
            has no data (no far field).
        far_builds: far-field rebuilds (duration / T_inv).
        wall_s: estimated wall time [s] (None without a step model).
        memory_bytes: arrays the run holds at its peak [bytes] (dense matrices
            and observer buffers; the interpreter and compiled kernels come on top).
        memory_parts: the parts of ``memory_bytes`` by name.
    """

    steps: int
    steps_exact: bool
    step_s: float | None
    far_builds: int
    wall_s: float | None
    memory_bytes: int
    memory_parts: dict


def estimate_cost(scene: Scene) -> Cost:
    """Steps, time per step (benchmark model above) and memory of a run of ``scene``.

    Memory: with far field, four dense 6N x 6N matrices of doubles (the cached
    (M_inf)^-1, the mobility and inversion workspace of its build, the copy a
    sampling evaluation assembles) and three 3N x 3N (the far field's kinematic
    part, R_VV and its factor); without far field one 6N x 6N and two 3N x 3N
    below ``engine.SPARSE_MIN_N`` particles (dense solve), or sparse blocks of
    the pairs within the cutoff from there on (plus two dense 3N x 3N for the
    Rosenbrock W-solve); observers buffer 5 doubles per particle per sample
    (positions, U, Omega_z), held twice while the trajectory is written.
    """
    n = scene.particles.n
    i = scene.integrator
    fixed = i.name in FIXED_STEP_INTEGRATORS
    steps = int(math.ceil(scene.duration / (i.dt if fixed else i.dt_max) - 1e-9))
    d8 = 8
    parts: dict[str, int] = {}
    if scene.far_field is not None:
        parts["far field 4 x (6N)^2"] = 4 * (6 * n) ** 2 * d8
        parts["kinematic 3 x (3N)^2"] = 3 * (3 * n) ** 2 * d8
    else:
        sparse_min = 64  # engine.SPARSE_MIN_N (not imported: validate must not load the engine)
        if n < sparse_min:
            parts["dense R (6N)^2 + 2 x (3N)^2"] = ((6 * n) ** 2 + 2 * (3 * n) ** 2) * d8
        else:
            cut = scene.lubrication.cutoff if scene.lubrication is not None else 2.0
            pairs = n * max(1.0, 0.5 * scene.particles.phi_a * cut * cut)
            parts["sparse pair blocks"] = int(4 * 9 * (n + pairs) * d8 + 22 * pairs * d8)
            if i.name == "rosenbrock":
                parts["Rosenbrock W-solve 2 x (3N)^2"] = 2 * (3 * n) ** 2 * d8
    samples = int(math.floor(scene.duration / scene.sample_every + 1e-9)) + 1
    per_sample = 5 * n * d8 if scene.observers else 0
    parts[OBSERVER_BUFFERS] = 2 * samples * per_sample
    far_builds = (int(math.ceil(scene.duration / scene.far_field.t_inv - 1e-9))
                  if scene.far_field is not None else 0)
    step_s = wall = None
    if scene.far_field is not None:
        step_s = STEP_A1 * n + STEP_A3 * n ** 3
        if not fixed:
            step_s *= ADAPTIVE_STEP_FACTOR
        wall = steps * step_s + far_builds * FAR_BUILD_25 * (n / 25.0) ** 2
    return Cost(steps=steps, steps_exact=fixed, step_s=step_s, far_builds=far_builds, wall_s=wall,
                memory_bytes=int(sum(parts.values())), memory_parts=parts)


def check_runnable(scene: Scene, *, available_bytes: int | None = -1) -> list[SceneError]:
    """Every reason the engine cannot run ``scene`` (empty list: it can), each naming field and fix.

    Args:
        scene: a valid scene.
        available_bytes: memory to compare the estimate with [bytes]; -1 (default)
            reads :func:`available_memory`; None skips the memory check.
    """
    errors: list[SceneError] = []
    lub = scene.lubrication
    if scene.far_field is None and lub is not None and lub.form in ("exact", "lubrication"):
        lam = pairwise_translation_eigenvalue(scene.particles.phi_a, lub.form, lub.cutoff, lub.gap_floor)
        if lam <= 0.0 and scene.particles.n >= 3:
            errors.append(SceneError(
                "effects.lubrication.form",
                f"{lub.form!r} without a far field is indefinite at phi_a = "
                f"{scene.particles.phi_a:g}: uniform translation of the hexagonal arrangement at "
                f"that density has Rayleigh quotient {lam:.3g} <= 0 (pairwise-additive "
                "resistances over-count the drag reduction of collective motion)",
                'use form = "singular" (positive definite for every configuration), or add '
                "[effects.far_field]"))
    i = scene.integrator
    if i.name in FIXED_STEP_INTEGRATORS:
        default = Integrator()
        for opt in ADAPTIVE_OPTIONS:
            value = getattr(i, opt)
            if value != getattr(default, opt):
                errors.append(SceneError(
                    f"integrator.{opt}",
                    f"{opt} = {value:g} is ignored by integrator.name = {i.name!r} (fixed steps "
                    f"of dt = {i.dt:g})",
                    'remove it, or choose integrator.name = "adaptive" (or "rosenbrock")'))
    if scene.electrostatic is not None and scene.flow.hard_spheres:
        errors.append(SceneError(
            "effects.electrostatic",
            "is zero at gdot* = inf (eq. 6: the term scales as 1/gdot*), so the engine ignores it",
            'remove the table (or set effects.electrostatic.kind = "none"), or give a finite '
            "flow.shear_rate / flow.gdot_star"))
    if available_bytes == -1:
        available_bytes = available_memory()
    if available_bytes is not None:
        cost = estimate_cost(scene)
        if cost.memory_bytes > available_bytes:
            big = ", ".join(f"{k}: {gib(v)}" for k, v in cost.memory_parts.items())
            largest = max(cost.memory_parts, key=cost.memory_parts.get)
            fixes = ["lower particles.n"]
            if scene.far_field is not None:
                fixes.append('switch the far field off (effects.far_field.kind = "none": '
                             "a sparse solve)")
            if largest == OBSERVER_BUFFERS:
                fixes.append("sample less often (raise sample_every) or run shorter segments")
            errors.append(SceneError(
                "particles.n",
                f"N = {scene.particles.n} needs about {gib(cost.memory_bytes)} of memory ({big}), "
                f"more than the {gib(available_bytes)} available",
                ", ".join(fixes) + ", or run on a machine with more memory"))
    return errors


def gib(b: float) -> str:
    """Bytes as MiB or GiB, 3 significant digits."""
    return f"{b / 2**30:.3g} GiB" if b >= 2**30 else f"{b / 2**20:.3g} MiB"


def preflight(scene: Scene, *, initial_state: bool = True, available_bytes: int | None = -1):
    """Refuse a scene the engine cannot run, every problem at once; return its initial state.

    Runs :func:`check_runnable` and (when ``initial_state`` and no memory
    problem) :func:`build_initial_state`. Raises the one :class:`SceneError`,
    or a :class:`sdrepro.scene.SceneErrors` holding them all. Returns the
    initial state (None when ``initial_state`` is false).
    """
    errors = check_runnable(scene, available_bytes=available_bytes)
    state = None
    if initial_state and not any(e.path == "particles.n" for e in errors):  # memory: don't build
        try:
            state = build_initial_state(scene)
        except SceneError as exc:
            errors.append(exc)
    SceneErrors.raise_if_any(errors)
    return state


# ---------------------------------------------------------------------------
# the driver
# ---------------------------------------------------------------------------


class RunDriver:
    """Advances a simulation segment by segment, checkpointing and writing outputs.

    Args:
        scene: the validated scene.
        out: output directory (created).
        state: the engine state to start from.
        observers: observers from :func:`sdrepro.observers.build_observers`
            (with restored buffers when resuming).
        extra: bookkeeping carried across resumes (``wall_s``, ``segments``, ``started``).
        quiet: no progress bar.
    """

    def __init__(self, scene: Scene, out: Path, state, observers, extra: dict | None = None,
                 quiet=False):
        self.scene = scene
        self.out = Path(out)
        self.state = state
        self.observers = observers
        self.extra = dict(extra or {})
        self.extra.setdefault("wall_s", 0.0)
        self.extra.setdefault("started", _dt.datetime.now(_dt.timezone.utc).isoformat())
        self.extra.setdefault("start_strain", float(state.strain))
        #: the strain at which the run ends: initial strain + duration
        self.end_strain = float(self.extra["start_strain"]) + scene.duration
        self.extra.setdefault("resumes", 0)
        self.quiet = quiet
        self._t0 = time.perf_counter()
        self._wall_before = float(self.extra["wall_s"])
        self._bar = None
        self._last_postfix = 0.0
        self._sim = None
        self._forced_seen = None  # n_forced at the previous sample (the collapse guard)

    @property
    def live_state(self):
        """The engine's last completed step (past ``state``, the last checkpoint, mid-segment)."""
        return self.state if self._sim is None else self._sim.state

    # -- bookkeeping ---------------------------------------------------------

    def wall_s(self) -> float:
        return self._wall_before + (time.perf_counter() - self._t0)

    def _columns(self) -> dict[str, np.ndarray]:
        cols: dict[str, np.ndarray] = {}
        for obs in self.observers:
            cols.update(obs.series())
        return cols

    def save_checkpoint(self) -> None:
        self.extra["wall_s"] = self.wall_s()
        sio.save_checkpoint(self.out / sio.OUTPUT_FILES["checkpoint"], scene=self.scene,
                            state=self.state, observers=self.observers, extra=self.extra)

    def write_outputs(self, *, complete: bool, error: str | None = None) -> dict | None:
        """Trajectory, time series and metadata; the summary too when ``complete``."""
        cols = self._columns()
        t = cols.get("strain", np.zeros(0))
        arrays = {}
        for obs in self.observers:
            arrays.update(obs.stacked())
        if "eta" in cols:
            arrays["eta"] = cols["eta"]
        h = self.scene.cell_size
        offsets = lees_edwards_offset(t, h, h)  # of the image layer at +h (docs/theory.md §6)
        sio.write_trajectory(self.out / sio.OUTPUT_FILES["trajectory"], t, arrays, (h, h), offsets)
        gsd_io.append(self.out / sio.OUTPUT_FILES["gsd"], t, arrays, cols, (h, h), offsets)
        sio.write_timeseries_csv(self.out / sio.OUTPUT_FILES["timeseries"], cols)
        steps = int(getattr(self.state, "step", 0))
        meta = {
            **sio.schema_record("metadata"),
            "scene": self.scene.to_dict(),
            "scene_hash": self.scene.hash(),
            "seed": self.scene.particles.seed,
            "git_revision": sio.git_revision(),
            "versions": sio.package_versions(),
            "started": self.extra["started"],
            "updated": _dt.datetime.now(_dt.timezone.utc).isoformat(),
            "wall_s": self.wall_s(),
            "steps": steps,
            "final_strain": float(self.state.strain),
            "samples": int(t.size),
            "resumes": int(self.extra.get("resumes", 0)),
            "complete": bool(complete),
            "error": error,
            "command": self.extra.get("command"),
        }
        for key in ("n_evals", "n_rejected", "n_forced", "n_far_field_builds"):
            if hasattr(self.state, key):
                meta[key] = int(getattr(self.state, key))
        sio.write_json(self.out / sio.OUTPUT_FILES["metadata"], meta)
        if not complete:
            return None
        start = float(self.extra["start_strain"])
        summary = sio.make_summary(t, cols, equilibration=start + self.scene.equilibration,
                                   steps=steps, wall_s=self.wall_s(), complete=True)
        summary["equilibration"] = self.scene.equilibration
        summary["start_strain"] = start
        summary["scene"] = self.scene.name
        sio.write_json(self.out / sio.OUTPUT_FILES["summary"], summary)
        return summary

    # -- progress ------------------------------------------------------------

    def _check_collapse(self, *args, **kwargs) -> None:
        gap = self._latest("min_gap")
        info = args[0] if args else None
        if gap is None:
            gap = _finite_or_none(getattr(info, "min_gap", None))
        forced_now = int(getattr(self.live_state, "n_forced", 0) or 0)
        if self._forced_seen is None:
            self._forced_seen = forced_now
        forced = forced_now - self._forced_seen
        self._forced_seen = forced_now
        # without an overlap repulsion overlaps are the scene's (e.g. D4's rerun of section 3.2):
        # only a stall at dt_min stops such a run
        deep = (gap is not None and gap < -RUN_OVERLAP_TOL and self.scene.overlap_repulsion is not None)
        if deep or forced > FORCED_STEPS_PER_SAMPLE:
            strain = _strain_of(args, kwargs)
            if strain is None:
                strain = float(self.live_state.strain)
            n_over = self._latest("n_overlap")
            raise LayerCollapse(strain, gap, None if n_over is None else int(n_over),
                                forced=0 if deep else forced)

    def _latest(self, column: str):
        for obs in self.observers:
            if column in obs.columns and len(obs):
                return obs.latest(column)
        return None

    def _progress(self, *args, **kwargs) -> None:
        """Progress callback for the engine (after every sample): accepts a state (``.strain``)
        or a strain. Raises :class:`LayerCollapse` when the sample's minimum gap is below
        ``-RUN_OVERLAP_TOL`` (from the gaps observer, else the engine's report) in a scene with
        an overlap repulsion, or when more than ``FORCED_STEPS_PER_SAMPLE`` steps were forced
        since the previous call."""
        self._check_collapse(*args, **kwargs)
        if self._bar is None:
            return
        strain = _strain_of(args, kwargs)
        if strain is None:
            return
        self._bar.n = min(strain, self.end_strain)
        now = time.perf_counter()
        if now - self._last_postfix > 0.5:
            self._last_postfix = now
            post = {}
            info = args[0] if args else None
            eta, gap = self._latest("eta"), self._latest("min_gap")
            if eta is None:
                eta = _finite_or_none(getattr(info, "eta", None))
            if gap is None:
                gap = _finite_or_none(getattr(info, "min_gap", None))
            if eta is not None:
                post["eta"] = f"{eta:.3g}"
            if gap is not None:
                post["min_gap"] = f"{gap:.2e}"
            self._bar.set_postfix(post, refresh=False)
            self._bar.refresh()

    # -- the run ---------------------------------------------------------------

    def run(self) -> dict:
        """Run to ``start_strain + scene.duration``; returns the summary dict."""
        engine = _engine_module()
        self.out.mkdir(parents=True, exist_ok=True)
        if not self.quiet:
            from tqdm import tqdm

            self._bar = tqdm(total=self.end_strain, initial=float(self.state.strain),
                             unit="strain", desc=self.scene.name, dynamic_ncols=True,
                             bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:g} "
                                        "[{elapsed}<{remaining}{postfix}]")
        try:
            self.save_checkpoint()  # a resumable point exists from the very start
            sim = self._sim = engine.Simulation(self.scene, self.state, solver=self.scene.integrator.solver)
            for target in checkpoint_strains(float(self.state.strain), self.end_strain,
                                             self.scene.checkpoint_every):
                sim.run(until_strain=target, observers=self.observers, checkpoint_cb=None,
                        progress_cb=self._progress)
                self.state = sim.state
                self._progress(self.state)
                self.save_checkpoint()
                self.write_outputs(complete=False)
            return self.write_outputs(complete=True)
        finally:
            if self._bar is not None:
                self._bar.close()


def _strain_of(args, kwargs) -> float | None:
    """The strain a progress call reports: ``strain=``, else its argument's ``.strain`` (a state
    or a RunInfo), else the argument itself; None when it is not a number."""
    strain = kwargs.get("strain")
    if strain is None and args:
        strain = getattr(args[0], "strain", args[0])
    try:
        return float(strain)
    except (TypeError, ValueError):
        return None


def run_scene(scene: Scene, out, *, resume: bool = False, force: bool = False,
              progress: bool = True, command: list[str] | None = None) -> dict:
    """Run ``scene`` into the directory ``out``; returns the summary (``summary.json``'s dict).

    Args:
        scene: a validated :class:`sdrepro.scene.Scene`.
        out: output directory (created); see :data:`sdrepro.io.OUTPUT_FILES`.
        resume: continue from ``out/checkpoint.npz`` (the same scene, a duration
            at least the strain already run).
        force: overwrite a run already in ``out`` (no stale file survives).
        progress: show a tqdm progress bar.
        command: recorded in ``metadata.json`` as the command that made the run
            (the CLI passes its argv; :func:`sdrepro.runs.ensure_run` the
            equivalent ``sdrepro run`` command).

    Raises (before anything is written or any step is taken):
        SceneError / SceneErrors: the scene cannot run (:func:`preflight`), ``out``
            is a file, holds a run (without ``resume``/``force``), or the duration is
            below the strain already run.
        sdrepro.io.CheckpointError: the checkpoint is missing, corrupt or of another scene.
    Raises (after the start; the checkpoint is kept):
        RunInterrupted: Ctrl-C or SIGTERM (exit code 1).
        SceneRunError: a non-SPD resistance, with its likely cause (exit code 2).
        RunCrashed: any other engine failure (exit code 1).
    """
    out = Path(out)
    ckpt = out / sio.OUTPUT_FILES["checkpoint"]
    observers = build_observers(scene.observers)
    extra: dict = {}
    if out.exists() and not out.is_dir():
        raise SceneError("--out", f"{out} exists and is not a directory", "give a directory path")
    if resume:
        preflight(scene, initial_state=False)
        state, extra = sio.load_checkpoint(ckpt, scene, observers)
        extra["resumes"] = int(extra.get("resumes", 0)) + 1
        done = float(state.strain) - float(extra.get("start_strain", 0.0))
        if done > scene.duration * (1 + STRAIN_EPS):
            raise SceneError("duration", f"{scene.duration:g} is below the strain already run, "
                             f"{done:g}", "resume with a duration >= that strain")
    else:
        existing = [n for n in (sio.OUTPUT_FILES["checkpoint"], sio.OUTPUT_FILES["summary"])
                    if (out / n).exists()]
        errors = []
        if existing and not force:
            errors.append(SceneError("--out", f"{out} already holds a run ({', '.join(existing)})",
                                     "add --resume to continue it, --force to overwrite it, "
                                     "or pick a new --out"))
        try:
            state = preflight(scene)
        except SceneError as exc:
            errors.extend(getattr(exc, "errors", [exc]))
        SceneErrors.raise_if_any(errors)
        for name in sio.OUTPUT_FILES.values():  # --force: no stale file may outlive the new run
            (out / name).unlink(missing_ok=True)
    extra["command"] = list(command) if command is not None else None
    driver = RunDriver(scene, out, state, observers, extra, quiet=not progress)
    previous = _sigterm_as_interrupt()
    try:
        return driver.run()
    except KeyboardInterrupt:
        _safe_partial(driver, "interrupted (Ctrl-C)")
        at = float(driver.state.strain)
        raise RunInterrupted(f"interrupted; the last checkpoint is at strain {at:.6g}",
                             out=out, strain=at) from None
    except Exception as exc:  # noqa: BLE001 - every engine failure becomes a typed RunError
        _safe_partial(driver, f"{type(exc).__name__}: {exc}")
        at = float(driver.live_state.strain)
        if isinstance(exc, LayerCollapse):
            cause, fix = collapse_diagnosis(scene)
            raise SceneRunError(
                f"the run failed at strain {exc.strain:.6g}: {exc}; likely cause: {cause}; fix: {fix}",
                out=out, strain=at, cause=cause, fix=fix) from exc
        if _is_resistance_error(exc):
            cause, fix = diagnose_resistance_failure(scene, driver.live_state, exc)
            raise SceneRunError(
                f"the run failed at strain {at:.6g}: {type(exc).__name__}: {exc}; likely cause: "
                f"{cause}; fix: {fix} (a resume would repeat the failure: the scene is the cause)",
                out=out, strain=at, cause=cause, fix=fix) from exc
        raise RunCrashed(f"the run failed at strain {at:.6g}: {type(exc).__name__}: {exc}; "
                         f"the last checkpoint is in {out}", out=out, strain=at) from exc
    finally:
        _restore_sigterm(previous)


def _sigterm_as_interrupt():
    """Treat SIGTERM like Ctrl-C (a resumable stop); returns the previous handler."""
    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        return signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        return None


def _restore_sigterm(previous) -> None:
    if previous is not None:
        signal.signal(signal.SIGTERM, previous)


def _finite_or_none(value):
    return value if isinstance(value, float) and math.isfinite(value) else None


def _safe_partial(driver: RunDriver, error: str) -> None:
    """Write the partial outputs of a stopped run (never the summary); ignore secondary failures."""
    try:
        if driver.out.exists():
            driver.write_outputs(complete=False, error=error)
    except Exception:  # noqa: BLE001 - the primary error is what the user must see
        pass
