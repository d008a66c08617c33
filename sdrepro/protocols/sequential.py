"""The sequential protocol of paper section 3.1 (figures 3, 4, 5; the N-loop of figure 14).

Paper section 3.1: "Simulations were performed sequentially, beginning with the
lowest shear rate (0.1 s^-1) and finishing with the highest (200 s^-1). For
0.1 s^-1, the initial configuration consisted of particles randomly positioned
... For gdot > 0.1 s^-1, initial conditions were taken to be particle positions
associated with t = T_s from the preceding simulation." Plus gdot* = inf
(non-Brownian hard spheres) from its own random start.

The rules, all from ``reference_data/rules.toml`` (:func:`sdrepro.validation.load_rules`):

* **disorder rule** (``[sequential.ordered_rate_limit]``): a run at gdot > 10 s^-1
  and at inf is set up as disordered (overlap repulsion tau1 = 1e6, gdot1* = 1,
  the disordered numerics and T_s); decided before the run from its rate
  (:func:`sdrepro.runs.is_disordered_rate`), or from
  :attr:`SequentialSpec.disordered_from` (figure 14's per-N rule);
* **T_s rule**: the fidelity level's T_s for the regime
  (:data:`sdrepro.runs.FIDELITY`: 500 ordered, 150 disordered at paper and
  standard fidelity), unless overridden;
* **extension rule** (``[sequential.extend_ordered]``): a run set up as disordered
  that has not disordered by its T_s (the rule of :func:`analyse_run`) is
  extended to the ordered T_s ("T_s = 500 while ordered and 150 when
  disordered"); hard spheres are never extended;
* **T_e rule** (``[sequential.te_rel_tol]``): T_e is where the running average
  of eta stops varying by more than 2 % of its final value; eta-bar is the
  average over T_e <= t <= T_s with the sub-average (block) standard error;
* **disorders** (``[evaluators.psi_disordered]``, ``psi_ordered``,
  ``min_disordered_strain``): psi (sqrt(N) layers) below 0.6 for >= 5 strain
  units, the period ending after T_e; a random start that never orders (psi
  never > 0.8) has not gone through the order-disorder transition and does
  not count.

:func:`run_sequential` runs (or reuses, or resumes) the protocol through the
run store (:mod:`sdrepro.runs`) and returns a :class:`SequentialResult`; the
verdicts come from :func:`sdrepro.evaluate.evaluate_viscosity`.
With ``jobs >= 2`` the gdot* = inf run, independent of the sequence, runs in a
second (spawned) process while the sequence runs in this one.

Units: SD units (lengths in a, time = strain); shear rates in 1/s.
"""
from __future__ import annotations

import csv
import io
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from sdrepro import runs as rs
from sdrepro.validation import atomic_write_text, load_rules

__all__ = [
    "QUICK_RATES",
    "SEED_SEQUENTIAL",
    "SEED_HARD_SPHERE",
    "CSV_COLUMNS",
    "SequentialSpec",
    "SequentialResult",
    "rates_for",
    "figure3_spec",
    "g3_length",
    "rules_in_use",
    "parse_rates",
    "run_sequential",
    "planned_scenes",
    "analyse_run",
    "disorder_periods",
    "continued",
    "write_rows_csv",
]

INF = math.inf
#: Rates of the quick level [1/s]: enough for every claim V1-V8 (two points of the
#: thinning branch, the plateau, both sides of the transition, the high plateau).
QUICK_RATES: tuple[float, ...] = (0.1, 0.5, 1.0, 5.0, 10.0, 12.0, 15.0, 20.0, 100.0)
#: Seeds of the two random starts (0.1 s^-1 and gdot* = inf).
SEED_SEQUENTIAL = 1997
SEED_HARD_SPHERE = 1998
#: Columns of the per-rate CSV of figures 3 and 14 (keys of :func:`analyse_run`).
CSV_COLUMNS = ("gdot", "eta_mean", "eta_err", "t_e", "t_s", "n_avg", "eta_max", "t_eta_max",
               "psi_mean", "between_layer_fraction", "disordered", "min_gap", "overlaps",
               "steps", "wall_s", "action")
_INITS = ("random", "lattice", "run")


def rates_for(fidelity) -> tuple[float, ...]:
    """The sequential rates of a fidelity level [1/s] (figure 3's: all 14 or the quick 9)."""
    return QUICK_RATES if rs.get_fidelity(fidelity).quick else rs.PAPER_RATES


