"""The onset protocol of paper section 3.2 (figures 6-10) and its N-dependence (section 3.4,
figures 15-16).

Protocol (section 3.2): "the suspension was initially ordered but was subjected to
sustained supercritical shearing. The initial condition for these simulations was a
configuration from a simulation for which gdot = 10 s^-1 ... simulations were run for
supercritical shear rates of gdot = 12, 15, 20 and 100 s^-1 ... so that the onset of
disorder could be observed. In all cases, the additional repulsion ... was used"; figure 8
adds 30 s^-1; the 30 and 100 s^-1 runs "were repeated with Delta t = 1e-3 ... for 75 and 40
time units" without the repulsion (claim D4); O7 runs 10 s^-1 from a 5 s^-1 ordered start
for 6000 strain units and from a random start for 1500. Section 3.4 (figures 15-16) shears
N = 25, 36, 81, 100 at 20 s^-1 from "the highest shear rate for which the sliding layer
microstructure was maintained" (:func:`highest_ordered_rate`).

**Starts.** At ``paper`` / ``standard`` fidelity the ordered start is the sequential
protocol's stored run at that rate (section 3.1: figure 3's for N = 25, figure 14's for
N = 36, 81, 100; :func:`sequential_run`, under :func:`sdrepro.paths.figure_dir`). When it
is missing, :func:`ordered_start` raises :class:`MissingStart` naming the run and the make
target that makes it, unless the caller asks for the lattice fallback
(``OnsetConfig(lattice_fallback=True)``, the scripts' ``--lattice-start``): then a
warning is printed and the start's ``source`` says so in every verdict table. At
``quick`` fidelity the start is always a lattice run (the quick protocol's rule, recorded
the same way). The two starts differ in their seed of the instability (lattice layers
aligned to round-off, Delta y ~ 1e-14; figure 3's 10 s^-1 state ~6e-13), and a perfect
square lattice (N = 36, 100) slides affinely and never disorders.

**Times.** Every supercritical run starts at its parent's final strain; trajectories here
have ``t`` = strain since the rate was switched on, the paper's time axis (figures 6, 8,
9, 16).

**Rules.** Every claim-rule parameter (onset thresholds, doublet criterion, fit floors)
is read from ``reference_data/rules.toml`` ``[onset]`` (:class:`OnsetRules`); the run
lengths below are the protocol's.

Units: SD units (lengths in a, time in strain); shear rates in 1/s.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field, fields
from functools import lru_cache
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from sdrepro import paths
from sdrepro import runs as store
from sdrepro.analysis import Trajectory
from sdrepro.analysis import doublets as _doub
from sdrepro.analysis import growth as _grow
from sdrepro.analysis import onset as _onset
from sdrepro.analysis.trajectory import pair_separations
from sdrepro.validation import load_rules

FIDELITIES = store.FIDELITY_NAMES
#: Folder of the onset run store under the results root (``onset_runs[-<fidelity>]``).
RUNS_FOLDER = "onset_runs"

#: Rates of figure 6 (section 3.2) [1/s].
ONSET_RATES = (12.0, 15.0, 20.0, 100.0)
#: Rates of figure 8 (section 3.2: figure 6's and 30 s^-1) [1/s].
GROWTH_RATES = (12.0, 15.0, 20.0, 30.0, 100.0)
#: Strain units of each supercritical run (section 3.2, figures 6 and 8: onsets ~330 at
#: 12 s^-1 down to ~50 at 100 s^-1; figure 6's time axes reach 500, 400, 300 and 150).
#: quick: a fraction of that.
DURATIONS = {
    "paper": {12.0: 500.0, 15.0: 400.0, 20.0: 300.0, 30.0: 200.0, 100.0: 150.0},
    "standard": {12.0: 500.0, 15.0: 400.0, 20.0: 300.0, 30.0: 200.0, 100.0: 150.0},
    "quick": {12.0: 100.0, 15.0: 30.0, 20.0: 60.0, 30.0: 40.0, 100.0: 80.0},
}
#: Length of a lattice ordered start [strain]. paper: T_s = 500 (section 3). The lattice
#: relaxes to the sliding layers within ~2 units and is then periodic in strain (eta at
#: strains 10 and 20 of the N = 25, 10 s^-1 run agree to 1e-15): standard 50, quick 20.
ORDERED_DURATION = {"paper": 500.0, "standard": 50.0, "quick": 20.0}
#: D4 (section 3.2): dt = 1e-3 AB4, no overlap repulsion, 75 (30 s^-1) and 40 (100 s^-1)
#: strain units; quick: 40 and 40 (the quick 30 s^-1 run is 40 long).
D4_DURATIONS = {"paper": {30.0: 75.0, 100.0: 40.0}, "standard": {30.0: 75.0, 100.0: 40.0},
                "quick": {30.0: 40.0, 100.0: 40.0}}
#: Section 3.2 "run sufficiently long in time so that the onset of disorder could be
#: observed": at paper/standard fidelity a run with no onset, or fewer than POST_ONSET
#: strain units after it, is extended in steps of EXTEND_STEP up to EXTEND_FACTOR times
#: its DURATIONS length. POST_ONSET: the paper's 12 s^-1 run returns to order ~30 strain
#: after its onset (claim O6) and figure 7's instants reach onset + 15.
POST_ONSET = 60.0
EXTEND_STEP = 100.0
EXTEND_FACTOR = 2.0
#: O7 run lengths [strain] (section 3.2: 6000 from the 5 s^-1 start, 1500 from random).
O7_DURATIONS = {"paper": (6000.0, 1500.0), "standard": (6000.0, 1500.0), "quick": (300.0, 150.0)}
#: Random start of O7 (seed fixed for reproducibility).
O7_SEED = 1997
#: The command that runs O7's two runs (41 + 37 min at standard on 2 cores).
O7_COMMAND = "reproductions/figure6.py --o7 both"
#: Section 3.4 (figures 15-16): the supercritical rate, the paper's start rate per N
#: (10 s^-1 for N = 25, 81; 15 s^-1 for N = 36, 100) and the base length of the costly
#: N = 81, 100 runs (their disordered phase costs ~10x N = 25's per strain unit; the
#: paper's figure-15 instants are t = 118 and 41; extended until the onset is observed).
SIZE_RATE = 20.0
SIZE_START_RATE = {25: 10.0, 36: 15.0, 81: 10.0, 100: 15.0}
SIZE_BASE_LENGTH = {81: 150.0, 100: 150.0}


# ----------------------------------------------------------------------------- rules
@dataclass(frozen=True)
class OnsetRules:
    """The ``[onset]`` table of ``reference_data/rules.toml`` (meaning, unit and source of
    each field are there)."""

    eta0_skip: float
    onset_high_factor: float
    onset_low_factor: float
    onset_min_duration: float
    onset_reference_duration: float
    o1_margin: float
    o7_final_window: float
    doublet_window: tuple
    doublet_neighbour_cutoff: float
    doublet_max_layer_dy: float
    doublet_break_distance: float
    doublet_min_rotation_deg: float
    rotation_start_deg: float
    rotation_angle_deg: float
    growth_r2_min: float
    growth_min_points: int
    growth_min_decades: float
    rate_tie_sigma: float
    s6_factor: float
    s6_stability_model: str
    s6_mode: int
    fourier_f_max: float
    fourier_min_growth: float
    fourier_min_relative_amplitude: float
    fourier_background_factor: float
    fourier_last_window_end: float

    @classmethod
    def from_table(cls, table: Mapping) -> "OnsetRules":
        missing = [f.name for f in fields(cls) if f.name not in table]
        if missing:
            raise KeyError(f"reference_data/rules.toml [onset]: missing {', '.join(missing)}; "
                           "add them (value, unit, meaning, source)")
        kind = {"int": int, "float": float, "str": str}
        vals = {f.name: (tuple(float(x) for x in table[f.name].value) if f.type == "tuple"
                         else kind[f.type](table[f.name].value)) for f in fields(cls)}
        return cls(**vals)

    @property
    def criterion(self) -> _onset.OnsetCriterion:
        """The onset rule (:mod:`sdrepro.analysis.onset`) with these thresholds."""
        return _onset.OnsetCriterion(self.onset_high_factor, self.onset_low_factor,
                                     self.onset_min_duration, self.onset_reference_duration)

    @property
    def doublet_criterion(self) -> _doub.DoubletCriterion:
        """The doublet rule (:mod:`sdrepro.analysis.doublets`) with these lengths."""
        return _doub.DoubletCriterion(self.doublet_neighbour_cutoff, self.doublet_max_layer_dy,
                                      self.doublet_break_distance, self.doublet_min_rotation_deg)


#: OnsetRules fields whose value is a rule shared with the system-size claims, read from
#: ``[evaluators]`` of ``rules.toml`` (one entry each): field -> evaluators entry.
SHARED_RULES = {"growth_r2_min": "fit_r2_min", "growth_min_points": "min_fit_points",
                "growth_min_decades": "min_growth_decades", "s6_factor": "s6_factor"}


@lru_cache(maxsize=1)
def rules() -> OnsetRules:
    """:class:`OnsetRules` of the repository's ``rules.toml`` (read once): its ``[onset]``
    table plus the shared entries of ``[evaluators]`` (:data:`SHARED_RULES`)."""
    tables = load_rules()
    table = dict(tables["onset"])
    table.update({field: tables["evaluators"][name] for field, name in SHARED_RULES.items()})
    return OnsetRules.from_table(table)


# ----------------------------------------------------------------------------- inputs
@dataclass(frozen=True)
class OnsetConfig:
    """Where and how the onset protocol runs.

    Attributes:
        fidelity: a :data:`sdrepro.runs.FIDELITY` key.
        results: results root override (:func:`sdrepro.paths.results_root`).
        runs: run store override (default ``<results>/onset_runs[-<fidelity>]``).
        quiet: no engine progress bars.
        lattice_fallback: at paper/standard fidelity, start from a lattice run when the
            sequential protocol's run is missing (printed and recorded) instead of
            raising :class:`MissingStart`.
        history: the history (issue 14, :mod:`sdrepro.protocols.histories`): 0 is this
            protocol as it stands; k >= 1 perturbs every ordered start by history k's
            ~1e-10 a displacements (section 3.4) and seeds O7's random start O7_SEED + k.
    """

    fidelity: str = "standard"
    results: Path | None = None
    runs: Path | None = None
    quiet: bool = True
    lattice_fallback: bool = False
    history: int = 0

    def __post_init__(self):
        if self.fidelity not in store.FIDELITY:
            raise ValueError(f"fidelity: unknown level {self.fidelity!r}; choose one of "
                             f"{', '.join(FIDELITIES)}")
        if isinstance(self.history, bool) or not isinstance(self.history, int) or self.history < 0:
            raise ValueError(f"history: need an integer >= 0, got {self.history!r}")

    @property
    def quick(self) -> bool:
        return store.FIDELITY[self.fidelity].quick

    @property
    def runs_dir(self) -> Path:
        return Path(self.runs) if self.runs is not None else \
            paths.figure_dir(RUNS_FOLDER, self.fidelity, self.results)


class MissingStart(RuntimeError):
    """The sequential protocol's run a start needs is not complete.

    Attributes:
        run_dir: the missing run; target: the make target that makes it.
    """

    def __init__(self, run_dir: Path, target: str):
        self.run_dir, self.target = Path(run_dir), target
        super().__init__(f"ordered start {run_dir} is not complete: run `{target}` first "
                         "(or pass --lattice-start for a lattice start, recorded as such)")


# ----------------------------------------------------------------------------- results
@dataclass(frozen=True)
class RunData:
    """One finished run: its trajectory with ``t`` = strain since the run started.

    Attributes:
        name: run directory name; path: run directory.
        traj: :class:`Trajectory`; t_start: absolute strain of its first sample.
        wall_s: engine wall time [s] (0 if not recorded); reused: already complete.
    """

    name: str
    path: Path
    traj: Trajectory
    t_start: float
    wall_s: float
    reused: bool


@dataclass(frozen=True)
class OrderedStart:
    """An ordered start: the run, its rate [1/s], N, where it came from and eta_0.

    ``source``: "sequential" (the section 3.1 protocol's run), "lattice (quick fidelity)"
    or "lattice fallback"; ``note``: the sentence recorded in the verdict meta.
    """

    run: RunData
    rate: float
    n: int
    source: str
    note: str
    eta0: float

    @property
    def name(self) -> str:
        return self.run.name

    def record(self) -> dict:
        return {"run": self.run.name, "rate": self.rate, "n": self.n, "source": self.source,
                "note": self.note, "eta0": self.eta0, "length": float(self.run.traj.t[-1])}


@dataclass
class OnsetRuns:
    """Supercritical runs from one ordered start (figures 6, 7, 9).

    ``runs``, ``detection`` (:class:`sdrepro.analysis.onset.OnsetResult`) by rate [1/s].
    """

    start: OrderedStart
    runs: dict = field(default_factory=dict)
    detection: dict = field(default_factory=dict)

    @property
    def onsets(self) -> dict:
        return {g: r.onset for g, r in self.detection.items()}


@dataclass
class PairSeries:
    """The pair whose Delta y_D is followed in one run (figures 8, 16)."""

    run: RunData
    onset: float | None
    track: _doub.PairTrack
    how: str
    found: list
    t: np.ndarray
    delta_y: np.ndarray

    def info(self) -> dict:
        return {"run": self.run.name, "onset": self.onset, "pair": list(self.track.members),
                "how": self.how, "doublets_found": len(self.found),
                "initial_delta_y": float(self.track.delta_y[0])}


@dataclass
class GrowthRuns:
    """Figure 8: pair series by rate and the D4 reruns (``dt_check``: rate -> (reference
    (t, y), rerun (t, y)); ``d4_runs``: rate -> RunData)."""

    start: OrderedStart
    pairs: dict
    dt_check: dict | None
    d4_runs: dict


@dataclass
class SizeRun:
    """Figures 15-16, one N: start, rule that chose it, pair series and growth fit."""

    n: int
    start: OrderedStart
    start_rule: str
    pair: PairSeries
    fit: _grow.ExponentialFit | None

    def info(self) -> dict:
        return {"start": self.start.name, "start_rate": self.start.rate,
                "start_rule": self.start_rule, "start_source": self.start.source,
                "eta0": self.start.eta0, **self.pair.info(),
                "engine_wall_s": self.start.run.wall_s + self.pair.run.wall_s,
                "fitted_rate": None if self.fit is None else self.fit.rate}


# ----------------------------------------------------------------------------- runs
def _trajectory(run_dir: Path) -> tuple[Trajectory, float]:
    """A run's trajectory with ``t`` from its start, and the absolute strain of its first sample."""
    with np.load(run_dir / "trajectory.npz") as d:
        t = np.asarray(d["t"], dtype=float)
        traj = Trajectory.from_arrays(t - t[0], d["positions"], d["box"], d["offsets"],
                                      d["velocities"] if "velocities" in d.files else None,
                                      d["eta"] if "eta" in d.files else None)
    return traj, float(t[0])


def _data(res: store.RunResult) -> RunData:
    traj, t0 = _trajectory(res.run_dir)
    return RunData(res.run_dir.name, res.run_dir, traj, t0, res.wall_s, res.action == "reused")


def load_run(run_dir) -> RunData:
    """A stored run's :class:`RunData` read from its directory (``trajectory.npz``; the engine
    wall time from ``metadata.json``, 0 if absent), to analyse a run made elsewhere."""
    run_dir = Path(run_dir)
    f = run_dir / "trajectory.npz"
    if not f.is_file():
        raise FileNotFoundError(f"run_dir: no trajectory.npz in {run_dir}; pass a run's --out directory")
    meta = run_dir / "metadata.json"
    wall = float(json.loads(meta.read_text()).get("wall_s", 0.0)) if meta.is_file() else 0.0
    traj, t0 = _trajectory(run_dir)
    return RunData(run_dir.name, run_dir, traj, t0, wall, True)


def ensure(runs: Path, name: str, scene: dict, quiet: bool = True) -> RunData:
    """:func:`sdrepro.runs.ensure_run` of ``scene`` in ``runs/name``."""
    return _data(store.ensure_run(scene, Path(runs) / name, progress=not quiet))


def sequential_run(n: int, rate: float, fidelity: str, results=None) -> Path:
    """The sequential protocol's run (section 3.1) at ``rate`` for N particles: figure 3's
    store for N = 25, figure 14's for N = 36, 81, 100."""
    if n == 25:
        return paths.figure_dir("figure3", fidelity, results) / "runs" / store.rate_label(rate)
    return paths.figure_dir("figure14", fidelity, results) / "runs" / \
        store.rate_label(rate, f"n{n}_gdot")


def make_target(n: int, fidelity: str) -> str:
    """The make target that makes :func:`sequential_run`'s runs for N."""
    fid = "" if fidelity == "standard" else f" FIDELITY={fidelity}"
    return f"make figure3{fid}" if n == 25 else f"make figure14 FIG14_SIZES=25,{n}{fid}"


def ordered_eta(run: RunData, skip: float | None = None) -> float:
    """eta_0: mean eta of an ordered run after ``skip`` (rules ``eta0_skip``; at most half)."""
    skip = rules().eta0_skip if skip is None else skip
    t, eta = run.traj.t, run.traj.eta
    return float(np.mean(eta[t >= min(skip, t[-1] / 2)]))


def _source(start: RunData) -> dict:
    """``paper_scene`` keywords of a run starting from ``start``: its final state
    (``init = "run"``), or a history's perturbed copy of it (an ``.npz``, ``init = "file"``)."""
    init = "file" if start.path.is_file() else "run"
    return {"init": init, "path": str(start.path.resolve())}


def _for_history(cfg: OnsetConfig, start: OrderedStart) -> OrderedStart:
    """``start`` for ``cfg.history``: itself for history 0, else its final state with
    history k's perturbation (:func:`sdrepro.protocols.histories.perturbed_start_file`)."""
    if cfg.history == 0:
        return start
    from sdrepro.protocols import histories

    k = cfg.history
    path = histories.perturbed_start_file(start.run.path, k, Path(cfg.runs_dir) / "starts", start.n)
    run = RunData(f"{start.run.name}_h{k:02d}", path, start.run.traj, start.run.t_start,
                  start.run.wall_s, start.run.reused)
    scale = histories.history_config()["perturbation"]
    note = f"{start.note}; history {k}: its final state perturbed by N(0, {scale:g} a) per component"
    return OrderedStart(run, start.rate, start.n, f"{start.source} + history {k} perturbation",
                        note, start.eta0)


def ordered_start(cfg: OnsetConfig, rate: float = 10.0, n: int = 25) -> OrderedStart:
    """The ordered start at ``rate`` [1/s] for N particles (module docstring, **Starts**;
    perturbed for a history k >= 1, :func:`_for_history`).

    Raises:
        MissingStart: paper/standard fidelity, the sequential run is not complete and
            ``cfg.lattice_fallback`` is off.
    """
    name = f"n{n}_{store.rate_label(rate)}_ordered_{cfg.fidelity}"
    if cfg.quick:
        source, note = "lattice (quick fidelity)", (
            f"quick fidelity: lattice start run {ORDERED_DURATION[cfg.fidelity]:g} strain at "
            f"{rate:g} 1/s (the sequential protocol's state is used at paper/standard)")
        print(f"note: {note}", flush=True)
    else:
        seq = sequential_run(n, rate, cfg.fidelity, cfg.results)
        if store.is_complete(seq):
            run = _data(store.load_run(seq))
            return _for_history(cfg, OrderedStart(run, rate, n, "sequential",
                                                  f"sequential protocol run {seq}", ordered_eta(run)))
        if not cfg.lattice_fallback:
            raise MissingStart(seq, make_target(n, cfg.fidelity))
        source, note = "lattice fallback", (
            f"{seq} is not complete (`{make_target(n, cfg.fidelity)}` makes it); lattice "
            f"start instead of the sequential protocol's {rate:g} 1/s state (--lattice-start)")
        print(f"warning: {note}", file=sys.stderr)
    scene = store.paper_scene(rate, cfg.fidelity, n=n, init="lattice", disordered=False,
                              duration=ORDERED_DURATION[cfg.fidelity], name=name)
    run = ensure(cfg.runs_dir, name, scene, cfg.quiet)
    return _for_history(cfg, OrderedStart(run, rate, n, source, note, ordered_eta(run)))


def onset_of(run: RunData, eta0: float):
    """Onset [strain since the start] by the onset rule (:class:`OnsetRules`), or None."""
    return _onset.detect_onset(run.traj.t, run.traj.eta, rules().criterion,
                               eta_ordered=eta0).onset


def supercritical_name(rate: float, start: RunData, n: int = 25) -> str:
    """The run-store name of :func:`supercritical`'s run of ``start`` at ``rate`` [1/s]."""
    return f"n{n}_{store.rate_label(rate)}_from_{start.name}"


def supercritical(cfg: OnsetConfig, rate: float, start: RunData, n: int = 25,
                  duration: float | None = None, extend: bool | None = None) -> RunData:
    """Shear ``start``'s final state at ``rate`` [1/s] with the overlap repulsion on.

    ``extend`` (default: on except at quick fidelity and when ``duration`` is given):
    lengthen the run until its onset is observed (:data:`POST_ONSET`,
    :data:`EXTEND_STEP`, :data:`EXTEND_FACTOR`). A run extended before is reused at its
    extended length, so every script sees the same run.
    """
    runs = cfg.runs_dir
    name = supercritical_name(rate, start, n)
    base = DURATIONS[cfg.fidelity][rate] if duration is None else float(duration)
    if extend is None:
        extend = duration is None and not cfg.quick

    def scene_of(length: float) -> dict:
        return store.paper_scene(rate, cfg.fidelity, n=n, **_source(start), disordered=True,
                                 name=name, duration=length)

    length = base
    stored = store.stored_duration(Path(runs) / name)
    if extend and stored is not None and stored > base * (1 + 1e-12) and \
            store.plan_run(scene_of(stored), Path(runs) / name) in ("reuse", "resume"):
        length = stored  # extended before
    run = ensure(runs, name, scene_of(length), cfg.quiet)
    if not extend:
        return run
    eta0 = ordered_eta(start)
    cap = EXTEND_FACTOR * base
    while length < cap:
        onset = onset_of(run, eta0)
        if onset is not None and run.traj.t[-1] >= onset + POST_ONSET - 1e-9:
            break
        want = length + EXTEND_STEP if onset is None else max(length + 1.0, onset + POST_ONSET)
        length = float(min(cap, math.ceil(want / 10.0) * 10.0))
        print(f"{name}: {'no onset' if onset is None else f'onset {onset:.1f}'} by "
              f"{run.traj.t[-1]:.0f}; extending to {length:.0f} strain (section 3.2)", flush=True)
        run = ensure(runs, name, scene_of(length), cfg.quiet)
    return run


def d4_check(cfg: OnsetConfig, rate: float, start: RunData) -> RunData:
    """D4 rerun: AB4 dt = 1e-3, no overlap repulsion, ``D4_DURATIONS`` strain units; the far
    field of the supercritical run it is compared with (:func:`supercritical`, the
    disordered regime's), so that only the step and the repulsion differ (section 3.2)."""
    n = start.traj.n_particles
    name = f"n{n}_{store.rate_label(rate)}_d4_from_{start.name}"
    scene = store.paper_scene(rate, cfg.fidelity, n=n, **_source(start),
                              disordered=False, name=name,
                              duration=D4_DURATIONS[cfg.fidelity][rate])
    scene["integrator"] = {"name": "ab4", "dt": 1e-3}
    scene["effects"]["far_field"].update(store.get_fidelity(cfg.fidelity).far_field(True))
    return ensure(cfg.runs_dir, name, scene, cfg.quiet)


def _rate_task(item: tuple) -> dict:
    """One rate of :func:`run_onset` as a cluster task (module level: dask pickles it by
    reference): ``(cfg, rate)`` -> the supercritical run from the ordered start, extended
    as the protocol extends it. The start must be in the store already (:func:`run_onset`
    makes it first), so concurrent tasks only read it."""
    cfg, rate = item
    run = supercritical(cfg, rate, ordered_start(cfg).run)
    return {"rate": rate, "name": run.name, "length": float(run.traj.t[-1]), "wall_s": run.wall_s}


def run_onset(cfg: OnsetConfig, rates: Sequence[float] = ONSET_RATES, *,
              first_onset: bool = False, cluster=None) -> OnsetRuns:
    """Figure 6's protocol: the ordered 10 s^-1 start sheared at each rate; with
    ``first_onset`` stop after the first rate whose run shows an onset (figure 7).

    ``cluster`` (a :class:`sdrepro.ensemble.ClusterSpec`): the rates' runs, independent
    of each other, run there first (:func:`sdrepro.protocols.histories.run_independent`);
    not with ``first_onset``,
    whose later rates may never be needed."""
    from sdrepro.protocols.histories import run_independent

    start = ordered_start(cfg)
    if not first_onset:
        run_independent(_rate_task, [(cfg, float(g)) for g in rates], cluster,
                        f"{len(rates)} onset rates")
    out = OnsetRuns(start)
    for g in rates:
        run = supercritical(cfg, g, start.run)
        out.runs[g] = run
        out.detection[g] = _onset.detect_onset(run.traj.t, run.traj.eta, rules().criterion,
                                               eta_ordered=start.eta0)
        if first_onset and out.detection[g].onset is not None:
            break
    return out


def _o7_scenes(cfg: OnsetConfig, start5: RunData) -> dict:
    long_ordered, long_random = O7_DURATIONS[cfg.fidelity]
    name = f"n25_gdot_10_o7_from_{start5.name}"
    ordered = (name, store.paper_scene(10.0, cfg.fidelity, **_source(start5),
                                       duration=long_ordered, name=name))
    # random start with the overlap repulsion on. The paper's rate rule has none at 10 s^-1,
    # but without it our random start jams with overlapping pairs (gaps down to -3.6e-4 a,
    # eta 150-200) at 12-55 s per strain unit; the repulsion is the paper's device against
    # overlaps in disordered states (section 2) and negligible once the layers form (gaps >
    # 0.01, section 3.2 on D4), so it is on here, as for every disordered-regime run.
    name = f"n25_gdot_10_o7_random_repulsion_{cfg.fidelity}"
    random = (name, store.paper_scene(10.0, cfg.fidelity, init="random", seed=O7_SEED + cfg.history,
                                      duration=long_random, name=name, disordered=True))
    return {"ordered_start": ordered, "random_start": random}


def run_o7(cfg: OnsetConfig, which: str = "both") -> dict:
    """O7's runs at 10 s^-1: ``{"ordered_start": RunData, "random_start": RunData}``
    (``which = "ordered"``: the first only; the random start costs ~16 s per strain unit
    on 2 cores while it stays jammed)."""
    if which not in ("ordered", "both"):
        raise ValueError(f"which: expected 'ordered' or 'both', got {which!r}")
    start5 = ordered_start(cfg, rate=5.0)
    scenes = _o7_scenes(cfg, start5.run)
    keys = ("ordered_start",) if which == "ordered" else ("ordered_start", "random_start")
    return {k: ensure(cfg.runs_dir, scenes[k][0], scenes[k][1], cfg.quiet) for k in keys}


def stored_o7(cfg: OnsetConfig) -> tuple[dict, str]:
    """O7's two runs when both are complete in the store (nothing is computed):
    ``({"ordered_start": RunData, "random_start": RunData}, "")``, else ``({}, reason)``."""
    name5 = f"n25_{store.rate_label(5.0)}_ordered_{cfg.fidelity}"
    seq = sequential_run(25, 5.0, cfg.fidelity, cfg.results)
    if not cfg.quick and store.is_complete(seq):
        start5 = ordered_start(cfg, rate=5.0)          # loads the stored run
    elif (cfg.quick or cfg.lattice_fallback) and store.is_complete(cfg.runs_dir / name5):
        start5 = ordered_start(cfg, rate=5.0)          # reuses the stored lattice start
    else:
        where = cfg.runs_dir / name5 if cfg.quick else seq
        return {}, f"O7's 5 1/s ordered start {where} is not complete"
    scenes = _o7_scenes(cfg, start5.run)
    absent = [k for k, (name, scene) in scenes.items()
              if store.plan_run(scene, cfg.runs_dir / name) != "reuse"]
    if absent:
        return {}, f"{' and '.join(absent)} run(s) not complete in {cfg.runs_dir}"
    return {k: ensure(cfg.runs_dir, name, scene, True) for k, (name, scene) in scenes.items()}, ""


# ----------------------------------------------------------------------------- pairs
def choose_doublet(traj: Trajectory, onset):
    """The pair whose Delta y_D is followed (figures 8, 16) and how it was chosen.

    Rule: with an onset, the most rotated doublet of
    :func:`sdrepro.analysis.doublets.find_doublets` in ``onset + doublet_window``
    ("doublet"). Without an onset in the run, or no doublet there, the in-layer
    neighbour pair at t = 0 (the doublet criterion's candidate distances) with the
    largest final |dy| ("pre-onset pair"): in the linear regime every pair's Delta y
    follows the same unstable mode. The track ends when the pair first separates beyond
    ``doublet_break_distance``.

    Returns:
        ``(PairTrack, how, doublets_found)``.
    """
    r = rules()
    found = []
    if onset is not None:
        lo = max(0.0, onset + r.doublet_window[0])
        hi = min(float(traj.t[-1]), onset + r.doublet_window[1])
        found = _doub.find_doublets(traj, lo, hi, r.doublet_criterion)
    if found:
        best = _doub.select_doublet(found)
        track = _doub.track_pair(traj, best.i, best.j, break_distance=r.doublet_break_distance)
        return track, "doublet", found
    ii, jj, dr = pair_separations(traj.positions[0], traj.offsets[0], traj.hx, traj.hy)
    dist = np.hypot(dr[:, 0], dr[:, 1])
    cand = np.flatnonzero((dist < r.doublet_neighbour_cutoff)
                          & (np.abs(dr[:, 1]) < r.doublet_max_layer_dy))
    if cand.size == 0:
        raise ValueError(f"traj: no in-layer neighbour pair (distance < "
                         f"{r.doublet_neighbour_cutoff} a, |dy| < {r.doublet_max_layer_dy} a) "
                         "at t = 0")
    tracks = [_doub.track_pair(traj, int(ii[c]), int(jj[c]),
                               break_distance=r.doublet_break_distance) for c in cand]
    best = max(tracks, key=lambda tr: tr.delta_y[-1])
    return best, "pre-onset pair", found


def pair_track(run: RunData, i: int, j: int):
    """The pair (i, j) of ``run`` followed as :func:`choose_doublet` follows its pair (the
    rules' ``doublet_break_distance``)."""
    return _doub.track_pair(run.traj, int(i), int(j), break_distance=rules().doublet_break_distance)


def growth_series(track) -> tuple[np.ndarray, np.ndarray]:
    """``(t, Delta y_D)`` of a pair track without the samples where Delta y_D is exactly 0
    (an exactly aligned pair, e.g. at the unperturbed lattice start): log fits need y > 0."""
    keep = track.delta_y > 0.0
    return track.t[keep], track.delta_y[keep]


def fit_growth(t, y):
    """:func:`sdrepro.analysis.growth.growth_window` with the rules' R^2 and window floor
    (``growth_r2_min``, ``growth_min_points``); None if no window qualifies."""
    try:
        return _grow.growth_window(t, y, r2_min=rules().growth_r2_min,
                                   min_points=rules().growth_min_points)
    except ValueError:
        return None


def pair_series(run: RunData, eta0: float) -> PairSeries:
    """Onset, chosen pair and its Delta y_D series of one run."""
    onset = onset_of(run, eta0)
    track, how, found = choose_doublet(run.traj, onset)
    return PairSeries(run, onset, track, how, found, *growth_series(track))


def run_growth(cfg: OnsetConfig, rates: Sequence[float] = GROWTH_RATES, *,
               d4: bool = True) -> GrowthRuns:
    """Figure 8's protocol: the pairs of figure 6's runs and 30 s^-1, and the D4 reruns
    (the same pair followed in the dt = 1e-3 run)."""
    start = ordered_start(cfg)
    pairs = {g: pair_series(supercritical(cfg, g, start.run), start.eta0) for g in rates}
    dt_check, d4_runs = (None, {})
    if d4:
        dt_check = {}
        for g in D4_DURATIONS[cfg.fidelity]:
            chk = d4_check(cfg, g, start.run)
            i, j = pairs[g].track.members
            tr = _doub.track_pair(chk.traj, i, j, break_distance=rules().doublet_break_distance)
            dt_check[g] = ((pairs[g].t, pairs[g].delta_y), growth_series(tr))
            d4_runs[g] = chk
    return GrowthRuns(start, pairs, dt_check, d4_runs)


#: Figure 7: the paper's instants (t = 300, 315, 342, 344.6) relative to its onset ~330
#: (section 3.2), and the doublets shaded: those found in [onset - 15, onset + 5] (the
#: paper's figure 7 shades the doublets visible at 315 and later).
FIGURE7_INSTANTS = (300.0, 315.0, 342.0, 344.6)
PAPER_ONSET_12 = 330.0
FIGURE7_SHADE_WINDOW = (-15.0, 5.0)


@dataclass
class RotationRun:
    """Figure 7 / claim O8: the lowest rate whose run shows an onset (None: none did), its
    run and onset, the doublets of the doublet window and of the shading window, the most
    rotated one, its rotation strain (nan if none) and the sample indices of the panels."""

    start: OrderedStart
    rate: float | None
    run: RunData | None
    onset: float | None
    window: tuple = (math.nan, math.nan)
    found: list = field(default_factory=list)
    shaded: list = field(default_factory=list)
    best: _doub.PairTrack | None = None
    rotation_strain: float = math.nan
    panels: list = field(default_factory=list)


def run_rotation(cfg: OnsetConfig, rates: Sequence[float] = ONSET_RATES) -> RotationRun:
    """Figure 7's protocol: figure 6's runs in rate order up to the first with an onset;
    its doublets around the onset and the most rotated one's 90-degree rotation strain
    (rules ``doublet_window``, ``rotation_start_deg``, ``rotation_angle_deg``)."""
    r = rules()
    runs = run_onset(cfg, rates, first_onset=True)
    rate = next((g for g in runs.runs if runs.onsets[g] is not None), None)
    if rate is None:
        return RotationRun(runs.start, None, None, None)
    run, onset = runs.runs[rate], runs.onsets[rate]
    traj, t_end = runs.runs[rate].traj, float(runs.runs[rate].traj.t[-1])
    lo, hi = max(0.0, onset + r.doublet_window[0]), min(t_end, onset + r.doublet_window[1])
    found = _doub.find_doublets(traj, lo, hi, r.doublet_criterion)
    near = _doub.find_doublets(traj, max(0.0, onset + FIGURE7_SHADE_WINDOW[0]),
                               min(t_end, onset + FIGURE7_SHADE_WINDOW[1]), r.doublet_criterion)
    best = _doub.select_doublet(found) if found else None
    s90 = math.nan if best is None else _doub.rotation_strain(best, r.rotation_angle_deg,
                                                              r.rotation_start_deg)
    instants = [min(max(0.0, onset + (ti - PAPER_ONSET_12)), t_end) for ti in FIGURE7_INSTANTS]
    panels = [int(np.argmin(np.abs(traj.t - ti))) for ti in instants]
    return RotationRun(runs.start, rate, run, onset, (lo, hi), found,
                       sorted(_doub.doublet_members(near)), best, s90, panels)


@dataclass
class FourierRun:
    """Figures 9-10: the 12 s^-1 run, its onset, the particle outside every doublet of the
    doublet window, its cross-stream trajectory (t, y), the eq. (9) windows with their
    placement note, and the doublets found."""

    start: OrderedStart
    run: RunData
    onset: float | None
    particle: int
    t: np.ndarray
    y: np.ndarray
    windows: list
    note: str
    found: list


def fourier_windows_for(t_end: float, onset) -> tuple[list, str]:
    """The eq. (9) windows for a run ending at ``t_end`` with an onset (or None): shifted by
    ``onset - 330`` (the paper's position relative to its onset), or, without a usable
    onset, so that the last ends at the run's end (rules ``fourier_last_window_end``)."""
    from sdrepro.analysis import fourier as _four

    if onset is not None and onset + (_four.PAPER_WINDOW_START - _four.PAPER_ONSET_12) >= 0.0:
        return _four.fourier_windows(onset=onset), f"relative to the onset {onset:.1f} (paper 330)"
    shift = t_end - rules().fourier_last_window_end
    w = _four.fourier_windows(start=_four.PAPER_WINDOW_START + shift)
    return w, "no usable onset: last window ends at the run's end"


def run_fourier(cfg: OnsetConfig, rate: float = 12.0) -> FourierRun:
    """Figures 9-10's protocol on figure 6's 12 s^-1 run (section 3.2, eq. (9))."""
    from sdrepro.analysis import fourier as _four

    start = ordered_start(cfg)
    run = supercritical(cfg, rate, start.run)
    onset = onset_of(run, start.eta0)
    traj, r = run.traj, rules()
    found = []
    if onset is not None:
        lo = max(0.0, onset + r.doublet_window[0])
        found = _doub.find_doublets(traj, lo, min(float(traj.t[-1]), onset + r.doublet_window[1]),
                                    r.doublet_criterion)
    particle = _doub.particles_not_in_doublets(traj.n_particles, found)[0]
    t, y = _four.cross_stream_trajectory(traj, particle)
    windows, note = fourier_windows_for(float(t[-1]), onset)
    return FourierRun(start, run, onset, particle, t, y, windows, note, found)


def stability_growth_rates(rates) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-stable sigma_r [gdot] of the section 3.3 model (rules ``s6_stability_model``,
    ``s6_mode``) at ``rates`` and on a 1..120 1/s curve (claim S6, figure 12)."""
    from sdrepro import stability as st
    from sdrepro.parameters import paper_values

    pv = paper_values()
    layer = st.SlidingLayer(tau=pv.tau, phi_a=pv.phi_a, lubrication=rules().s6_stability_model)
    jac = layer.jacobian()
    curve = np.geomspace(1.0, 120.0, 80)
    mode = rules().s6_mode
    s_curve = st.sweep(layer, curve, pv.gdot_star_per_gdot, jac=jac).eigenvalues[:, mode]
    s_at = st.sweep(layer, np.asarray(rates, float), pv.gdot_star_per_gdot,
                    jac=jac).eigenvalues[:, mode]
    return s_at, curve, s_curve


# ----------------------------------------------------------------------------- sizes
def sequential_outcome(res: store.RunResult, n: int) -> tuple[bool, bool]:
    """``(disordered, kept_layers)`` of a sequential run: the disorder rule of the sequential
    protocol (section 3.1), :func:`sdrepro.protocols.sequential.analyse_run`."""
    from sdrepro.protocols.sequential import analyse_run

    row = analyse_run(res, n=n)
    return bool(row["disordered"]), bool(row["ordered"])


def highest_ordered_rate(n: int, fidelity: str, results=None,
                         outcome: Callable = sequential_outcome) -> float:
    """Section 3.4's start rate for N: "the highest shear rate for which the sliding layer
    microstructure was maintained". At paper/standard fidelity, the rate just below the
    order-to-disorder transition of the sequential protocol's stored runs (in the order of
    :data:`sdrepro.runs.PAPER_RATES`, up to the first missing one); with no transition
    among them, the highest stored rate that kept its layers; with none, the paper's
    :data:`SIZE_START_RATE`. ``outcome(run, n) -> (disordered, kept_layers)``."""
    if store.FIDELITY[fidelity].quick:
        return SIZE_START_RATE[n]
    from sdrepro.evaluate import critical_shear_rate

    dis, kept = {}, {}
    for g in store.PAPER_RATES:
        d = sequential_run(n, g, fidelity, results)
        if not store.is_complete(d):
            break
        dis[g], kept[g] = outcome(store.load_run(d), n)
    crit = critical_shear_rate(dis, kept)
    below = [g for g in kept if kept[g] and g < crit]
    return max(below) if below else SIZE_START_RATE[n]


def size_start_rates(cfg: OnsetConfig, sizes: Sequence[int],
                     start_rates: Mapping[int, float] | None = None) -> dict[int, float]:
    """The start rate of each N of :func:`run_sizes`: ``start_rates[N]`` or
    :func:`highest_ordered_rate` (checked: N among :data:`SIZE_START_RATE`)."""
    bad = [n for n in sizes if n not in SIZE_START_RATE]
    if bad:
        raise ValueError(f"sizes: {bad} not among {sorted(SIZE_START_RATE)}; pick from those")
    forced = dict(start_rates or {})
    if set(forced) - set(SIZE_START_RATE):
        raise ValueError(f"start_rates: N must be among {sorted(SIZE_START_RATE)}")
    return {n: forced.get(n) or highest_ordered_rate(n, cfg.fidelity, cfg.results) for n in sizes}


def _size_run(cfg: OnsetConfig, n: int, rate0: float) -> tuple[OrderedStart, RunData]:
    """N's ordered start at ``rate0`` and its run at :data:`SIZE_RATE` (:func:`run_sizes`)."""
    start = ordered_start(cfg, rate=rate0, n=n)
    base = None if cfg.quick else SIZE_BASE_LENGTH.get(n)
    return start, supercritical(cfg, SIZE_RATE, start.run, n=n, duration=base,
                                extend=None if base is None else True)


