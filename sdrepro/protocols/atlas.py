"""The accuracy atlas (issue 17 items 1-2): error and cost of every numerical knob.

For each knob of :data:`KNOBS` (integrator, T_inv, Ewald truncation tolerance, z-cell,
lubrication form and cutoff, Ewald splitting parameter, near-contact gap floor) and each
of its values, the atlas runs the observables of
:data:`OBSERVABLES` with the ``standard`` fidelity level of :mod:`sdrepro.runs` (the
*base*) changed in that one knob, and compares each with the same observable at the
*reference* setting (:data:`REFERENCE`: every knob at its most accurate value at once).
A point is ``{knob, value, observable, error, reference, wall_s, steps}``: the relative
error ``|x - x_ref| / |x_ref|`` and the engine wall time and step count of the runs that
measured ``x``. Every knob's list holds the base value, so the base point (one run,
reused by the run store) appears on every knob.

Knobs go through the scene (:mod:`sdrepro.scene`): each value is a set of dotted scene
keys. The Ewald splitting parameter is ``effects.far_field.xi_cell_factor`` (lambda h,
lambda = xi_cell_factor / h [1/a]; base 3 = ``far_field.XI_CELL_FACTOR``): M_inf does not
depend on it to the Ewald tolerance (an invariance), so its points measure what the
tolerance leaves and the cost of moving work between the real and reciprocal sums. The
near-contact gap floor is ``effects.lubrication.min_gap`` [a] (base 1e-12 =
``two_sphere.MIN_GAP``): pairs closer than it are evaluated at r = 2 + min_gap; it acts
only on runs whose gaps go below it (the disordered runs with overlap repulsion), not to
be confused with the adaptive step control's ``engine.GAP_FLOOR``. Both bases are the
scene defaults, left out of the canonical scene, so the base runs are the other knobs'
base runs; the reference keeps them at the base too (there is no more accurate split,
and a smaller floor than 1e-12 is refused).

Observables (run lengths in :class:`AtlasConfig`, SD units: strain, a):

* ``eta_ordered`` — eta-bar at 10 1/s from the perturbed lattice of
  :func:`sdrepro.protocols.accuracy.perturbed_lattice`, over t >= T_e (deterministic:
  compared directly);
* ``eta_disordered`` — eta-bar at 20 1/s (overlap repulsion on) from the random start of
  seed ``SEED_HARD_SPHERE``, over a short run (compared directly: over so short a run the
  settings' trajectories have not yet decorrelated; the runs are the same start);
* ``onset_time`` — the onset (rules ``[onset]``, :func:`sdrepro.protocols.onset.onset_of`)
  at 20 1/s from one ordered state (the base 10 1/s run's end) with K seeded perturbations
  of amplitude ``perturbation`` [a]: chaotic, so the median over the K histories is
  compared with the reference's median, and the reference's spread is recorded
  (``--full`` only: :data:`DEFAULT_OBSERVABLES`);
* ``growth_rate`` — the Delta y_D growth rate of one short run from the ordered state with
  a small perturbation, in the linear regime, on the pair and fit window that the
  reference's run chooses (:func:`measure_growth_rate`; deterministic: compared directly);
* ``floquet`` — the leading in-layer Floquet exponent of the sheared N = 25 square lattice
  at 20 1/s (:func:`sdrepro.floquet.lattice_floquet`, deterministic; its integrator knob
  is AB4's dt, :data:`FLOQUET_INTEGRATOR`, since a finite-difference monodromy needs a
  fixed-step flow map).

Every point is one JSON file under ``<out>/points/`` written atomically; a point on disk
whose spec matches is not recomputed, and the runs resume through the run store, so an
interrupted ``make accuracy`` continues where it stopped.

The paper's numerical checks N1 and N2 (section 3, opening paragraph) are judged here
(:func:`numerics_verdicts`); N3 is judged by ``reproductions/parameters.py``.
"""
from __future__ import annotations

import hashlib
import json
import math
import re
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from sdrepro import io as sio
from sdrepro import runs as rs
from sdrepro.analysis.growth import fit_exponential
from sdrepro.analysis.timeseries import block_average_detail
from sdrepro.ensemble import history_seeds
from sdrepro.protocols import histories as hist
from sdrepro.protocols import onset as on
from sdrepro.protocols.accuracy import perturbed_lattice
from sdrepro.protocols.sequential import SEED_HARD_SPHERE, SEED_SEQUENTIAL
from sdrepro.scene import Scene
from sdrepro.validation import VerdictTable, atomic_write_text, judge

__all__ = ["KnobValue", "Knob", "AtlasConfig", "Point", "KNOBS", "REFERENCE", "BASE",
           "OBSERVABLES", "apply_overrides", "scene_for", "point_spec",
           "run_point", "run_atlas", "pareto_front", "plot_pareto", "numerics_verdicts",
           "choose_standard", "eta_statistical_error", "ensemble_statistics", "render_markdown", "update_readme",
           "POINT_KEYS", "DEFAULT_OBSERVABLES", "merged_points", "distinct_wall_s", "Measurement",
           "MEASURE", "FLOQUET_INTEGRATOR", "FLOQUET_REFERENCE", "dominant_knob"]

OBSERVABLES = ("eta_ordered", "eta_disordered", "onset_time", "growth_rate", "floquet")
#: What the default ``make accuracy`` runs. The onset time needs >= 45 strain units per
#: history at 20 1/s times K histories, and the growth rate ~40 (from a 1e-3 a perturbation
#: Delta y_D rises above the layered state's own periodic Delta y ~ 1e-2 only after ~20
#: strain units; a 10-unit run gives no fit window), each ~2-3 min on a loaded 2-core
#: machine, times 13 settings: ``--full`` only (or ``--observables growth_rate --knobs t_inv``).
DEFAULT_OBSERVABLES = ("eta_ordered", "eta_disordered", "floquet")
#: The keys every atlas point has (issue 17 item 1) and the extras it may carry.
POINT_KEYS = ("knob", "value", "observable", "error", "reference", "wall_s", "steps")

#: The atlas's origin, every knob's "base" value: the standard level as it was before the
#: atlas chose one (the adaptive integrator, T_inv = 0.1 and Ewald tolerance 1e-10 in both
#: regimes). Pinned, so that the points keep their meaning when ``FIDELITY["standard"]``
#: takes the atlas's choice; it enters the spec of every point made from runs (not the Floquet ones).
#: The adaptive integrator of the pre-atlas standard: step caps 1e-2 ordered, 1e-3 disordered [strain].
_PRE_ATLAS_INTEGRATOR = {"name": "adaptive", "dt": 1e-4, "dt_min": 1e-9, "dt_max": 1e-2,
                         "gap_fraction": 0.1, "atol": 1e-6}
ATLAS_BASE = replace(rs.FIDELITY["standard"], name="atlas-base", far_field_disordered={},
                     integrator_ordered=_PRE_ATLAS_INTEGRATOR,
                     integrator_disordered=dict(_PRE_ATLAS_INTEGRATOR, dt_max=1e-3))
_ORD_INT = dict(ATLAS_BASE.integrator_ordered)
_DIS_INT = dict(ATLAS_BASE.integrator_disordered)


# ----------------------------------------------------------------------------- knobs
@dataclass(frozen=True)
class KnobValue:
    """One value of a knob: the dotted scene keys it sets, per regime.

    Attributes:
        knob: the knob's name; value: its label (what the figures print).
        ordered, disordered: dotted scene keys -> value for ordered / disordered runs
            (``"integrator"`` replaces the whole integrator table).
        base: True for the base (standard) value.
        costly: left out of the onset/growth runs (tens of strain units) unless ``--full``
            (AB4 at the paper's disordered dt, ~1.3e5 steps per strain unit).
    """

    knob: str
    value: str
    ordered: Mapping[str, Any] = field(default_factory=dict)
    disordered: Mapping[str, Any] = field(default_factory=dict)
    base: bool = False
    costly: bool = False

    def overrides(self, disordered: bool) -> dict:
        return dict(self.disordered if disordered else self.ordered)

    @property
    def slug(self) -> str:
        return "base" if self.base else _slug(f"{self.knob}-{self.value}")


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9.+-]+", "_", text).strip("_")