def figure3_spec(fidelity, upto: float | None = None, hard_spheres: bool = True) -> "SequentialSpec":
    """Figure 3's protocol at a level (N = 25, :func:`rates_for` the level), its rates
    cut at ``upto`` [1/s]: what figures 4 and 5 (``upto = 15``, with gdot* = inf) and
    figure 14's N = 25 (no hard spheres) reuse from figure 3's folder."""
    rates = tuple(g for g in rates_for(fidelity) if upto is None or g <= upto)
    return SequentialSpec(fidelity, rates, hard_spheres=hard_spheres)


def g3_length(fidelity) -> float | None:
    """Total length [strain] of G3's 12 s^-1 record (``[sequential.g3_length]``) at paper
    and standard fidelity; None at the quick level (the sequence's own run)."""
    if rs.get_fidelity(fidelity).quick:
        return None
    return float(load_rules()["sequential"]["g3_length"].value)


def rules_in_use() -> dict:
    """The rule values this protocol and its V-claims use, ``"table.name" -> value``
    (written into a figure's ``verdicts.json`` meta)."""
    rules = load_rules()
    keys = (("sequential", "ordered_rate_limit"), ("sequential", "extend_ordered"),
            ("sequential", "te_rel_tol"), ("evaluators", "psi_disordered"),
            ("evaluators", "psi_ordered"), ("evaluators", "min_disordered_strain"),
            ("evaluators", "critical_rate_rule"))
    return {f"{t}.{k}": rules[t][k].value for t, k in keys}


def _check_rates(rates, what: str = "rates") -> tuple[float, ...]:
    rates = tuple(float(r) for r in rates)
    if not rates or any(not (r > 0 and math.isfinite(r)) for r in rates) or \
            list(rates) != sorted(set(rates)):
        raise ValueError(f"{what}: need increasing positive finite shear rates [1/s], got {rates}")
    return rates


def parse_rates(text: str | None, fidelity) -> tuple[float, ...]:
    """``--rates`` text ("0.1,1,10") -> rates; None -> :func:`rates_for` the level."""
    if text is None:
        return rates_for(fidelity)
    try:
        rates = tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ValueError(f"--rates: expected comma-separated numbers, got {text!r}") from None
    try:
        return _check_rates(rates, "--rates")
    except ValueError:
        raise ValueError(f"--rates: need increasing positive finite rates, got {text!r}") from None


@dataclass(frozen=True)
class SequentialSpec:
    """What :func:`run_sequential` runs (typed inputs of the section 3.1 protocol).

    Attributes:
        fidelity: a :data:`sdrepro.runs.FIDELITY` key or a :class:`~sdrepro.runs.Fidelity`.
        rates: increasing shear rates [1/s]; the first starts from ``first_init``,
            each next one from the previous run's final configuration.
        n: number of particles (a square, sqrt(N) layers).
        hard_spheres: also run gdot* = inf from a random start (``hs_seed``).
        duration_ordered, duration_disordered: T_s overrides [strain]; None: the level's.
        disordered_from: None: the disorder rule of :func:`sdrepro.runs.is_disordered_rate`
            (gdot > 10); a number: a run is set up as disordered when gdot >= it
            (figure 14's ``[system_size.repulsion_from]``).
        seed: seed of the random start of the first rate.
        hs_seed: seed of the hard-sphere start.
        first_init: "random" (with ``seed``), "lattice", or "run" (from ``first_path``).
        first_path: the source run directory for ``first_init = "run"``.
        label_prefix: run directories are ``runs/<prefix>_<rate>``.
        extend_ordered: the extension rule (module docstring); default
            ``[sequential.extend_ordered]``.
    """

    fidelity: object
    rates: tuple[float, ...]
    n: int = 25
    hard_spheres: bool = True
    duration_ordered: float | None = None
    duration_disordered: float | None = None
    disordered_from: float | None = None
    seed: int = SEED_SEQUENTIAL
    hs_seed: int = SEED_HARD_SPHERE
    first_init: str = "random"
    first_path: str | None = None
    label_prefix: str = "gdot"
    extend_ordered: bool = field(
        default_factory=lambda: bool(load_rules()["sequential"]["extend_ordered"].value))

    def __post_init__(self):
        rs.get_fidelity(self.fidelity)  # names the field on an unknown level
        object.__setattr__(self, "rates", _check_rates(self.rates))
        if not (isinstance(self.n, int) and self.n > 0 and math.isqrt(self.n) ** 2 == self.n):
            raise ValueError(f"n: need a positive square number of particles (sqrt(N) layers), "
                             f"got {self.n!r}")
        for name in ("duration_ordered", "duration_disordered"):
            v = getattr(self, name)
            if v is not None and not (v > 0 and math.isfinite(v)):
                raise ValueError(f"{name}: need a positive T_s [strain] or None, got {v!r}")
        if self.first_init not in _INITS:
            raise ValueError(f"first_init: choose one of {', '.join(_INITS)}, got {self.first_init!r}")
        if self.first_init == "run" and not self.first_path:
            raise ValueError("first_path: needed with first_init = 'run' (the source run directory)")

    @property
    def durations(self) -> tuple[float | None, float | None]:
        return self.duration_ordered, self.duration_disordered

    def is_disordered(self, rate: float) -> bool:
        """The disorder rule for this spec (module docstring); always True at inf."""
        if rate == INF:
            return True
        if self.disordered_from is None:
            return rs.is_disordered_rate(rate)
        return bool(rate >= self.disordered_from)

    def label(self, rate: float) -> str:
        return rs.rate_label(rate, self.label_prefix)

    @property
    def all_rates(self) -> tuple[float, ...]:
        """The rates run, gdot* = inf last when ``hard_spheres``."""
        return self.rates + ((INF,) if self.hard_spheres else ())

    def t_s(self, disordered: bool) -> float:
        """T_s [strain] of a run in the regime (override or the level's)."""
        v = self.duration_disordered if disordered else self.duration_ordered
        return rs.get_fidelity(self.fidelity).duration(disordered) if v is None else float(v)