def _size_task(item: tuple) -> dict:
    """One N of :func:`run_sizes` as a cluster task: ``(cfg, n, rate0)``. Each N has its own
    start and run folders, so the tasks share nothing."""
    cfg, n, rate0 = item
    _, run = _size_run(cfg, n, rate0)
    return {"n": n, "name": run.name, "length": float(run.traj.t[-1]), "wall_s": run.wall_s}


def check_starts(cfg: OnsetConfig, starts: Mapping[int, float]) -> None:
    """Raise :class:`MissingStart` for the first ``{N: rate}`` start whose sequential run
    is missing, before any work (an ensemble checks this before it schedules its
    histories). Nothing to check at quick fidelity or with the lattice fallback."""
    if cfg.quick or cfg.lattice_fallback:
        return
    for n, rate in starts.items():
        seq = sequential_run(n, rate, cfg.fidelity, cfg.results)
        if not store.is_complete(seq):
            raise MissingStart(seq, make_target(n, cfg.fidelity))


def run_sizes(cfg: OnsetConfig, sizes: Sequence[int],
              start_rates: Mapping[int, float] | None = None, *, cluster=None) -> dict:
    """Figures 15-16's protocol: for each N, the ordered start at ``start_rates[N]`` or
    :func:`highest_ordered_rate`, sheared at :data:`SIZE_RATE` until the onset is observed
    (N = 81, 100 from a :data:`SIZE_BASE_LENGTH` base at paper/standard); returns
    ``{N: SizeRun}``. ``cluster``: the sizes, independent of each other, run there first
    (:func:`sdrepro.protocols.histories.run_independent`)."""
    from sdrepro.protocols.histories import run_independent

    forced = dict(start_rates or {})
    rates0 = size_start_rates(cfg, sizes, forced)
    check_starts(cfg, rates0)
    run_independent(_size_task, [(cfg, n, rates0[n]) for n in sizes], cluster, f"{len(sizes)} sizes")
    out = {}
    for n in sizes:
        start, run = _size_run(cfg, n, rates0[n])
        pair = pair_series(run, start.eta0)
        rule = "--start-rates" if n in forced else "highest_ordered_rate"
        out[n] = SizeRun(n, start, rule, pair, fit_growth(pair.t, pair.delta_y))
    return out


