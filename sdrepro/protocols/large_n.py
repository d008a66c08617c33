"""The Delta y_D growth at a supercritical rate for a large cell (issue 17 item 5; ``make large-n``).

Paper section 3.2 measures the growth of Delta y_D (figure 8) for N = 25; section 3.4 could
not afford supercritical runs beyond N = 36. This protocol runs one for N = 400 (20 x 20)
at 20 s^-1 with the standard level's numerics, and judges nothing: it reports the fitted
growth rate, its window and the onset; ``reproductions/large_n.py`` runs the same protocol for
N = 25 beside it (figure 8's N = 25 rate starts from another state, the sequential
protocol's, and is quoted only as that).

Protocol, and where it departs from figure 8's (stated in the output):

1. **Ordered start**: the square lattice sheared at ``start_rate`` (10 s^-1, section 3.2's
   start rate for N = 25) for ``start_length`` strain units with the layered numerics. The
   paper's start is the sequential protocol's state after 500 strain (section 3); a lattice
   relaxes to the sliding layers within ~2 strain units and is then periodic in strain
   (:data:`sdrepro.protocols.onset.ORDERED_DURATION`), and the sequential protocol at
   N = 400 would cost days. eta_0 for the onset rule is this run's mean eta
   (:func:`sdrepro.protocols.onset.ordered_eta`).
2. **Perturbation**: its final state displaced by N(0, ``perturbation`` a) per component
   (:func:`sdrepro.protocols.histories.perturbed_positions`, history ``history``). A
   perfect lattice slides affinely and never disorders; the ensembles' 1e-10 a seeds a
   growth of ~10 decades (~110 strain at N = 25, 20 s^-1), 1e-6 a one of ~6 decades, the
   same linear growth in fewer strain units.
3. **Supercritical run**: ``rate`` with the overlap repulsion and the disordered numerics
   (:func:`sdrepro.protocols.onset.supercritical`), in segments of ``segment`` strain, each a
   complete run in the store (a longer segment resumes the shorter; a rerun starts from the
   stored length, so nothing finished is run again), until the onset rule fires and
   ``after_onset`` strain units follow it, or ``max_strain`` is reached.
4. **Analysis** (:func:`analyse`): the layers' breakup by the sequential protocol's disorder
   rule (:func:`layer_breakup`: psi of sqrt(N) layers below ``psi_disordered`` for
   ``min_disordered_strain``) with eta-bar after it, and figure 8's pair choice
   (:func:`sdrepro.protocols.onset.choose_doublet`) and growth window
   (:func:`~sdrepro.protocols.onset.fit_growth`) at the onset or at the breakup, whichever
   comes first. The onset rule (eta above 2 eta_0) and the breakup need not agree: at N = 400
   the layers broke 32 strain before eta reached 2 eta_0 (docs/findings.md). The segments
   stop on the onset rule only.

Costs are recorded per segment (wall time, steps, far-field rebuilds). Units: lengths in a,
time in strain, rates in 1/s.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from sdrepro import paths
from sdrepro import runs as store
from sdrepro.protocols import onset as po

__all__ = ["LargeNSpec", "LargeNResult", "run_large_n", "analyse", "layer_breakup", "FOLDER"]

#: Results folder (``<results>/large_n``).
FOLDER = "large_n"


@dataclass(frozen=True)
class LargeNSpec:
    """What :func:`run_large_n` runs (module docstring). Defaults: issue 17 item 5."""

    n: int = 400
    rate: float = 20.0
    start_rate: float = 10.0
    start_length: float = 4.0
    perturbation: float = 1e-6
    history: int = 1
    segment: float = 20.0
    max_strain: float = 100.0
    after_onset: float = 5.0
    fidelity: str = "standard"
    results: Path | None = None
    quiet: bool = False

    def __post_init__(self):
        m = math.isqrt(self.n) if isinstance(self.n, int) and self.n > 0 else 0
        if m * m != self.n or m < 2:
            raise ValueError(f"n: the lattice start needs a square number >= 4, got {self.n!r}")
        for name in ("rate", "start_rate", "start_length", "perturbation", "segment", "max_strain"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: need a positive number, got {v!r}")
        if not (math.isfinite(self.after_onset) and self.after_onset >= 0):
            raise ValueError(f"after_onset: need a number >= 0, got {self.after_onset!r}")
        if abs(self.start_length - round(self.start_length)) > 1e-12:
            raise ValueError(f"start_length: need a whole number of strain units (a Lees-Edwards "
                             f"period, for the perturbed file start), got {self.start_length!r}")
        if isinstance(self.history, bool) or not isinstance(self.history, int) or self.history < 1:
            raise ValueError(f"history: need an integer >= 1 (the perturbation's seed), got {self.history!r}")
        if self.fidelity not in store.FIDELITY:
            raise ValueError(f"fidelity: unknown level {self.fidelity!r}; choose one of "
                             f"{', '.join(store.FIDELITY)}")

    @property
    def folder(self) -> Path:
        return paths.results_root(self.results) / FOLDER


@dataclass
class LargeNResult:
    """What :func:`run_large_n` found (``to_json`` writes it)."""

    spec: dict
    eta0: float
    onset: float | None
    strain: float
    pair: tuple[int, int]
    how: str
    fit: dict | None
    segments: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    breakup: dict | None = None
    pair_reference: str | None = None
    t: np.ndarray = field(default=None, repr=False)
    delta_y: np.ndarray = field(default=None, repr=False)
    eta_t: np.ndarray = field(default=None, repr=False)
    eta: np.ndarray = field(default=None, repr=False)

    def to_json(self) -> dict:
        return {k: v for k, v in asdict(self).items() if k not in ("t", "delta_y", "eta_t", "eta")}


def _segment_costs(run: po.RunData) -> dict:
    """The run's cumulative counts after a segment (its ``metadata.json``): engine wall time [s],
    steps, evaluations, rejected and forced steps, and the strain reached."""
    f = run.path / "metadata.json"
    meta = json.loads(f.read_text()) if f.is_file() else {}
    out = {k: meta[k] for k in ("steps", "n_evals", "n_rejected", "n_forced") if k in meta}
    out["strain_reached"] = float(run.traj.t[-1])
    out["wall_s"] = float(run.wall_s)
    out["reused"] = bool(run.reused)
    return out


def layer_breakup(traj, n: int) -> dict | None:
    """The layers' breakup in a run by the sequential protocol's disorder rule, and eta after it.

    psi(t) of sqrt(N) layers (:func:`sdrepro.analysis.microstructure.layer_order_parameter`);
    the first disordered period that counts by the sequential protocol's rule
    (:func:`sdrepro.protocols.sequential.disorder_periods`: psi below ``psi_disordered``,
    lasting at least ``min_disordered_strain``) and follows an ordered one.
    eta-bar is the time average from that period's start plus T_e (the sequential protocol's running-average rule,
    ``[sequential.te_rel_tol]``, on the samples after the start) to the run's end, with the
    block standard error (:func:`sdrepro.analysis.timeseries.time_average`).

    Args:
        traj: the run's trajectory (``eta`` sampled with the positions), strains from its start.
        n: particles (a square number).

    Returns:
        None when the layers do not break; else ``{"start", "end", "psi_min", "eta_mean",
        "eta_err", "t_e", "n_samples"}`` (strains in the run's clock; ``end`` the period's
        end, the run's last sample when it stays disordered).
    """
    from sdrepro.analysis.timeseries import equilibration_time, time_average
    from sdrepro.protocols.sequential import disorder_periods
    from sdrepro.validation import load_rules

    rules = load_rules()
    inter, counted = disorder_periods(traj, math.isqrt(n))
    after_order = [(a, b) for a, b in counted if any(oa < a for oa, _ in inter.ordered)]
    if not after_order:
        return None
    a, b = after_order[0]
    t = np.asarray(traj.t, dtype=float)
    sel = t >= a - 1e-9
    out = {"start": float(a), "end": float(b), "psi_min": float(np.min(inter.psi[sel]))}
    if np.count_nonzero(sel) >= 4:
        eq = equilibration_time(t[sel], traj.eta[sel], method="running_average",
                                rel_tol=float(rules["sequential"]["te_rel_tol"].value))
        ta = time_average(t[sel], traj.eta[sel], t_e=eq.t_e)
        out.update(eta_mean=float(ta.mean), eta_err=float(ta.std_error), t_e=float(eq.t_e),
                   n_samples=int(ta.n_samples))
    return out


def analyse(run: po.RunData, eta0: float, n: int) -> dict:
    """Onset, breakup, the followed pair and its growth fit of one supercritical run.

    The pair is figure 8's (:func:`sdrepro.protocols.onset.choose_doublet`) at a reference
    time: the onset (eta above 2 eta_0, :func:`~sdrepro.protocols.onset.onset_of`), or the
    layers' breakup (:func:`layer_breakup`) when that comes first or there is no onset. The
    growth of Delta y_D is an instability of the layers; once they are gone (at N = 400 the
    onset came 32 strain after the breakup) a doublet found at the onset is one of the
    disordered state, not the layers' growing mode. With neither, the pre-onset pair.

    Returns ``{"onset", "breakup", "pair_reference"`` ("onset", "breakup" or None)``, "pair",
    "how", "fit"`` (dict or None)``, "t", "delta_y"}``.
    """
    onset = po.onset_of(run, eta0)
    breakup = layer_breakup(run.traj, n)
    t_ref, ref = onset, (None if onset is None else "onset")
    if breakup is not None and (onset is None or breakup["start"] < onset):
        t_ref, ref = breakup["start"], "breakup"
    track, how, _ = po.choose_doublet(run.traj, t_ref)
    t, dy = po.growth_series(track)
    fit = po.fit_growth(t, dy)
    fit_d = None
    if fit is not None:
        fit_d = {k: float(getattr(fit, k)) for k in ("rate", "stderr", "log_amplitude", "r2", "t_start", "t_stop")}
        fit_d["n_points"] = int(fit.n_points)
        fit_d["decades"] = float(fit.decades)
    return {"onset": onset, "breakup": breakup, "pair_reference": ref,
            "pair": tuple(int(m) for m in track.members), "how": how, "fit": fit_d, "t": t, "delta_y": dy}


def run_large_n(spec: LargeNSpec = LargeNSpec()) -> LargeNResult:
    """Run (or reuse) the ordered start, its perturbed copy and the supercritical segments."""
    from sdrepro.protocols import histories

    cfg = po.OnsetConfig(fidelity=spec.fidelity, results=spec.results, runs=spec.folder / "runs",
                         quiet=spec.quiet)
    name = f"n{spec.n}_{store.rate_label(spec.start_rate)}_lattice_{spec.start_length:g}"
    scene = store.paper_scene(spec.start_rate, spec.fidelity, n=spec.n, init="lattice", disordered=False,
                              duration=float(spec.start_length), name=name)
    start = po.ensure(cfg.runs_dir, name, scene, spec.quiet)
    eta0 = po.ordered_eta(start)
    # one folder per perturbation size: the file's name carries only the history
    path = histories.perturbed_start_file(start.path, spec.history,
                                          cfg.runs_dir / "starts" / f"p{spec.perturbation:g}", spec.n,
                                          scale=spec.perturbation)
    seeded = po.RunData(f"{start.name}_p{spec.perturbation:g}_h{spec.history:02d}", path, start.traj,
                        start.t_start, start.wall_s, start.reused)
    segments = []
    onset = None
    # a rerun starts at the length the store last asked for: asking a stored run for less
    # than it holds would start it again (runs.ensure_run), so finished segments are reused
    # and an interrupted one resumes
    stored = store.stored_duration(cfg.runs_dir / po.supercritical_name(spec.rate, seeded, spec.n))
    cap = spec.max_strain if stored is None else max(spec.max_strain, stored)
    length = 0.0 if stored is None else max(0.0, stored - spec.segment)
    while length < cap - 1e-9:
        length = min(cap, length + spec.segment)
        run = po.supercritical(cfg, spec.rate, seeded, n=spec.n, duration=length, extend=False)
        segments.append({"length": length, **_segment_costs(run)})
        onset = po.onset_of(run, eta0)
        if onset is not None and run.traj.t[-1] >= onset + spec.after_onset - 1e-9:
            break
    a = analyse(run, eta0, spec.n)
    notes = [
        f"ordered start: the lattice sheared {spec.start_length:g} strain at {spec.start_rate:g} 1/s "
        "(figure 8 starts from the sequential protocol's state)",
        f"perturbation N(0, {spec.perturbation:g} a) per component, history {spec.history} "
        "(the ensembles use 1e-10 a)",
    ]
    if onset is None:
        notes.append(f"no onset by strain {run.traj.t[-1]:.1f} (max_strain {spec.max_strain:g})")
    if a["pair_reference"] == "breakup":
        notes.append(f"the pair is chosen at the layers' breakup ({a['breakup']['start']:.1f}), "
                     + ("no onset" if onset is None else f"before the onset ({onset:.1f})"))
    if stored is not None and stored > spec.max_strain + 1e-9:
        notes.append(f"the stored run is {stored:g} strain long, beyond max_strain {spec.max_strain:g}: "
                     "reused at its length")
    return LargeNResult(spec={k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(spec).items()},
                        eta0=eta0, onset=onset, strain=float(run.traj.t[-1]),
                        pair=a["pair"], how=a["how"], fit=a["fit"], segments=segments, notes=notes,
                        breakup=a["breakup"], pair_reference=a["pair_reference"], t=a["t"], delta_y=a["delta_y"],
                        eta_t=run.traj.t, eta=run.traj.eta)