def _both(key: str, value) -> dict:
    return {"ordered": {key: value}, "disordered": {key: value}}


def _integ(label: str, **kw) -> KnobValue:
    return KnobValue("integrator", label, {"integrator": dict(_ORD_INT, **kw)},
                     {"integrator": dict(_DIS_INT, **kw)})


@dataclass(frozen=True)
class Knob:
    """A knob: its scene field(s) and its values (default run; ``full_values`` with --full)."""

    name: str
    scene_field: str
    values: tuple
    full_values: tuple = ()

    def chosen(self, full: bool) -> tuple:
        return self.values + (self.full_values if full else ())


def _base(knob: str, label: str) -> KnobValue:
    return KnobValue(knob, f"{label} (base)", base=True)


KNOBS: tuple[Knob, ...] = (
    Knob("integrator", "integrator.{name,dt,atol,dt_max}", (
        _base("integrator", "adaptive atol 1e-6"),
        KnobValue("integrator", "ab4 paper dt", {"integrator": {"name": "ab4", "dt": 1e-3}},
                  {"integrator": {"name": "ab4", "dt": 7.8125e-6}}, costly=True),
        _integ("adaptive atol 1e-5", atol=1e-5),
        _integ("rosenbrock", name="rosenbrock"),
        # the step caps (ordered 1e-2, disordered 1e-3): the disordered runs' steps sit at theirs
        KnobValue("integrator", "adaptive dt_max x2", {"integrator": dict(_ORD_INT, dt_max=2e-2)},
                  {"integrator": dict(_DIS_INT, dt_max=2e-3)}),
        KnobValue("integrator", "adaptive dt_max x4", {"integrator": dict(_ORD_INT, dt_max=4e-2)},
                  {"integrator": dict(_DIS_INT, dt_max=4e-3)}),
        KnobValue("integrator", "adaptive dt_max x10", {"integrator": dict(_ORD_INT, dt_max=1e-1)},
                  {"integrator": dict(_DIS_INT, dt_max=1e-2)}),
    ), (
        _integ("adaptive atol 1e-7", atol=1e-7),
    )),
    Knob("t_inv", "effects.far_field.t_inv", (
        _base("t_inv", "0.1"),
        KnobValue("t_inv", "0.02", **_both("effects.far_field.t_inv", 0.02)),
        KnobValue("t_inv", "0.05", **_both("effects.far_field.t_inv", 0.05)),
        KnobValue("t_inv", "1", **_both("effects.far_field.t_inv", 1.0)),
        # the reference's T_inv alone: the growth rate converges only there (findings)
        KnobValue("t_inv", "0.01", **_both("effects.far_field.t_inv", 0.01)),
    ), (KnobValue("t_inv", "0.3", **_both("effects.far_field.t_inv", 0.3)),)),
    Knob("ewald_tol", "effects.far_field.tol", (
        _base("ewald_tol", "1e-10"),
        KnobValue("ewald_tol", "1e-6", **_both("effects.far_field.tol", 1e-6)),
        KnobValue("ewald_tol", "1e-12", **_both("effects.far_field.tol", 1e-12)),
    ), (KnobValue("ewald_tol", "1e-8", **_both("effects.far_field.tol", 1e-8)),)),
    Knob("z_cell", "effects.far_field.z_cell_factor", (
        _base("z_cell", "100 h"),
        KnobValue("z_cell", "25 h", **_both("effects.far_field.z_cell_factor", 25.0)),
        KnobValue("z_cell", "200 h", **_both("effects.far_field.z_cell_factor", 200.0)),
    ), (KnobValue("z_cell", "50 h", **_both("effects.far_field.z_cell_factor", 50.0)),)),
    Knob("lub_form", "effects.lubrication.form", (
        _base("lub_form", "exact"),
        KnobValue("lub_form", "lubrication", **_both("effects.lubrication.form", "lubrication")),
        KnobValue("lub_form", "singular", **_both("effects.lubrication.form", "singular")),
    )),
    Knob("lub_cutoff", "effects.lubrication.cutoff", (
        _base("lub_cutoff", "4 a"),
        KnobValue("lub_cutoff", "2.5 a", **_both("effects.lubrication.cutoff", 2.5)),
        KnobValue("lub_cutoff", "5 a", **_both("effects.lubrication.cutoff", 5.0)),
    ), (KnobValue("lub_cutoff", "3 a", **_both("effects.lubrication.cutoff", 3.0)),)),
    # lambda h: 0.5x and 2x the base (2x = 6 is lambda = 0.58/a at N = 25, inside the scene's
    # XI_MAX = 0.6/a); 0.25x with --full
    Knob("ewald_splitting", "effects.far_field.xi_cell_factor", (
        _base("ewald_splitting", "lambda h 3"),
        KnobValue("ewald_splitting", "lambda h 1.5", **_both("effects.far_field.xi_cell_factor", 1.5)),
        KnobValue("ewald_splitting", "lambda h 6", **_both("effects.far_field.xi_cell_factor", 6.0)),
    ), (KnobValue("ewald_splitting", "lambda h 0.75",
                  **_both("effects.far_field.xi_cell_factor", 0.75)),)),
    Knob("gap_floor", "effects.lubrication.min_gap", (
        _base("gap_floor", "1e-12 a"),
        KnobValue("gap_floor", "1e-9 a", **_both("effects.lubrication.min_gap", 1e-9)),
        KnobValue("gap_floor", "1e-6 a", **_both("effects.lubrication.min_gap", 1e-6)),
        KnobValue("gap_floor", "1e-4 a", **_both("effects.lubrication.min_gap", 1e-4)),
    ), (KnobValue("gap_floor", "1e-3 a", **_both("effects.lubrication.min_gap", 1e-3)),)),
)

BASE = KnobValue("base", "standard", base=True)

#: Joint changes suggested by the one-knob points (issue 17 item 2): the knobs that carry the
#: base's error (T_inv for the disordered eta and the Floquet exponent, the lubrication
#: cutoff for the ordered eta) tightened together, the ones that cost without changing
#: anything loosened. Measured as their own points (knob "candidate") on the default
#: observables (all with ``--full``).
_CUT5 = {"effects.lubrication.cutoff": 5.0}
_ADOPTED_FAR = {f"effects.far_field.{k}": v for k, v in rs.STANDARD_DISORDERED_FAR_FIELD.items()}
#: The candidate that ``FIDELITY["standard"]`` adopted (:data:`sdrepro.runs.STANDARD_DT_MAX`,
#: :data:`sdrepro.runs.STANDARD_DISORDERED_FAR_FIELD`): the base's step caps x4 in both regimes
#: and the far field rebuilt every 0.01 strain in disordered runs. The ordered eta-bar meets its
#: threshold at T_inv 0.1 (1.2e-3 against 4.5e-3, set by the lubrication cutoff), so the
#: ten-fold builds are paid only where the growth rate is made; the caps change no observable
#: at the base and the disordered steps sit at them.
ADOPTED = KnobValue("candidate", "dt_max x4 + disordered: T_inv 0.01 + tol 1e-6",
                    {"integrator": dict(_ORD_INT, dt_max=rs.STANDARD_DT_MAX["ordered"])},
                    {**_ADOPTED_FAR, "integrator": dict(_DIS_INT, dt_max=rs.STANDARD_DT_MAX["disordered"])})