@dataclass
class SequentialResult:
    """The runs of one sequential protocol and their per-run numbers.

    Attributes:
        spec: what was run.
        folder: the figure folder (runs under ``folder/runs``).
        runs: rate [1/s] (inf for hard spheres) -> :class:`~sdrepro.runs.RunResult`.
    """

    spec: SequentialSpec
    folder: Path
    runs: dict[float, rs.RunResult]
    _rows: dict = field(default_factory=dict, repr=False)

    def row(self, rate: float) -> dict:
        """:func:`analyse_run` of the run at ``rate`` (computed once)."""
        if rate not in self._rows:
            self._rows[rate] = analyse_run(self.runs[rate], self.spec.n)
        return self._rows[rate]

    @property
    def rows(self) -> dict[float, dict]:
        """rate -> :func:`analyse_run`, in the order run."""
        return {g: self.row(g) for g in self.runs}

    def window(self, rate: float) -> tuple[float, None]:
        """(T_e, None) of the run at ``rate`` in absolute strain (the averaging window)."""
        r = self.runs[rate]
        return (r.start_strain + self.row(rate)["t_e"], None)

    @property
    def wall_s_total(self) -> float:
        return float(sum(r.wall_s for r in self.runs.values()))


def _hard_sphere_scene(spec: SequentialSpec) -> dict:
    """The gdot* = inf scene: random start (``hs_seed``), disordered numerics."""
    label = spec.label(INF)
    return rs.paper_scene(INF, spec.fidelity, n=spec.n, name=f"figure-n{spec.n}-{label}",
                          disordered=True, duration=spec.duration_disordered, init="random",
                          seed=spec.hs_seed)


def _rate_scene(spec: SequentialSpec, rate: float, prev_label: str | None) -> dict:
    if prev_label is None:
        kw = dict(init=spec.first_init, seed=spec.seed if spec.first_init == "random" else None,
                  path=spec.first_path)
    else:
        kw = dict(init="run", path=f"../{prev_label}")
    dis = spec.is_disordered(rate)
    return rs.paper_scene(rate, spec.fidelity, n=spec.n, name=f"figure-n{spec.n}-{spec.label(rate)}",
                          disordered=dis, duration=spec.durations[1] if dis else spec.durations[0],
                          **kw)


def planned_scenes(spec: SequentialSpec) -> dict[str, dict]:
    """The scene of every run of ``spec`` before any extension, ``label -> scene dict``
    in the order run (what :func:`run_sequential` starts; for comparing protocols, e.g.
    a history's with the single-history path's, by :meth:`sdrepro.scene.Scene.hash`)."""
    out, prev = {}, None
    for rate in spec.all_rates:
        if rate == INF:
            out[spec.label(INF)] = _hard_sphere_scene(spec)
        else:
            out[spec.label(rate)] = _rate_scene(spec, rate, prev)
            prev = spec.label(rate)
    return out


