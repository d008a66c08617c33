"""The run store of the reproduction scripts: one directory per run, reused, resumed or started.

A run is the directory ``results/<figure>/runs/<label>/``. It holds

* ``scene.toml`` — the scene the run was made from (written by :func:`ensure_run`);
* the outputs of ``sdrepro run`` (``trajectory.npz``, ``timeseries.csv``,
  ``metadata.json``, ``checkpoint.npz`` and, once complete, ``summary.json``;
  see :mod:`sdrepro.io`);
* ``runstore.json`` — what the store needs to decide about reuse: the scene
  hash, duration and equilibration, and the fingerprint of the upstream run
  when the scene starts from another run (``particles.init = "run"``).

:func:`ensure_run` decides, for a wanted scene and a run directory:

1. **reuse** — the run is complete (``summary.json``), its scene hash
   (:meth:`sdrepro.scene.Scene.hash`), duration and equilibration match and
   its upstream run is unchanged: nothing is computed;
2. **resume** — the scene hash and upstream match but the run is incomplete
   (an interrupted script), or complete but shorter than wanted, or its
   equilibration differs: ``sdrepro run --resume`` continues from
   ``checkpoint.npz`` (the checkpoint machinery of :mod:`sdrepro.driver`,
   bitwise equal to an uninterrupted run);
3. **start** — anything else (no run, another scene, a changed upstream run,
   or a complete run longer than wanted): ``sdrepro run --force``.

Every run goes through :func:`sdrepro.driver.run_scene`; nothing here
duplicates the checkpoint logic.

Fidelity levels (issue 6 item 3), one definition for every reproduction
script, :data:`FIDELITY`:

* ``paper`` — the paper's numerics (section 3, opening paragraph): 4th-order
  Adams-Bashforth with dt = 1e-3 for ordered runs and dt = 7.8125e-6 for
  disordered ones, T_inv = 0.1, T_s = 500 ordered and 150 disordered.
* ``standard`` — the same physics and durations with the adaptive integrator
  (:mod:`sdrepro.integrate`, Bogacki-Shampine 3(2) with gap control) and its step caps
  (:data:`STANDARD_DT_MAX`); its disordered runs rebuild the far field every 0.01 strain
  (Ewald tolerance 1e-6), the setting the accuracy atlas chose
  (:data:`STANDARD_DISORDERED_FAR_FIELD`).
* ``quick`` — the standard numerics on fewer rates (each script picks its
  subset through :attr:`Fidelity.quick`) and short runs (T_s = 30 ordered,
  20 disordered), for CI and a first look.

**The disordered rule.** A run is *disordered* (overlap repulsion on, the
disordered time step and duration) exactly when its scene switches on the
overlap repulsion, and the scripts switch it on for gdot > 10 1/s and for
gdot* = inf, as the paper does (section 3.1: "For gdot > 10 s^-1, the
suspension exhibited varying degrees of disorder. Therefore, ... particles
were subjected to an additional repulsive force"; figure 3 caption: "For
gdot >= 12 s^-1, additional repulsion ..."). The rule is decided before the
run from the shear rate (:func:`is_disordered_rate`), not from the run's
outcome, because the scene, and so the run's identity, must be fixed before
it starts; its threshold is ``[sequential.ordered_rate_limit]`` of
``reference_data/rules.toml``. Protocols may pass ``disordered=`` explicitly
(figure 14's does, ``[system_size.repulsion_from]``; the paper's caption has
N = 36 without repulsion at 12 and 15 1/s, where its runs stayed ordered and ours
does not: see :mod:`sdrepro.protocols.system_size`).

Units: SD units (lengths in a, time = strain); shear rates in 1/s.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from sdrepro import io as sio
from sdrepro.scene import Scene, SceneError, load_scene
from sdrepro.validation import load_rules

__all__ = [
    "Fidelity",
    "FIDELITY",
    "FIDELITY_NAMES",
    "PAPER_RATES",
    "ORDERED_RATE_LIMIT",
    "RunResult",
    "RunFailed",
    "is_disordered_rate",
    "get_fidelity",
    "rate_label",
    "paper_scene",
    "scene_to_toml",
    "plan_run",
    "ensure_run",
    "stored_duration",
    "load_run",
]

#: The shear rates of figure 3 [1/s] (paper section 3.1), in the order of the
#: sequential protocol; gdot* = inf (hard spheres) is run separately.
PAPER_RATES: tuple[float, ...] = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 12.0, 15.0, 20.0, 30.0,
                                  50.0, 100.0, 200.0)

#: Highest shear rate [1/s] run without overlap repulsion (paper section 3.1:
#: "For gdot > 10 s^-1 ... an additional repulsive force"), the rule
#: ``[sequential.ordered_rate_limit]`` of ``reference_data/rules.toml``.
ORDERED_RATE_LIMIT = float(load_rules()["sequential"]["ordered_rate_limit"].value)

#: Observers every reproduction run declares.
_OBSERVERS = ["positions", "velocities", "viscosity", "gaps", "steps"]
#: The file in a run directory with the store's bookkeeping.
STORE_FILE = "runstore.json"
SCENE_FILE = "scene.toml"


class RunFailed(RuntimeError):
    """A run stopped (interrupted or failed); its checkpoint is left for a resume.

    Attributes:
        run_dir: the run directory.
        exit_code: the exit code of ``sdrepro run`` (1 failed/interrupted, 2 bad input).
    """

    def __init__(self, run_dir: Path, exit_code: int, message: str):
        self.run_dir = Path(run_dir)
        self.exit_code = int(exit_code)
        super().__init__(message)

    def __reduce__(self):  # picklable, so that it crosses a process pool (figure3 --jobs)
        return (type(self), (self.run_dir, self.exit_code, str(self)))

    @property
    def advice(self) -> str:
        """What to do next: resume (exit code 1), or not (2: the scene is the cause, and a
        rerun would replay the failure)."""
        if self.exit_code == 2:
            return "a rerun would replay this failure: the scene or this history is the cause (above)"
        return "rerun the same command to resume"


@dataclass(frozen=True)
class Fidelity:
    """A fidelity level: the numerics of a run as a function of its regime.

    Attributes:
        name: "paper", "standard" or "quick".
        integrator_ordered: the ``[integrator]`` table for ordered runs.
        integrator_disordered: the ``[integrator]`` table for disordered runs.
        t_inv: strain between rebuilds of (M_inf)^-1 [strain] (paper: 0.1).
        duration_ordered: T_s of an ordered run [strain] (paper: 500).
        duration_disordered: T_s of a disordered run [strain] (paper: 100-150; 150 here).
        quick: True when scripts should run their reduced rate sets.
        checkpoint_every: strain between checkpoints [strain].
        sample_every: strain between samples [strain].
        far_field_disordered: ``[effects.far_field]`` entries that disordered runs set on top
            of ``t_inv`` (e.g. ``{"t_inv": 0.01, "tol": 1e-6}``); empty: none.
    """

    name: str
    integrator_ordered: Mapping[str, Any]
    integrator_disordered: Mapping[str, Any]
    t_inv: float = 0.1
    duration_ordered: float = 500.0
    duration_disordered: float = 150.0
    quick: bool = False
    checkpoint_every: float = 10.0
    sample_every: float = 0.1
    far_field_disordered: Mapping[str, Any] = field(default_factory=dict)

    def far_field(self, disordered: bool) -> dict[str, Any]:
        """The ``[effects.far_field]`` entries of a run in the given regime (kind aside)."""
        out: dict[str, Any] = {"t_inv": self.t_inv}
        if disordered:
            out.update(self.far_field_disordered)
        return out

    def duration(self, disordered: bool) -> float:
        """T_s [strain] of a run in the given regime."""
        return self.duration_disordered if disordered else self.duration_ordered

    def overrides(self, disordered: bool) -> dict[str, Any]:
        """The scene fields this level sets, as dotted keys (``sdrepro run --set`` style)."""
        out: dict[str, Any] = {f"integrator.{k}": v for k, v in
                               (self.integrator_disordered if disordered
                                else self.integrator_ordered).items()}
        out.update({f"effects.far_field.{k}": v for k, v in self.far_field(disordered).items()})
        out["duration"] = self.duration(disordered)
        out["checkpoint_every"] = self.checkpoint_every
        out["sample_every"] = self.sample_every
        return out


#: The adaptive integrator's step caps [strain] at the standard level, ordered and disordered
#: runs, chosen from the accuracy atlas (issue 17 item 2; docs/findings.md, "Accuracy atlas"):
#: 4x the caps the atlas started from (1e-2, 1e-3). At the atlas's base they change no
#: observable (the Delta y_D growth rate 0.12528 against 0.12528 per strain, the same onsets
#: to the 0.1-strain sample) and, with the disordered far field below, the setting passes every
#: threshold of the rule (growth rate 2.08e-3, onset time 1.59e-3, eta-bar 1.2e-3 ordered and
#: 1.5e-3 disordered) in a third of the steps of a growth run; 10x fails on the growth rate
#: (7.2e-3): its 1e-2 steps reach T_inv = 0.01.
STANDARD_DT_MAX: dict[str, float] = {"ordered": 4e-2, "disordered": 4e-3}
_ADAPTIVE = {"name": "adaptive", "dt": 1e-4, "dt_min": 1e-9, "dt_max": STANDARD_DT_MAX["ordered"],
             "gap_fraction": 0.1, "atol": 1e-6}
_ADAPTIVE_DISORDERED = dict(_ADAPTIVE, dt_max=STANDARD_DT_MAX["disordered"])

#: The far field of the standard level's disordered runs, chosen from the accuracy atlas
#: (issue 17 item 2; docs/findings.md, "Accuracy atlas"): at the paper's T_inv = 0.1 the
#: Delta y_D growth rate at 20 1/s is 18 % low against T_inv -> 0 and the disordered eta-bar
#: 8.3e-3 off, both above a tenth of their spreads over histories (2.3e-3, 4.5e-3); at
#: T_inv = 0.01 they are 2.1e-3 and 1.1e-3 off. The Ewald tolerance 1e-6 changes no
#: observable beyond 4e-5 (atlas) and makes the ten-fold rebuilds cheaper. Ordered runs keep
#: T_inv = 0.1: their eta-bar is 1.2e-3 off there (the lubrication cutoff's), and T_inv = 0.01
#: would cost their 500-strain runs 2.6x (a steady 30-strain run at 10 1/s, side by side).
STANDARD_DISORDERED_FAR_FIELD: dict[str, Any] = {"t_inv": 0.01, "tol": 1e-6}

#: The fidelity levels (module docstring). ``paper`` follows section 3's
#: opening paragraph: AB4, dt = 1e-3 ordered / 7.8125e-6 disordered,
#: T_inv = 0.1, T_s = 500 ordered / 150 disordered.
FIDELITY: dict[str, Fidelity] = {
    "paper": Fidelity("paper", {"name": "ab4", "dt": 1e-3},
                      {"name": "ab4", "dt": 7.8125e-6}),
    "standard": Fidelity("standard", _ADAPTIVE, _ADAPTIVE_DISORDERED,
                         far_field_disordered=STANDARD_DISORDERED_FAR_FIELD),
    "quick": Fidelity("quick", _ADAPTIVE, _ADAPTIVE_DISORDERED, duration_ordered=30.0,
                      duration_disordered=20.0, quick=True, checkpoint_every=5.0,
                      far_field_disordered=STANDARD_DISORDERED_FAR_FIELD),
}
FIDELITY_NAMES = tuple(FIDELITY)


def is_disordered_rate(shear_rate: float) -> bool:
    """The disordered rule: overlap repulsion on for gdot > 10 1/s and for inf (module docstring).

    Args:
        shear_rate: gdot [1/s], or ``math.inf`` for hard spheres (gdot* = inf).
    """
    return bool(shear_rate > ORDERED_RATE_LIMIT)


def rate_label(shear_rate: float, prefix: str = "gdot") -> str:
    """A directory-safe label of a rate: 0.1 -> "gdot_0p1", 12 -> "gdot_12", inf -> "gdot_inf".
    """
    if shear_rate == math.inf:
        return f"{prefix}_inf"
    text = f"{shear_rate:g}".replace(".", "p").replace("-", "m").replace("+", "")
    return f"{prefix}_{text}"


def get_fidelity(fidelity) -> Fidelity:
    """The :class:`Fidelity` of a level name (or the level itself); names the field on a bad one."""
    if isinstance(fidelity, Fidelity):
        return fidelity
    if fidelity not in FIDELITY:
        raise ValueError(f"fidelity: unknown level {fidelity!r}; choose one of "
                         f"{', '.join(FIDELITY_NAMES)}")
    return FIDELITY[fidelity]


def paper_scene(shear_rate: float, fidelity="standard", *, n: int = 25, init: str = "lattice",
                seed: int | None = None, path: str | None = None, name: str | None = None,
                disordered: bool | None = None, duration: float | None = None,
                equilibration: float = 0.0, phi_a: float = 0.74) -> dict:
    """The scene dict of one run of the paper's model (section 2, table 1).

    N spheres at phi_a = 0.74, Ewald far field, exact lubrication (cutoff 4 a),
    electrostatics with tau = 47.656 (absent at gdot* = inf), overlap
    repulsion tau1 = 1e6, gdot1* = 1 when ``disordered``; the numerics from
    the fidelity level.

    Args:
        shear_rate: gdot [1/s] (> 0), or ``math.inf`` for hard spheres.
        fidelity: a :data:`FIDELITY` key or a :class:`Fidelity`.
        n: number of particles.
        init: "lattice", "random" (needs ``seed``) or "run" (needs ``path``,
            the source run directory).
        seed: seed of the random start.
        path: source run directory for ``init = "run"``.
        name: scene name (default ``rate_label(shear_rate)``).
        disordered: regime; default :func:`is_disordered_rate`.
        duration: T_s [strain]; default the level's for the regime.
        equilibration: T_e of the run's summary [strain] (the scripts compute
            T_e from the running average afterwards; 0 keeps every sample).
        phi_a: areal fraction.

    Returns:
        A nested dict in the TOML layout of :mod:`sdrepro.scene` (validated:
        :meth:`Scene.from_dict` accepts it).
    """
    if not (shear_rate > 0):
        raise ValueError(f"shear_rate: must be > 0 [1/s] or math.inf, got {shear_rate!r}")
    fid = get_fidelity(fidelity)
    dis = is_disordered_rate(shear_rate) if disordered is None else bool(disordered)
    particles: dict[str, Any] = {"n": int(n), "phi_a": float(phi_a), "init": init}
    if seed is not None:
        particles["seed"] = int(seed)
    if path is not None:
        particles["path"] = str(path)
    flow = {"gdot_star": "inf"} if shear_rate == math.inf else {"shear_rate": float(shear_rate)}
    effects: dict[str, Any] = {
        "stresslets": True,
        "far_field": {"kind": "ewald", **fid.far_field(dis)},
        "lubrication": {"form": "exact", "cutoff": 4.0},
    }
    if shear_rate != math.inf:
        effects["electrostatic"] = {"tau": 47.656}
    if dis:
        effects["overlap_repulsion"] = {"tau1": 1e6, "gdot1_star": 1.0}
    integ = dict(fid.integrator_disordered if dis else fid.integrator_ordered)
    T = fid.duration(dis) if duration is None else float(duration)
    d = {
        "name": name or rate_label(shear_rate),
        "duration": T,
        "equilibration": float(min(equilibration, T)),
        "sample_every": min(fid.sample_every, T),
        "checkpoint_every": fid.checkpoint_every,
        "observers": list(_OBSERVERS),
        "particles": particles,
        "flow": flow,
        "effects": effects,
        "integrator": integ,
    }
    Scene.from_dict(d)  # validate now: bad input fails here, naming the field
    return d


# ---------------------------------------------------------------------------
# TOML writing (the scene layout only: tables of scalars, lists of strings)
# ---------------------------------------------------------------------------


def _toml_value(path: str, v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v) or math.isinf(v):
            raise ValueError(f"{path}: {v!r} cannot be written to TOML; write \"inf\" as a string")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a TOML basic string is a JSON string for these characters
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(path, x) for x in v) + "]"
    raise ValueError(f"{path}: cannot write {type(v).__name__} to TOML; use numbers, "
                     "strings, booleans or lists")


def scene_to_toml(d: Mapping) -> str:
    """TOML text of a scene dict (``tomllib.loads`` gives ``d`` back)."""
    lines: list[str] = []

    def table(prefix: str, node: Mapping):
        scalars = [(k, v) for k, v in node.items() if not isinstance(v, Mapping)]
        subs = [(k, v) for k, v in node.items() if isinstance(v, Mapping)]
        if prefix and scalars:
            lines.append(f"\n[{prefix}]")
        for k, v in scalars:
            lines.append(f"{k} = {_toml_value(prefix + k, v)}")
        for k, v in subs:
            table(f"{prefix}.{k}" if prefix else k, v)

    table("", d)
    return "\n".join(lines).lstrip("\n") + "\n"


# ---------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------


@dataclass
class RunResult:
    """A complete run of the store.

    Attributes:
        run_dir: the run directory.
        scene: the scene it ran.
        summary: ``summary.json`` (eta_mean, eta_std_error, min_gap, steps, wall_s, ...).
        metadata: ``metadata.json`` (scene hash, steps, wall time, final strain).
        action: what :func:`ensure_run` did: "reused", "resumed" or "started"
            ("loaded" from :func:`load_run`).
        wall_s: wall time of the whole run, resumed segments included [s]
            (from ``metadata.json``; 0 for a run made elsewhere).
    """

    run_dir: Path
    scene: Scene
    summary: dict
    metadata: dict
    action: str = "loaded"
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def wall_s(self) -> float:
        return float(self.metadata.get("wall_s", self.summary.get("wall_s", 0.0)))

    @property
    def timeseries(self) -> dict[str, np.ndarray]:
        """Columns of ``timeseries.csv`` (``strain``, ``eta``, ``min_gap``, ...)."""
        if "ts" not in self._cache:
            path = self.run_dir / sio.OUTPUT_FILES["timeseries"]
            self._cache["ts"] = sio.read_timeseries_csv(path)
        return self._cache["ts"]

    @property
    def trajectory(self):
        """The sampled run as a :class:`sdrepro.analysis.trajectory.Trajectory`."""
        if "traj" not in self._cache:
            from sdrepro.analysis.trajectory import Trajectory

            self._cache["traj"] = Trajectory.from_npz(self.run_dir / sio.OUTPUT_FILES["trajectory"])
        return self._cache["traj"]

    @property
    def final_positions(self) -> np.ndarray:
        """(N, 2) positions [a] of the last sample."""
        return sio.load_final_positions(self.run_dir)

    @property
    def final_strain(self) -> float:
        """Strain [-] of the last sample."""
        return sio.load_final_strain(self.run_dir)

    @property
    def start_strain(self) -> float:
        """Strain [-] the run started at (0, or a continued run's final strain mod the period)."""
        return float(self.summary.get("start_strain", 0.0))

    @property
    def eta(self) -> tuple[np.ndarray, np.ndarray]:
        """(t, eta): strains counted from the run's start [strain], instantaneous eta [-]."""
        ts = self.timeseries
        return ts["strain"] - self.start_strain, ts["eta"]


def _read_json(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def _fingerprint(run_dir: Path) -> dict | None:
    """What identifies a complete run's final state: scene hash, duration, final strain."""
    summary = _read_json(run_dir / sio.OUTPUT_FILES["summary"])
    meta = _read_json(run_dir / sio.OUTPUT_FILES["metadata"])
    if summary is None or meta is None:
        return None
    return {"scene_hash": meta.get("scene_hash"), "duration": meta.get("scene", {}).get("duration"),
            "final_strain": meta.get("final_strain"), "steps": meta.get("steps")}


def _as_dict(scene) -> dict:
    if isinstance(scene, Scene):
        return scene.to_dict()
    if isinstance(scene, Mapping):
        return json.loads(json.dumps(scene))
    raise ValueError(f"scene: expected a Scene or a scene dict, got {type(scene).__name__}")


def plan_run(scene, run_dir) -> str:
    """What :func:`ensure_run` would do: "reuse", "resume" or "start" (module docstring)."""
    return _plan(_as_dict(scene), Path(run_dir))[0]


def _plan(d: dict, run_dir: Path):
    want = Scene.from_dict(d, base_dir=run_dir)
    upstream = None
    if want.particles.init == "run":
        upstream = _fingerprint(Path(want.particles.path))
        if upstream is None:
            raise SceneError("particles.path",
                             f"the source run {want.particles.path} is not complete",
                             "run the source first (ensure_run on it)")
    store = _read_json(run_dir / STORE_FILE)
    meta = _read_json(run_dir / sio.OUTPUT_FILES["metadata"])
    complete = ((run_dir / sio.OUTPUT_FILES["summary"]).is_file() and store is not None
                and bool(store.get("complete")))
    has_ckpt = (run_dir / sio.OUTPUT_FILES["checkpoint"]).is_file()
    same = (store is not None and meta is not None and store.get("scene_hash") == want.hash()
            and meta.get("scene_hash") == want.hash() and store.get("upstream") == upstream)
    if not same or not has_ckpt and not complete:
        return "start", want, upstream
    if complete and math.isclose(float(store.get("duration", -1)), want.duration, rel_tol=1e-12) \
            and math.isclose(float(store.get("equilibration", -1)), want.equilibration,
                             rel_tol=1e-12, abs_tol=1e-12):
        return "reuse", want, upstream
    if not has_ckpt:
        return "start", want, upstream
    done = float(meta.get("final_strain", 0.0)) - float(_read_json(
        run_dir / sio.OUTPUT_FILES["summary"]).get("start_strain", 0.0)) if complete else None
    if done is not None and done > want.duration * (1 + 1e-9):
        return "start", want, upstream  # a longer run than wanted: its samples differ
    return "resume", want, upstream


def ensure_run(scene, run_dir, *, progress: bool = True) -> RunResult:
    """Reuse, resume or start the run of ``scene`` in ``run_dir`` (module docstring).

    Args:
        scene: a :class:`sdrepro.scene.Scene` or a scene dict (TOML layout). A
            relative ``particles.path`` is taken relative to ``run_dir``.
        run_dir: the run directory (created).
        progress: show the tqdm progress bar of ``sdrepro run``.

    Returns:
        The complete :class:`RunResult`.

    Raises:
        SceneError: the scene is invalid, or its source run is not complete.
        RunFailed: the run was interrupted (Ctrl-C / SIGTERM) or failed; the
            checkpoint is kept, so calling again resumes it.
    """
    from sdrepro import driver

    run_dir = Path(run_dir)
    d = _as_dict(scene)
    action, want, upstream = _plan(d, run_dir)
    if action != "reuse":
        run_dir.mkdir(parents=True, exist_ok=True)
        scene_path = run_dir / SCENE_FILE
        sio.atomic_write_text(scene_path, scene_to_toml(d))
        loaded = load_scene(scene_path)
        if loaded.hash() != want.hash():  # pragma: no cover - writer bug guard
            raise RuntimeError(f"{scene_path}: the written scene does not read back equal")
        resume = action == "resume"
        # the equivalent command line, recorded in metadata.json
        command = ["sdrepro", "run", str(scene_path), "--out", str(run_dir),
                   "--resume" if resume else "--force"] + ([] if progress else ["--quiet"])
        if action == "start":
            (run_dir / STORE_FILE).unlink(missing_ok=True)
        else:  # an extension in progress is not a complete run, even if interrupted
            (run_dir / sio.OUTPUT_FILES["summary"]).unlink(missing_ok=True)
        sio.write_json(run_dir / STORE_FILE, {"scene_hash": want.hash(), "upstream": upstream,
                                              "duration": want.duration,
                                              "equilibration": want.equilibration,
                                              "complete": False})
        try:
            driver.run_scene(loaded, run_dir, resume=resume, force=not resume,
                             progress=progress, command=command)
        except (SceneError, sio.CheckpointError) as exc:
            raise RunFailed(run_dir, driver.EXIT_BAD_INPUT,
                            f"{run_dir}: bad input (exit code 2): {exc}") from exc
        except driver.RunError as exc:
            how = ("interrupted or failed, checkpoint kept - call again to resume"
                   if exc.exit_code == driver.EXIT_FAILED else "the scene is the cause")
            raise RunFailed(run_dir, exc.exit_code,
                            f"{run_dir}: the run stopped (exit code {exc.exit_code}: {how}): "
                            f"{exc}") from exc
        sio.write_json(run_dir / STORE_FILE, {"scene_hash": want.hash(), "upstream": upstream,
                                              "duration": want.duration,
                                              "equilibration": want.equilibration,
                                              "complete": True})
    result = load_run(run_dir)
    result.action = {"reuse": "reused", "resume": "resumed", "start": "started"}[action]
    return result


def is_complete(run_dir) -> bool:
    """True when ``run_dir`` holds a finished run (its summary is written last)."""
    return (Path(run_dir) / sio.OUTPUT_FILES["summary"]).is_file()


def stored_duration(run_dir) -> float | None:
    """The duration [strain] the store last asked of the run in ``run_dir`` (None: no run).

    Lets a script that extends runs (figure 3's "T_s = 500 while ordered")
    pick the extended duration again on a rerun, complete or interrupted.
    """
    store = _read_json(Path(run_dir) / STORE_FILE)
    return None if store is None else float(store.get("duration"))


def load_run(run_dir) -> RunResult:
    """The complete run in ``run_dir`` (no computation).

    Raises:
        ValueError: naming ``run_dir`` when it holds no complete run.
    """
    run_dir = Path(run_dir)
    summary = _read_json(run_dir / sio.OUTPUT_FILES["summary"])
    meta = _read_json(run_dir / sio.OUTPUT_FILES["metadata"])
    if summary is None or meta is None:
        raise ValueError(f"run_dir: {run_dir} holds no complete run (no summary.json); "
                         "make it with ensure_run")
    scene = Scene.from_dict(meta["scene"])
    return RunResult(run_dir, scene, summary, meta)