CANDIDATES = (
    KnobValue("candidate", "T_inv 0.05 + cutoff 5 a",
              {"effects.far_field.t_inv": 0.05, **_CUT5}, {"effects.far_field.t_inv": 0.05, **_CUT5}),
    KnobValue("candidate", "T_inv 0.02 + cutoff 5 a",
              {"effects.far_field.t_inv": 0.02, **_CUT5}, {"effects.far_field.t_inv": 0.02, **_CUT5}),
    KnobValue("candidate", "T_inv 0.02 + cutoff 5 a + atol 1e-5 + tol 1e-6",
              {"effects.far_field.t_inv": 0.02, **_CUT5, "effects.far_field.tol": 1e-6,
               "integrator": dict(_ORD_INT, atol=1e-5)},
              {"effects.far_field.t_inv": 0.02, **_CUT5, "effects.far_field.tol": 1e-6,
               "integrator": dict(_DIS_INT, atol=1e-5)}),
    # the growth rate passes the rule only at T_inv 0.01 (findings); the Ewald tolerance,
    # which changes no observable at 1e-6, makes its ten-fold more far-field builds cheaper
    KnobValue("candidate", "T_inv 0.01 + tol 1e-6",
              {"effects.far_field.t_inv": 0.01, "effects.far_field.tol": 1e-6},
              {"effects.far_field.t_inv": 0.01, "effects.far_field.tol": 1e-6}),
    # the standard before the step caps were raised (adopted until the dt_max points)
    KnobValue("candidate", "disordered: T_inv 0.01 + tol 1e-6", {}, _ADOPTED_FAR),
    # the step caps change no observable at the base (the integrator knob's dt_max points)
    # and the disordered runs' steps sit at theirs: the far field above with both caps raised;
    # x10 fails on the growth rate (its 1e-2 steps reach T_inv = 0.01)
    ADOPTED,
    KnobValue("candidate", "dt_max x10 + disordered: T_inv 0.01 + tol 1e-6",
              {"integrator": dict(_ORD_INT, dt_max=10 * _ORD_INT["dt_max"])},
              {**_ADOPTED_FAR, "integrator": dict(_DIS_INT, dt_max=10 * _DIS_INT["dt_max"])}),
)
#: The reference: every knob at its most accurate value together (adaptive atol 1e-8,
#: T_inv 0.01, Ewald tol 1e-12, z-cell 200 h, exact lubrication with cutoff 5 a: the scene
#: refuses a cutoff above h/2 = 5.15 a at N = 25, so the issue's 6 a is out of reach).
_REF_KEYS = {"effects.far_field.t_inv": 0.01, "effects.far_field.tol": 1e-12,
             "effects.far_field.z_cell_factor": 200.0, "effects.lubrication.cutoff": 5.0}
REFERENCE = KnobValue("reference", "reference", {"integrator": dict(_ORD_INT, atol=1e-8), **_REF_KEYS},
                      {"integrator": dict(_DIS_INT, atol=1e-8), **_REF_KEYS})

#: The N1/N2 settings (paper section 3, opening paragraph).
N1_SETTINGS = {
    "ab4_dt1e-3": KnobValue("N1", "ab4 dt 1e-3", {"integrator": {"name": "ab4", "dt": 1e-3}}),
    "ab4_dt5e-4": KnobValue("N1", "ab4 dt 5e-4", {"integrator": {"name": "ab4", "dt": 5e-4}}),
    "ab4_dt1e-3_tinv0.05": KnobValue("N1", "ab4 dt 1e-3 T_inv 0.05",
                                     {"integrator": {"name": "ab4", "dt": 1e-3},
                                      "effects.far_field.t_inv": 0.05}),
}
N2_SETTINGS = {
    "ab4_dt7.8125e-6": KnobValue("N2", "ab4 dt 7.8125e-6", disordered={"integrator": {"name": "ab4", "dt": 7.8125e-6}}),
    "ab4_dt3.90625e-6": KnobValue("N2", "ab4 dt 3.90625e-6", disordered={"integrator": {"name": "ab4", "dt": 3.90625e-6}}),
}


# ----------------------------------------------------------------------------- config
@dataclass(frozen=True)
class AtlasConfig:
    """Run lengths [strain] and history counts of the atlas (the default fits
    ``make accuracy`` in ~20 min on 2 cores; :meth:`full` is the long version).

    Attributes:
        out: output folder (``results/accuracy``).
        full: the long version (more knob values, longer runs, AB4 on onset runs).
        ordered_duration, ordered_t_e: the 10 1/s run and the start of its average.
        disordered_duration: the 20 1/s run from the random start.
        onset_duration, onset_perturbation: each onset history at 20 1/s from the ordered
            state, and the amplitude [a] of its seeded uniform displacement.
        growth_duration, growth_perturbation: the growth-rate run (linear regime).
        histories: K, onset histories per setting (the reference: ``reference_histories``).
        n2_duration: the hard-sphere runs of N2.
        stat_duration: the base-setting 20 1/s run whose block-average error of eta-bar
            is scaled to 150 strain units (:func:`eta_statistical_error`).
        observables: which observables to run.
        knobs: which knobs to run (None: all of :data:`KNOBS`).
    """

    out: Path
    full: bool = False
    ordered_duration: float = 4.0
    ordered_t_e: float = 2.0
    disordered_duration: float = 0.5
    onset_duration: float = 45.0
    onset_perturbation: float = 0.02
    growth_duration: float = 40.0
    growth_perturbation: float = 1e-3
    histories: int = 2
    reference_histories: int = 3
    n2_duration: float = 0.1
    stat_duration: float = 10.0
    observables: tuple = DEFAULT_OBSERVABLES
    knobs: tuple | None = None

    def __post_init__(self):
        for name in ("ordered_duration", "disordered_duration", "onset_duration",
                     "onset_perturbation", "growth_duration", "growth_perturbation",
                     "n2_duration", "stat_duration"):
            if not float(getattr(self, name)) > 0:
                raise ValueError(f"{name}: must be > 0, got {getattr(self, name)!r}")
        if not 0 <= self.ordered_t_e < self.ordered_duration:
            raise ValueError(f"ordered_t_e: must be in [0, ordered_duration), got {self.ordered_t_e}")
        if int(self.histories) < 1 or int(self.reference_histories) < 2:
            raise ValueError("histories: give >= 1 (reference_histories >= 2, for a spread)")
        bad = [o for o in self.observables if o not in OBSERVABLES]
        if bad:
            raise ValueError(f"observables: unknown {bad}; choose from {OBSERVABLES}")
        names = [k.name for k in KNOBS] + ["candidate"]
        bad = [k for k in (self.knobs or ()) if k not in names]
        if bad:
            raise ValueError(f"knobs: unknown {bad}; choose from {names}")

    @classmethod
    def long(cls, out: Path) -> "AtlasConfig":
        """The ``--full`` version: 20-strain ordered runs, 2-strain disordered ones, 4/6
        histories, N2 over 1 strain, the 150-strain statistics run."""
        return cls(Path(out), full=True, ordered_duration=20.0, ordered_t_e=5.0,
                   disordered_duration=2.0, onset_duration=60.0, growth_duration=40.0,
                   histories=4, reference_histories=6, n2_duration=1.0, stat_duration=150.0,
                   observables=OBSERVABLES)

    def history_count(self, kv: KnobValue) -> int:
        return self.reference_histories if kv is REFERENCE or kv.knob == "reference" \
            else self.histories

    @property
    def runs(self) -> Path:
        return Path(self.out) / "runs"