def _ensure_with_extension(d: dict, run_dir: Path, extend: bool, n: int, t_ordered: float,
                           progress: bool) -> rs.RunResult:
    """ensure_run, and for a disordered-regime run still ordered at its end, extend it to
    the ordered T_s (the extension rule). A run extended before is extended again
    directly on a rerun, complete or interrupted."""
    if not extend or t_ordered <= d["duration"]:
        return rs.ensure_run(d, run_dir, progress=progress)
    longer = dict(d, duration=float(t_ordered))
    stored = rs.stored_duration(run_dir)
    if stored is not None and stored > d["duration"] * (1 + 1e-12) and \
            rs.plan_run(longer, run_dir) in ("reuse", "resume"):  # extended before
        return rs.ensure_run(longer, run_dir, progress=progress)
    res = rs.ensure_run(d, run_dir, progress=progress)
    if analyse_run(res, n)["disordered"]:
        return res
    return rs.ensure_run(longer, run_dir, progress=progress)


def run_sequential(spec: SequentialSpec, folder, *, progress: bool = True,
                   log: Callable[[str], None] = print, jobs: int = 1) -> SequentialResult:
    """Run (or reuse, or resume) the sequential protocol of ``spec`` under ``folder/runs``.

    Args:
        spec: the protocol's inputs.
        folder: the figure folder; run ``<label>`` is ``folder/runs/<label>``.
        progress: tqdm bars of ``sdrepro run``.
        log: where one line per run goes.
        jobs: with >= 2 the gdot* = inf run runs in a second process (no progress bar).

    Raises:
        sdrepro.runs.RunFailed: a run stopped; its checkpoint is kept and calling again
            resumes it (the other process's run is waited for first).
    """
    folder = Path(folder)
    results: dict[float, rs.RunResult] = {}
    todo = list(spec.all_rates)
    t_ordered = spec.t_s(False)
    pool = hs_future = None
    if spec.hard_spheres and jobs >= 2:
        import concurrent.futures as cf
        import multiprocessing as mp

        label = spec.label(INF)
        # spawn: a fresh interpreter (no forked numba / BLAS state)
        pool = cf.ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"))
        hs_future = pool.submit(rs.ensure_run, _hard_sphere_scene(spec), folder / "runs" / label,
                                progress=False)
        t_hs = time.perf_counter()
        log(f"[{len(todo)}/{len(todo)}] {label}: running in a second process")
    total = len(todo)
    failed = None
    prev = None
    try:
        for k, rate in enumerate(todo[:-1] if pool is not None else todo):
            label = spec.label(rate)
            if rate == INF:
                d, extend = _hard_sphere_scene(spec), False
            else:
                d = _rate_scene(spec, rate, prev)
                extend = spec.extend_ordered and spec.is_disordered(rate)
            t0 = time.perf_counter()
            res = _ensure_with_extension(d, folder / "runs" / label, extend, spec.n, t_ordered,
                                         progress)
            log(f"[{k + 1}/{total}] {label}: {res.action} in {time.perf_counter() - t0:.1f} s "
                f"(run wall {res.wall_s:.1f} s), eta_mean(summary) = {res.summary.get('eta_mean')}")
            results[rate] = res
            if rate != INF:
                prev = label
    except BaseException as exc:  # Ctrl-C reaches both processes: wait for the other's checkpoint
        failed = exc
    if pool is not None:
        try:
            res = hs_future.result()  # RunFailed (checkpoint kept) propagates
            results[INF] = res
            log(f"[{total}/{total}] {spec.label(INF)}: "
                f"{res.action} in {time.perf_counter() - t_hs:.1f} s (second process, run "
                f"wall {res.wall_s:.1f} s), eta_mean(summary) = {res.summary.get('eta_mean')}")
        except rs.RunFailed as exc:
            if failed is None:
                raise
            log(f"{spec.label(INF)} (second process): {exc}")
        finally:
            pool.shutdown()
    if failed is not None:
        raise failed  # the sequence's own failure first
    return SequentialResult(spec, folder, results)


def disorder_periods(traj, n_layers: int):
    """psi's ordered and disordered periods by the disorder rule (module docstring), and the
    disordered ones that count: ``(OrderIntermittency, [(start, end), ...])``, the second
    those lasting at least ``min_disordered_strain`` (a period at a run's end may be shorter).
    Thresholds from ``reference_data/rules.toml`` (``psi_ordered``, ``psi_disordered``,
    ``min_disordered_strain``)."""
    from sdrepro.analysis import microstructure as micro

    ev = load_rules()["evaluators"]
    min_dis = float(ev["min_disordered_strain"].value)
    inter = micro.order_intermittency(traj, n_layers, psi_ordered=float(ev["psi_ordered"].value),
                                      psi_disordered=float(ev["psi_disordered"].value),
                                      min_duration=min_dis)
    return inter, [(a, b) for a, b in inter.disordered if b - a >= min_dis - 1e-9]