# ----------------------------------------------------------------------------- scripts
def parser(description: str, figure: str, internal_runs: str | None = None) -> argparse.ArgumentParser:
    """The onset scripts' common options: ``--fidelity``, ``--results``, ``--runs``,
    ``--out``, ``--lattice-start``, ``--quiet``, ``--no-plot``, and the ensemble options
    ``--histories``, ``--scheduler``, ``--workers`` (:func:`dispatch_histories`;
    ``internal_runs``: what ``--workers`` runs on a cluster with ``--histories 1``,
    :func:`sdrepro.protocols.histories.internal_cluster`)."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--fidelity", choices=FIDELITIES, default="standard")
    p.add_argument("--results", default=None,
                   help="results root (default: sdrepro.paths.results_root())")
    p.add_argument("--runs", default=None,
                   help="run store shared by figures 6-10, 15-16 (default "
                        "<results>/onset_runs[-<fidelity>])")
    p.add_argument("--out", default=None,
                   help=f"output folder (default <results>/{figure}[-<fidelity>])")
    p.add_argument("--lattice-start", action="store_true",
                   help="paper/standard: start from a lattice run (recorded in the verdicts) "
                        "when the sequential protocol's run is missing, instead of an error")
    p.set_defaults(figure=figure)
    p.add_argument("--verbose", action="store_true", default=True,
                   help="engine progress bars (the default)")
    p.add_argument("--quiet", dest="verbose", action="store_false", help="no progress bars")
    p.add_argument("--no-plot", action="store_true")
    from sdrepro.protocols import histories

    histories.add_history_options(p, internal_runs)
    return p


def config(args) -> OnsetConfig:
    """:class:`OnsetConfig` of parsed :func:`parser` arguments."""
    return OnsetConfig(args.fidelity, args.results, None if args.runs is None else Path(args.runs),
                       not args.verbose, args.lattice_start, getattr(args, "history", None) or 0)


def dispatch_histories(args, argv, script, starts: Callable[[OnsetConfig], Mapping[int, float]] | None = None):
    """The ensemble path of an onset script (``--histories K >= 2``: K perturbation
    histories, :func:`sdrepro.protocols.histories.dispatch`, each with its own run store);
    None for the single-history path.

    Before any history is scheduled, the ordered starts the histories perturb must be in
    the store (:func:`check_starts`; ``starts(cfg)`` gives them, default N = 25 at
    10 s^-1): a missing one raises :class:`MissingStart` (exit 2 by :func:`run_main`)
    instead of failing every history on the cluster."""
    from sdrepro.protocols import histories

    if args.histories is not None and args.histories >= 2 and args.history is None:
        cfg = config(args)
        check_starts(cfg, {25: 10.0} if starts is None else starts(cfg))
    return histories.dispatch_or_exit(args, argv, script, args.figure, onset_runs=True)


def output_dir(args) -> Path:
    """``--out``, else ``<results>/<figure>[-<fidelity>]`` (made)."""
    out = Path(args.out) if args.out else paths.figure_dir(args.figure, args.fidelity,
                                                           args.results)
    out.mkdir(parents=True, exist_ok=True)
    return out


class Clock:
    """Wall time of a script (reported in ``verdicts.json`` meta)."""

    def __init__(self):
        self.t0 = time.perf_counter()

    @property
    def seconds(self) -> float:
        return time.perf_counter() - self.t0


def finite_or_none(x):
    """JSON-friendly number (None for nan/inf/None)."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def write_csv(path: Path, header: list, rows) -> None:
    """Small CSV writer (numbers with 10 significant digits), written atomically."""
    from sdrepro.validation import atomic_write_text

    def fmt(v):
        if v is None:
            return ""
        if isinstance(v, (float, np.floating)):
            return f"{float(v):.10g}"
        return str(v)
    lines = [",".join(header)] + [",".join(fmt(v) for v in r) for r in rows]
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, "\n".join(lines) + "\n")


def run_main(main) -> int:
    """Run a script's ``main``: an interrupted run (``RunFailed``, checkpoint kept, exit 1) or a
    missing start (:class:`MissingStart`, exit code 2) ends it with what to do."""
    prog = Path(sys.argv[0]).name
    try:
        return main()
    except store.RunFailed as exc:
        print(f"{prog}: {exc}\n{prog}: {exc.advice}.", file=sys.stderr)
        return 1
    except MissingStart as exc:  # a precondition, not a claim that misses: exit 2
        print(f"{prog}: {exc}", file=sys.stderr)
        return 2