# ----------------------------------------------------------------------------- scenes
def apply_overrides(d: dict, overrides: Mapping[str, Any]) -> dict:
    """A copy of scene dict ``d`` with dotted keys set (validated by :class:`Scene`)."""
    d = json.loads(json.dumps(d))
    for key, value in overrides.items():
        node = d
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
        node[parts[-1]] = json.loads(json.dumps(value))
    Scene.from_dict(d)  # a bad override fails here, naming the field
    return d


def scene_for(kv: KnobValue, rate: float, *, disordered: bool, duration: float, name: str,
              sample_every: float, **init) -> dict:
    """The base (standard) scene at ``rate`` with ``kv``'s overrides."""
    d = rs.paper_scene(rate, ATLAS_BASE, disordered=disordered, duration=duration, name=name,
                       **init)
    d["sample_every"] = sample_every
    d["checkpoint_every"] = max(duration / 4.0, sample_every)
    return apply_overrides(d, kv.overrides(disordered))


# ----------------------------------------------------------------------------- measurements
@dataclass
class Measurement:
    """One observable at one setting: value (median over histories for chaotic ones), the
    per-history values, engine wall time [s] and steps summed over its runs."""

    value: float | None
    values: list
    wall_s: float
    steps: int
    detail: dict = field(default_factory=dict)


def _run(d: dict, run_dir: Path) -> rs.RunResult:
    return rs.ensure_run(d, run_dir, progress=False)


def _mean_after(res: rs.RunResult, t_e: float) -> float:
    t, eta = res.eta
    return float(np.mean(eta[t >= t_e - 1e-9]))


def _steps(res: rs.RunResult) -> int:
    return int(res.metadata.get("steps") or 0)


def measure_eta_ordered(kv: KnobValue, cfg: AtlasConfig) -> Measurement:
    p = perturbed_lattice(cfg.runs / "starts")
    d = scene_for(kv, 10.0, disordered=False, duration=cfg.ordered_duration,
                  name=f"atlas-ordered-{kv.slug}", sample_every=0.05, init="file", path=str(p))
    res = _run(d, cfg.runs / "eta_ordered" / kv.slug)
    v = _mean_after(res, cfg.ordered_t_e)
    return Measurement(v, [v], res.wall_s, _steps(res))


def measure_eta_disordered(kv: KnobValue, cfg: AtlasConfig, rate: float = 20.0,
                           duration: float | None = None, folder: str = "eta_disordered") -> Measurement:
    duration = cfg.disordered_duration if duration is None else duration
    d = scene_for(kv, rate, disordered=True, duration=duration,
                  name=f"atlas-{folder}-{kv.slug}", sample_every=min(0.01, duration / 10),
                  init="random", seed=SEED_HARD_SPHERE)
    res = _run(d, cfg.runs / folder / kv.slug)
    v = _mean_after(res, 0.0)
    return Measurement(v, [v], res.wall_s, _steps(res), {"duration": duration})


def ordered_state(cfg: AtlasConfig) -> tuple[Path, float]:
    """The one ordered state every onset run starts from: the base 10 1/s run's end
    (``eta_ordered``'s base run), and its eta-bar (eta_0 of the onset rule)."""
    measure_eta_ordered(BASE, cfg)
    res = rs.load_run(cfg.runs / "eta_ordered" / BASE.slug)
    return res.run_dir, _mean_after(res, cfg.ordered_t_e)


def _perturbed_start(cfg: AtlasConfig, seed: int, eps: float) -> Path:
    """The ordered state with a seeded uniform displacement of amplitude ``eps`` [a]
    (layer gaps are ~0.06 a: eps must stay well below, or the start overlaps)."""
    src, _ = ordered_state(cfg)
    folder = cfg.runs / "starts"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"ordered_10_eps{eps:g}_seed{seed}.npz"
    if not path.is_file():
        x = sio.load_final_positions(src)
        rng = np.random.default_rng(seed)
        sio.write_npz(path, {"positions": x + eps * rng.uniform(-1.0, 1.0, x.shape)})
    return path.resolve()


def _supercritical(kv: KnobValue, cfg: AtlasConfig, seed: int, eps: float, duration: float,
                   folder: str):
    start = _perturbed_start(cfg, seed, eps)
    d = scene_for(kv, 20.0, disordered=True, duration=duration,
                  name=f"atlas-{folder}-{kv.slug}-s{seed}", sample_every=0.1, init="file",
                  path=str(start))
    run = on.ensure(cfg.runs / folder / kv.slug, f"s{seed}", d)
    return run, rs.load_run(run.path)


def _median(xs) -> float | None:
    f = [x for x in xs if x is not None and math.isfinite(x)]
    return float(np.median(f)) if len(f) == len(xs) and f else None


def measure_onset_time(kv: KnobValue, cfg: AtlasConfig) -> Measurement:
    """Median onset [strain since the rate switch] over the setting's histories (chaotic:
    each history is the ordered state plus its own seeded perturbation of
    ``onset_perturbation``); None when a history shows no onset within the run."""
    _, eta0 = ordered_state(cfg)
    onsets, wall, steps = [], 0.0, 0
    for seed in history_seeds(SEED_SEQUENTIAL, cfg.history_count(kv)):
        run, res = _supercritical(kv, cfg, seed, cfg.onset_perturbation, cfg.onset_duration, "onset")
        wall += res.wall_s
        steps += _steps(res)
        onsets.append(on.onset_of(run, eta0))
    return Measurement(_median(onsets), onsets, wall, steps, {"eta0": eta0})


def _growth_reference(cfg: AtlasConfig):
    """The reference setting's growth-rate run, its followed pair (:func:`on.pair_series`)
    and its fit (:func:`on.fit_growth`, None without a window): the pair and window every
    setting's growth rate is measured on; and eta_0 of the ordered state (the onset rule's)."""
    _, eta0 = ordered_state(cfg)
    run, res = _supercritical(REFERENCE, cfg, SEED_SEQUENTIAL, cfg.growth_perturbation,
                              cfg.growth_duration, "growth")
    ps = on.pair_series(run, eta0)
    return run, res, ps, on.fit_growth(ps.t, ps.delta_y), eta0


def measure_growth_rate(kv: KnobValue, cfg: AtlasConfig) -> Measurement:
    """The Delta y_D growth rate [1/strain] in the linear regime, on the reference's pair and
    window: one history (the ordered state plus a ``growth_perturbation`` displacement,
    the same for every setting), ``growth_duration`` strain units at 20 1/s; the pair
    (i, j) that :func:`sdrepro.protocols.onset.pair_series` follows in the reference run,
    tracked in this setting's run, fitted by :func:`sdrepro.analysis.growth.fit_exponential`
    over the reference's fit window (:func:`sdrepro.protocols.onset.fit_growth`).

    Deterministic, so compared directly; but only with the pair and the window held fixed:
    each setting's own choice (its own onset, hence its own pair and window) made the
    error a property of the choice (docs/findings.md, "Accuracy atlas": at T_inv 0.1 the
    40-strain run shows no onset, so another pair was followed, a 11 % "error" that the
    fixed pair and window resolve into T_inv's own convergence). The setting's free fit
    is kept in ``detail``.
    """
    ref_run, ref_res, ref_ps, ref_fit, eta0 = _growth_reference(cfg)
    if kv is REFERENCE:
        run, res = ref_run, ref_res
    else:
        run, res = _supercritical(kv, cfg, SEED_SEQUENTIAL, cfg.growth_perturbation,
                                  cfg.growth_duration, "growth")
    own = on.pair_series(run, eta0)
    own_fit = on.fit_growth(own.t, own.delta_y)
    detail = {"pair": [int(ref_ps.track.i), int(ref_ps.track.j)], "pair_rule": ref_ps.how,
              "own_fit": None if own_fit is None else {
                  "rate": own_fit.rate, "window": [own_fit.t_start, own_fit.t_stop],
                  "pair": [int(own.track.i), int(own.track.j)], "pair_rule": own.how}}
    v = None
    if ref_fit is not None:
        t, y = on.growth_series(on.pair_track(run, ref_ps.track.i, ref_ps.track.j))
        detail["window"] = [ref_fit.t_start, ref_fit.t_stop]
        try:
            fit = fit_exponential(t, y, ref_fit.t_start, ref_fit.t_stop)
        except ValueError as exc:  # the pair separated before the window's end
            detail["no_fit"] = str(exc)
        else:
            v = float(fit.rate)
            detail.update(stderr=fit.stderr, r2=fit.r2, n_points=fit.n_points)
    return Measurement(v, [v], res.wall_s, _steps(res), detail)