def analyse_run(res: rs.RunResult, n: int = 25) -> dict:
    """Per-run numbers: T_e, eta-bar with its error, max eta, psi, disorder (module docstring).

    Returns a dict with the keys of :data:`CSV_COLUMNS` (but ``gdot``) and
    ``t_e_found``, ``ordered`` (kept its layers: ordered at some point and never
    disordered; a random start that never orders is neither).
    """
    from sdrepro.analysis import microstructure as micro
    from sdrepro.analysis.timeseries import equilibration_time, time_average

    rules = load_rules()
    seq, ev = rules["sequential"], rules["evaluators"]
    t, eta = res.eta
    eq = equilibration_time(t, eta, method="running_average", rel_tol=float(seq["te_rel_tol"].value))
    ta = time_average(t, eta, t_e=eq.t_e)
    traj = res.trajectory
    n_layers = math.isqrt(n)
    tr_rel = traj.t - res.start_strain
    sel = np.flatnonzero(tr_rel >= eq.t_e - 1e-9)
    inter, counted = disorder_periods(traj, n_layers)
    t_e_abs = res.start_strain + eq.t_e
    # disorder that follows order: a start from a random configuration that never orders
    # (0.1 s^-1) has not "disordered" in the sense of the order-disorder transition (V4)
    never_ordered_random = res.scene.particles.init == "random" and not inter.ordered
    disordered = not never_ordered_random and any(b > t_e_abs for a, b in counted)
    r0 = res.scene.cell_size / n_layers
    frac = micro.layer_fraction(traj, r0, sel, half_width=float(ev["g1_peak_half_width"].value))
    k = int(np.argmax(eta))
    return {
        "eta_mean": ta.mean, "eta_err": ta.std_error, "t_e": eq.t_e, "t_e_found": eq.equilibrated,
        "t_s": float(t[-1]), "n_avg": ta.n_samples, "eta_max": float(eta[k]),
        "t_eta_max": float(t[k]), "psi_mean": float(np.mean(inter.psi[sel])),
        "between_layer_fraction": frac, "disordered": bool(disordered),
        "ordered": bool(inter.ordered and not disordered),
        "min_gap": res.summary.get("min_gap"), "overlaps": res.summary.get("overlaps"),
        "steps": res.metadata.get("steps"), "wall_s": res.wall_s, "action": res.action,
    }


def continued(res: rs.RunResult, length: float, run_dir, progress: bool = True):
    """``res`` continued with its own scene to ``length`` strain in total (G3's long
    12 s^-1 record, ``[sequential.g3_length]``).

    Returns the continuation run (``particles.init = "run"`` from ``res``) and the
    joined :class:`~sdrepro.analysis.Trajectory` (the continuation's samples after
    its first, which repeats the source's last, shifted in strain to follow on).
    """
    from sdrepro.analysis import Trajectory

    d = res.scene.to_dict()
    d["particles"] = {"n": res.scene.particles.n, "phi_a": res.scene.particles.phi_a,
                      "init": "run", "path": str(Path(res.run_dir).resolve())}
    d["name"] = f"{d['name']}-continued"
    d["duration"] = float(length - (res.trajectory.t[-1] - res.trajectory.t[0]))
    d["equilibration"] = 0.0
    cont = rs.ensure_run(d, run_dir, progress=progress)
    a, b = res.trajectory, cont.trajectory
    t = np.concatenate([a.t, b.t[1:] - b.t[0] + a.t[-1]])

    def cat(x, y):
        return None if x is None or y is None else np.concatenate([x, y[1:]])

    joined = Trajectory.from_arrays(t, cat(a.positions, b.positions), (a.hx, a.hy),
                                    cat(a.offsets, b.offsets), cat(a.velocities, b.velocities),
                                    cat(a.eta, b.eta))
    return cont, joined


def write_rows_csv(path, rows: dict, lead: tuple = (), lead_values=None) -> Path:
    """CSV of per-run rows (:data:`CSV_COLUMNS`), one line per rate.

    Args:
        rows: rate -> :func:`analyse_run` dict; or, with ``lead_values``, any key -> row.
        lead: extra leading column names (figure 14: "N", "start").
        lead_values: key -> (values of ``lead``..., gdot) for each row; default the key as gdot.
    """
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(list(lead) + list(CSV_COLUMNS))
    for key, r in rows.items():
        head = [f"{key:g}"] if lead_values is None else list(lead_values(key))
        w.writerow(head + [r[c] for c in CSV_COLUMNS[1:]])
    return atomic_write_text(path, buf.getvalue())