#: The Floquet exponent's integrator knob: AB4 at fixed dt (its finite-difference monodromy
#: needs a smooth flow map, which an adaptive step choice is not), and its reference dt.
FLOQUET_INTEGRATOR = (
    _base("integrator", "ab4 dt 1e-3"),
    KnobValue("integrator", "ab4 dt 2e-3", {"integrator": {"name": "ab4", "dt": 2e-3}}),
    KnobValue("integrator", "ab4 dt 5e-4", {"integrator": {"name": "ab4", "dt": 5e-4}}),
)
FLOQUET_REFERENCE = KnobValue("reference", "reference", {"integrator": {"name": "ab4", "dt": 2.5e-4},
                                                         **_REF_KEYS})
#: Shear rate [1/s] and N of the Floquet observable (the square lattice's exponent,
#: :func:`sdrepro.floquet.lattice_floquet`, issue 15).
FLOQUET_RATE, FLOQUET_N = 20.0, 25


def measure_floquet(kv: KnobValue, cfg: AtlasConfig) -> Measurement:
    """The leading in-layer Floquet exponent [1/strain] of the sheared N = 25 lattice at
    20 1/s (:func:`sdrepro.floquet.lattice_floquet`; deterministic), with ``kv``'s
    overrides on :func:`sdrepro.floquet.floquet_scene`. Not stored as runs (a few flow
    maps of one period); the point file is the checkpoint."""
    from sdrepro import floquet as fq

    if kv is REFERENCE:
        kv = FLOQUET_REFERENCE
    over = kv.overrides(False)
    if kv.knob not in ("integrator", "reference"):
        over.pop("integrator", None)  # a candidate's adaptive integrator: AB4 dt 1e-3 here
    d = apply_overrides(fq.floquet_scene(FLOQUET_RATE, FLOQUET_N).to_dict(), over)
    res = fq.lattice_floquet(FLOQUET_RATE, FLOQUET_N, scene=Scene.from_dict(d))
    v = float(res.leading_exponent)
    return Measurement(v, [v], float(res.wall_s), int(res.counts.get("steps", 0)),
                       {"sector": res.leading_sector})


MEASURE: dict[str, Callable[[KnobValue, AtlasConfig], Measurement]] = {
    "eta_ordered": measure_eta_ordered, "eta_disordered": measure_eta_disordered,
    "onset_time": measure_onset_time, "growth_rate": measure_growth_rate,
    "floquet": measure_floquet,
}


# ----------------------------------------------------------------------------- points
@dataclass
class Point:
    """One atlas point (issue 17 item 1): ``error`` = |x - x_ref| / |x_ref| (None when either
    is missing, e.g. no onset within the run); ``wall_s``, ``steps``: the runs measuring x."""

    knob: str
    value: str
    observable: str
    error: float | None
    reference: float | None
    wall_s: float
    steps: int
    measured: float | None = None
    values: list = field(default_factory=list)
    reference_values: list = field(default_factory=list)
    spec: str = ""
    detail: dict = field(default_factory=dict)


#: Observables whose measurement changed after points were stored: version 2 of the growth
#: rate is measured on the reference's pair and window (:func:`measure_growth_rate`);
#: version 2 of the onset time pairs the histories (:data:`PAIRED`).
MEASURE_VERSIONS = {"growth_rate": 2, "onset_time": 2}


def point_spec(kv: KnobValue, observable: str, cfg: AtlasConfig) -> str:
    """Hash of what determines a point: the setting's overrides and the observable's run
    lengths (a point on disk with another spec is recomputed)."""
    lengths = {k: v for k, v in asdict(cfg).items()
               if k not in ("out", "observables", "full", "knobs")}
    ref = FLOQUET_REFERENCE if observable == "floquet" else REFERENCE
    spec = {"ord": kv.overrides(False), "dis": kv.overrides(True),
            "obs": observable, "cfg": lengths, "ref": ref.overrides(False),
            "ref_dis": ref.overrides(True)}
    if observable != "floquet":  # the origin of the runs (the Floquet scene is its own)
        spec["base"] = asdict(ATLAS_BASE)
    if observable in MEASURE_VERSIONS:  # a changed measurement recomputes its points (runs reused)
        spec["version"] = MEASURE_VERSIONS[observable]
    blob = json.dumps(spec, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _point_path(cfg: AtlasConfig, observable: str, kv: KnobValue) -> Path:
    return Path(cfg.out) / "points" / observable / f"{_slug(kv.knob)}={_slug(kv.value)}.json"


def _load_point(path: Path, spec: str) -> Point | None:
    try:
        d = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if d.get("spec") != spec:
        return None
    return Point(**d)


def _rel(x, ref) -> float | None:
    if x is None or ref is None or not math.isfinite(x) or ref == 0:
        return None
    return abs(x - ref) / abs(ref)


#: Observables measured over seeded histories whose seeds are shared by every setting
#: (history k is ``history_seeds(SEED_SEQUENTIAL, K)[k]`` for all): their error pairs the
#: setting's history k with the reference's history k.
PAIRED = ("onset_time",)


def _paired_rel(values, ref_values) -> float | None:
    """Median over the shared histories of |x_k - ref_k| / |ref_k| (None when a history
    has no value). Comparing the medians of K = 2 and 3 histories instead measures how the
    median moves with K: the reference's onsets 21.5, 31.4, 30.5 give 30.5 against 26.5 for
    the first two, an "error" of 13 % with the numerics unchanged."""
    k = min(len(values), len(ref_values))
    errs = [_rel(x, r) for x, r in zip(values[:k], ref_values[:k])]
    if not errs or any(e is None for e in errs):
        return None
    return float(np.median(errs))


def run_point(kv: KnobValue, observable: str, cfg: AtlasConfig, reference: Measurement | None = None,
              *, measure: Callable | None = None, log=print) -> Point:
    """The point of ``kv`` on ``observable``: read from disk when its spec matches (resume),
    else measured (and the reference, unless given) and written atomically."""
    spec = point_spec(kv, observable, cfg)
    path = _point_path(cfg, observable, kv)
    done = _load_point(path, spec)
    if done is not None:
        return done
    measure = measure or MEASURE[observable]
    if callable(reference):
        reference = reference()
    ref = reference if reference is not None else measure(REFERENCE, cfg)
    m = measure(kv, cfg)
    err = _paired_rel(m.values, ref.values) if observable in PAIRED else _rel(m.value, ref.value)
    pt = Point(kv.knob, kv.value, observable, err, ref.value, float(m.wall_s),
               int(m.steps), m.value, list(m.values), list(ref.values), spec, dict(m.detail))
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(asdict(pt), indent=1, default=float) + "\n")
    err = "n/a" if pt.error is None else f"{pt.error:.2e}"
    log(f"  {observable:15s} {kv.knob:11s} {kv.value:24s} error {err:>9s}  "
        f"{pt.wall_s:7.1f} s  {pt.steps} steps")
    return pt


def selected_values(cfg: AtlasConfig, observable: str) -> list[KnobValue]:
    out = []
    for knob in KNOBS:
        if cfg.knobs is not None and knob.name not in cfg.knobs:
            continue
        if observable == "floquet" and knob.name == "integrator":
            out.extend(FLOQUET_INTEGRATOR)
            continue
        for kv in knob.chosen(cfg.full):
            if kv.costly and observable in ("onset_time", "growth_rate") and not cfg.full:
                continue
            out.append(kv)
    if cfg.knobs is None or "candidate" in cfg.knobs:
        # on the default observables; on every observable with --full or when asked for
        if cfg.full or observable in DEFAULT_OBSERVABLES or cfg.knobs is not None:
            out.extend(CANDIDATES)
    return out


def run_atlas(cfg: AtlasConfig, log=print) -> list[Point]:
    """Every point of every observable (resuming), then ``atlas.json`` and the figures."""
    points: list[Point] = []
    for obs in cfg.observables:
        t0 = time.time()
        cache: dict = {}

        def measure(kv, cfg, _m=MEASURE[obs], _cache=cache):
            key = json.dumps([kv.knob == "reference", kv.overrides(False), kv.overrides(True)],
                             sort_keys=True)
            if key not in _cache:
                _cache[key] = _m(kv, cfg)
            return _cache[key]

        def reference(_measure=measure, _obs=obs, _cache=cache):
            if "ref" not in _cache:
                _cache["ref"] = reference_measurement(_obs, cfg, _measure, log)
            return _cache["ref"]

        for kv in selected_values(cfg, obs):
            points.append(run_point(kv, obs, cfg, reference, measure=measure, log=log))
        log(f"{obs}: done in {time.time() - t0:.0f} s")
        write_atlas(cfg, merged_points(cfg, points))
    points = merged_points(cfg, points)
    write_atlas(cfg, points)
    for obs in dict.fromkeys(p.observable for p in points):
        plot_pareto([p for p in points if p.observable == obs], Path(cfg.out) / f"pareto_{obs}.png",
                    obs)
    return points


def reference_measurement(observable: str, cfg: AtlasConfig, measure: Callable | None = None,
                          log=print) -> Measurement:
    """The reference's measurement of ``observable``, checkpointed as
    ``points/<observable>/_reference.json`` (the Floquet one has no run to reuse)."""
    measure = measure or MEASURE[observable]
    spec = point_spec(REFERENCE, observable, cfg)
    path = Path(cfg.out) / "points" / observable / "_reference.json"
    try:
        d = json.loads(path.read_text())
        if d.pop("spec") == spec:
            return Measurement(**d)
    except (OSError, ValueError, KeyError, TypeError):
        pass
    ref = measure(REFERENCE, cfg)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps({**asdict(ref), "spec": spec}, indent=1, default=str) + "\n")
    log(f"{observable}: reference {ref.value} (values {ref.values}, {ref.wall_s:.1f} s)")
    return ref


def merged_points(cfg: AtlasConfig, points: Sequence[Point]) -> list[Point]:
    """``points`` plus the points on disk of observables / knobs this invocation did not
    run (an atlas made in parts: ``--observables``, ``--knobs``), in observable order."""
    have = {(p.observable, p.knob, p.value) for p in points}
    extra = []
    for path in sorted((Path(cfg.out) / "points").glob("*/[!_]*.json")):
        try:
            pt = Point(**json.loads(path.read_text()))
        except (OSError, ValueError, TypeError):
            continue
        if (pt.observable, pt.knob, pt.value) not in have:
            extra.append(pt)
    allp = list(points) + extra
    order = {o: i for i, o in enumerate(OBSERVABLES)}
    return sorted(allp, key=lambda p: order.get(p.observable, 99))


def distinct_wall_s(points: Sequence[Point]) -> float:
    """Engine wall time [s] of the distinct measurements behind ``points`` (the base point
    is on every knob but ran once)."""
    seen = {}
    for p in points:
        seen[(p.observable, json.dumps(p.values), p.steps)] = p.wall_s
    return float(sum(seen.values()))


def write_atlas(cfg: AtlasConfig, points: Sequence[Point]) -> Path:
    rows = [asdict(p) for p in points]
    return atomic_write_text(Path(cfg.out) / "atlas.json", json.dumps(rows, indent=1) + "\n")


# ----------------------------------------------------------------------------- Pareto
def pareto_front(points: Sequence) -> list:
    """The points no other point beats in both wall time and error (smaller is better),
    sorted by wall time; points without an error are left out. Accepts :class:`Point` s or
    mappings with ``wall_s`` and ``error``."""
    def get(p, k):
        return p[k] if isinstance(p, Mapping) else getattr(p, k)

    pts = [p for p in points if get(p, "error") is not None]
    pts.sort(key=lambda p: (get(p, "wall_s"), get(p, "error")))
    front, best = [], math.inf
    for p in pts:
        if get(p, "error") < best:
            front.append(p)
            best = get(p, "error")
    return front


#: Errors of exactly 0 are drawn at this floor on the log axis (and said so in the legend).
ERROR_FLOOR = 1e-16


def plot_pareto(points: Sequence[Point], path: Path, observable: str) -> Path:
    """Error vs wall time (log-log) of one observable, every point labelled with its
    knob value, markers by knob, the Pareto front as a line."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 5.0))
    knobs = list(dict.fromkeys(p.knob for p in points))
    for knob, mk in zip(knobs, "osD^v<>ph*"):
        pts = [p for p in points if p.knob == knob and p.error is not None]
        if not pts:
            continue
        ax.loglog([p.wall_s for p in pts], [max(p.error, ERROR_FLOOR) for p in pts], mk,
                  mfc="none", label=knob)
        for p in pts:
            ax.annotate(p.value, (p.wall_s, max(p.error, ERROR_FLOOR)), fontsize=5,
                        xytext=(2, 2), textcoords="offset points")
    front = pareto_front(points)
    if front:
        ax.loglog([p.wall_s for p in front], [max(p.error, ERROR_FLOOR) for p in front], "k-",
                  lw=0.7, label="Pareto front")
    missing = [f"{p.knob}={p.value}" for p in points if p.error is None]
    ax.set_xlabel("engine wall time of the runs [s]")
    ax.set_ylabel(f"relative error of {observable} vs the reference")
    title = f"accuracy atlas: {observable}"
    if missing:
        title += f"\n(no value: {', '.join(missing)})"
    ax.set_title(title, fontsize=8)
    ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path


# ----------------------------------------------------------------------------- N1, N2
def numerics_verdicts(cfg: AtlasConfig, log=print) -> VerdictTable:
    """N1 (ordered eta within 1 % for dt 1e-3 -> 5e-4 and T_inv 0.1 -> 0.05) on the
    ``eta_ordered`` run, and N2 (hard spheres within 10 % for dt 7.8125e-6 -> 3.90625e-6)
    on ``n2_duration`` strain units from the random start; written to ``verdicts.json``."""
    eta = {k: measure_eta_ordered(kv, cfg) for k, kv in N1_SETTINGS.items()}
    base = eta["ab4_dt1e-3"].value
    d_dt = abs(eta["ab4_dt5e-4"].value - base) / abs(base)
    d_tinv = abs(eta["ab4_dt1e-3_tinv0.05"].value - base) / abs(base)
    n1 = judge("N1_ordered_dt_Tinv", max(d_dt, d_tinv),
               reason=f"10 1/s from the perturbed lattice, AB4, eta-bar over {cfg.ordered_t_e:g} <= t "
                      f"<= {cfg.ordered_duration:g}: dt 1e-3 -> 5e-4 changes it by {d_dt:.2e}, "
                      f"T_inv 0.1 -> 0.05 by {d_tinv:.2e} (the larger is the value)")
    hs = {k: measure_eta_disordered(kv, cfg, rate=math.inf, duration=cfg.n2_duration,
                                    folder="n2_hard_spheres") for k, kv in N2_SETTINGS.items()}
    a, b = hs["ab4_dt7.8125e-6"].value, hs["ab4_dt3.90625e-6"].value
    n2 = judge("N2_hard_sphere_dt", abs(b - a) / abs(a),
               reason=f"gdot* = inf from the random start (seed {SEED_HARD_SPHERE}), eta-bar over "
                      f"{cfg.n2_duration:g} strain units (a short run: the paper's runs are 100-150)")
    table = VerdictTable("accuracy", [n1, n2], meta={
        "n1_eta": {k: m.value for k, m in eta.items()},
        "n2_eta": {k: m.value for k, m in hs.items()},
        "wall_s_total_runs": sum(m.wall_s for m in (*eta.values(), *hs.values())),
        "N3": "judged by reproductions/parameters.py (results/parameters/verdicts.json)"})
    table.write_json(Path(cfg.out) / "verdicts.json")
    log(table.format())
    return table


# ----------------------------------------------------------------------------- the standard
def eta_statistical_error(cfg: AtlasConfig, target: float = 150.0) -> dict:
    """The statistical error of a ``target``-strain eta-bar at 20 1/s (base setting).

    Runs the base setting ``stat_duration`` strain units from the random start, takes the
    block-average standard error (:func:`sdrepro.analysis.timeseries.block_average_detail`)
    of eta after the first strain unit, and scales it by sqrt(duration / target) (the
    1/sqrt(T) law of a time average, valid once the run is much longer than eta's
    correlation time; ``converged`` says whether the block estimate plateaued). At
    ``stat_duration = 150`` no scaling is applied.
    """
    m = measure_eta_disordered(BASE, cfg, duration=cfg.stat_duration, folder="eta_statistics")
    res = rs.load_run(cfg.runs / "eta_statistics" / BASE.slug)
    t, eta = res.eta
    skip = min(1.0, cfg.stat_duration / 4)
    ba = block_average_detail(eta[t >= skip])
    length = float(t[-1] - skip)
    se = ba.std_error * math.sqrt(length / target)
    return {"mean": ba.mean, "std_error_run": ba.std_error, "run_length": length,
            "converged": ba.converged, "std_error_150": se, "rel_std_error_150": se / abs(ba.mean),
            "wall_s": m.wall_s}


#: The rate [1/s] whose spreads over histories set the standard's thresholds: the atlas's
#: disordered observables' rate (eta_disordered, onset_time, growth_rate).
STATISTICS_RATE = 20.0


def ensemble_statistics(results=None, fidelity: str = "standard", rate: float = STATISTICS_RATE) -> dict:
    """The spreads over the stored ensembles of issue 14 that set the standard's thresholds.

    * ``eta``: figure 3's eta-bar at ``rate`` (the mean over the second half of a 150-strain
      run, :mod:`sdrepro.protocols.sequential`) over its histories
      (:func:`sdrepro.protocols.histories.stored_spread`): {values, histories, mean, std,
      rel_spread = std / mean}. The histories are independent random starts, so their
      spread is the statistical error of one history's eta-bar.
    * ``onset``: figure 6's onset time [strain since the rate switch] at ``rate`` over the
      histories that perturb the ordered start (history k >= 1, N(0, 1e-10 a), section 3.4);
      history 0, the unperturbed start whose seed is round-off, is recorded (``history0``)
      but left out of the spread, since its seed is of another size (docs/findings.md,
      "Ensembles"): {values, histories, median, std, rel_spread = std / median}.

    An entry is absent when fewer than two histories have it. ``results``: the results
    root holding ``ensemble/`` (default :func:`sdrepro.paths.results_root`).
    """
    out: dict = {"rate": float(rate), "fidelity": fidelity}
    spread = hist.stored_spread("figure3", fidelity, results)
    vals = [float(v) for v in (spread or {}).get(float(rate), [])]
    if len(vals) >= 2:
        mean, std = float(np.mean(vals)), float(np.std(vals, ddof=1))
        out["eta"] = {"values": vals, "histories": len(vals), "mean": mean, "std": std,
                      "rel_spread": std / abs(mean),
                      "source": str(hist.ensemble_dir("figure3", fidelity, results) / "verdicts.json")}
    root = hist.ensemble_dir("figure6", fidelity, results)
    onsets, h0 = [], None
    for d in sorted(root.glob("h[0-9][0-9]")) if root.is_dir() else ():
        path = d / "verdicts.json"
        if not path.is_file():
            continue
        value = json.loads(path.read_text()).get("meta", {}).get("onsets", {}).get(str(float(rate)))
        if value is None:
            continue
        if int(d.name[1:]) == 0:
            h0 = float(value)
        else:
            onsets.append(float(value))
    if len(onsets) >= 2:
        med, std = float(np.median(onsets)), float(np.std(onsets, ddof=1))
        out["onset"] = {"values": onsets, "histories": len(onsets), "median": med, "std": std,
                        "rel_spread": std / abs(med), "history0": h0, "source": str(root)}
    return out


#: The observables of figure 3's claims (V1-V8): the rule restricted to them picks the
#: cheapest setting for the eta-bar figures alone (``standard.json``'s ``eta_only``).
ETA_OBSERVABLES = ("eta_ordered", "eta_disordered")


def choose_standard(points: Sequence, stat: Mapping, observables=("eta_ordered", "eta_disordered",
                                                                   "onset_time", "growth_rate"),
                    ensemble: Mapping | None = None) -> dict:
    """The rule of issue 17 item 2: the cheapest setting whose errors on (a)-(c) stay below a
    tenth of the statistical error of a 150-strain eta-bar (relative, for both eta
    observables) and of the onset time's spread over histories (relative to its median,
    for the onset time and, by the same rule, the growth rate's).

    The statistical errors come from ``ensemble`` (:func:`ensemble_statistics`) where it
    has them: the spread of figure 3's eta-bar at 20 1/s over its histories, and of the
    onset time at 20 1/s over figure 6's perturbed histories. Without them, the eta error
    is ``stat``'s block-average estimate (:func:`eta_statistical_error`) and the onset
    spread that of the atlas's own reference histories (``onset_time`` points, ``--full``).
    ``thresholds_source`` says which.

    Settings are the atlas's one-knob changes of the base and the candidates; a setting
    passes when its points on every judged observable (one with a threshold) exist and
    have an error below the threshold; its cost is the summed wall time of its points on
    the judged observables only, so that every setting is costed on the same work.
    Returns the thresholds, each setting's verdict, and the choice per knob (the cheapest
    passing value) and overall (the cheapest passing setting); ``adopted``: the row of
    :data:`ADOPTED`, the setting ``FIDELITY["standard"]`` uses (None when not measured), so
    that a new atlas says whether the standard still passes.
    """
    def get(p, k):
        return p[k] if isinstance(p, Mapping) else getattr(p, k)

    ensemble = dict(ensemble or {})
    present = {get(p, "observable") for p in points}
    absent = [o for o in observables if o not in present]
    observables = tuple(o for o in observables if o in present)
    if "eta" in ensemble:
        eta_rel, eta_src = ensemble["eta"]["rel_spread"], (
            f"spread of figure 3's eta-bar at {ensemble['rate']:g} 1/s over "
            f"{ensemble['eta']['histories']} histories")
    else:
        eta_rel, eta_src = stat["rel_std_error_150"], (
            f"block-average estimate from a {stat['run_length']:g}-strain base run scaled to 150 "
            f"strain ({'converged' if stat['converged'] else 'NOT converged'})")
    thr = {"eta_ordered": 0.1 * eta_rel, "eta_disordered": 0.1 * eta_rel}
    source = {"eta": f"{eta_rel:.2e}, {eta_src}"}
    if "onset" in ensemble:
        spread = ensemble["onset"]["rel_spread"]
        source["onset"] = (f"spread of the onset time at {ensemble['rate']:g} 1/s over "
                           f"{ensemble['onset']['histories']} perturbed histories of figure 6")
    else:
        onset_refs = next((get(p, "reference_values") for p in points
                           if get(p, "observable") == "onset_time"), None)
        f = [x for x in (onset_refs or []) if x is not None]
        spread = float(np.std(f, ddof=1)) / abs(float(np.median(f))) if len(f) >= 2 else None
        if spread is not None:
            source["onset"] = f"spread of the atlas's {len(f)} reference onset histories"
    if spread is not None:
        source["onset"] = f"{spread:.2e}, {source['onset']}"
        thr["onset_time"] = 0.1 * spread
        # the growth rate, by the same rule: a tenth of the onset's relative spread
        thr["growth_rate"] = 0.1 * spread
    judged = [o for o in observables if o in thr]
    settings: dict = {}
    for p in points:
        if get(p, "observable") not in observables:
            continue
        s = settings.setdefault((get(p, "knob"), get(p, "value")), {"wall_s": 0.0, "errors": {}})
        if get(p, "observable") in judged:
            s["wall_s"] += get(p, "wall_s")
        s["errors"][get(p, "observable")] = get(p, "error")
    rows = []
    for (knob, value), s in settings.items():
        missing = [o for o in judged if o not in s["errors"]]
        fails = [o for o in judged if o not in missing and (s["errors"][o] is None
                                                            or s["errors"][o] >= thr[o])]
        rows.append({"knob": knob, "value": value, "wall_s": s["wall_s"], "errors": s["errors"],
                     "passes": not fails and not missing, "fails_on": fails, "missing": missing})
    passing = sorted((r for r in rows if r["passes"]), key=lambda r: r["wall_s"])
    per_knob = {}
    for r in passing:
        per_knob.setdefault(r["knob"], r)
    adopted = next((r for r in rows if (r["knob"], r["value"]) == (ADOPTED.knob, ADOPTED.value)), None)
    return {"thresholds": thr, "thresholds_source": source, "statistics": dict(stat),
            "ensemble": ensemble, "settings": rows, "absent": absent,
            "unjudged": [o for o in observables if o not in thr],
            "per_knob": per_knob, "cheapest": passing[0] if passing else None,
            "adopted": adopted}


# ----------------------------------------------------------------------------- README
README_BEGIN = "<!-- accuracy-atlas:begin (generated by reproductions/accuracy.py --readme) -->"
README_END = "<!-- accuracy-atlas:end -->"


def _fmt(x) -> str:
    return "n/a" if x is None else f"{x:.1e}"


def dominant_knob(points: Sequence) -> dict:
    """Per observable, the knob whose values spread the cost most: the largest ratio of its
    most to its least expensive value's wall time. Returns observable -> (knob, ratio)."""
    def get(p, k):
        return p[k] if isinstance(p, Mapping) else getattr(p, k)

    out = {}
    for obs in dict.fromkeys(get(p, "observable") for p in points):
        cost: dict = {}
        for p in points:
            if get(p, "observable") == obs and get(p, "knob") != "candidate":
                cost.setdefault(get(p, "knob"), []).append(get(p, "wall_s"))
        ratios = {k: max(v) / max(min(v), 1e-9) for k, v in cost.items() if len(v) > 1}
        if ratios:
            k = max(ratios, key=ratios.get)
            out[obs] = (k, ratios[k])
    return out


def render_markdown(points: Sequence, standard: Mapping | None = None, meta: Mapping | None = None) -> str:
    """The README table (knob, value, error and wall time per observable) from atlas points."""
    def get(p, k):
        return p[k] if isinstance(p, Mapping) else getattr(p, k)

    obs = list(dict.fromkeys(get(p, "observable") for p in points))
    table: dict = {}
    for p in points:
        row = table.setdefault((get(p, "knob"), get(p, "value")), {})
        row[get(p, "observable")] = (get(p, "error"), get(p, "wall_s"), get(p, "steps"))
    lines = []
    if meta:
        lines.append(" ".join(f"{k}: {v}." for k, v in meta.items()))
        lines.append("")
    lines.append("Each cell: relative error vs the reference / engine wall time [s] / steps "
                 "(n/a: not measured, or no value, e.g. no growth window).")
    lines.append("")
    lines.append("| knob | value | " + " | ".join(obs) + " |")
    lines.append("|---|---|" + "---|" * len(obs))
    for (knob, value), row in table.items():
        cells = []
        for o in obs:
            if o not in row:
                cells.append("")
                continue
            e, w, n = row[o]
            cells.append(f"{_fmt(e)} / {w:.1f} / {n}")
        lines.append(f"| {knob} | {value} | " + " | ".join(cells) + " |")
    dom = dominant_knob(points)
    if dom:
        lines += ["", "The knob that dominates the cost, per observable (ratio of its most to its "
                      "least expensive value's wall time): " + "; ".join(
                          f"{o}: **{k}** ({r:.1f}x)" for o, (k, r) in dom.items()) + "."]
    if standard:
        thr = ", ".join(f"{o} < {v:.2e}" for o, v in standard["thresholds"].items())
        src = standard.get("thresholds_source", {})
        onset_src = src.get("onset", "no onset spread: no onset histories")
        lines += ["", f"Standard rule (issue 17 item 2): errors {thr}: a tenth of the relative "
                      f"statistical error of eta-bar ({src.get('eta', 'n/a')}) and of the onset "
                      f"time's relative spread ({onset_src})."]
        if standard.get("absent") or standard.get("unjudged"):
            lines.append(f"Not in this atlas: {', '.join(standard.get('absent', [])) or 'none'}; "
                         f"measured but without a threshold: "
                         f"{', '.join(standard.get('unjudged', [])) or 'none'}.")
        c = standard["cheapest"]
        partial = " (judged without " + ", ".join(standard["absent"]) + ")" if standard.get("absent") else ""
        lines.append(f"Cheapest passing setting{partial}: " + ("none (no point passes every threshold)" if c is None
                     else f"**{c['knob']} = {c['value']}** ({c['wall_s']:.1f} s)") + ".")
        if "eta_only" in standard:
            e = standard["eta_only"]
            lines.append("On the eta-bar observables alone (figure 3's claims): " + (
                "none passes" if e is None else f"**{e['knob']} = {e['value']}** ({e['wall_s']:.1f} s)") + ".")
        if "adopted" in standard:
            a = standard["adopted"]
            lines.append(f"The standard level's setting (`sdrepro.runs.STANDARD_DT_MAX`, `STANDARD_DISORDERED_FAR_FIELD`), "
                         f"**{ADOPTED.knob} = {ADOPTED.value}**: " + (
                             "not measured" if a is None else
                             ("passes" if a["passes"] else "fails on " + ", ".join(
                                 a["fails_on"] + a["missing"])) + f" ({a['wall_s']:.1f} s)") + ".")
        if standard["per_knob"]:
            lines.append("Cheapest passing value per knob: " + "; ".join(
                f"{k} = {r['value']} ({r['wall_s']:.1f} s)" for k, r in standard["per_knob"].items()) + ".")
    return "\n".join(lines) + "\n"


def update_readme(readme: Path, text: str) -> Path:
    """Replace the text between the atlas markers of ``readme`` (appended once if absent)."""
    body = Path(readme).read_text()
    block = f"{README_BEGIN}\n{text}{README_END}"
    if README_BEGIN in body and README_END in body:
        pre, rest = body.split(README_BEGIN, 1)
        post = rest.split(README_END, 1)[1]
        body = pre + block + post
    else:
        body = body.rstrip("\n") + "\n\n## Accuracy atlas\n\n" + block + "\n"
    return atomic_write_text(readme, body)
