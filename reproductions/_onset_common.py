"""Shared run plumbing for the onset-of-disorder reproductions (figures 6-10, 15-16).

Paper section 3.2 protocol: an ordered sliding-layer configuration obtained at
10 s^-1 is sheared at a supercritical rate (12, 15, 20, 30, 100 s^-1) with the
overlap repulsion on; the onset, the doublets, Delta y_D(t) and the
cross-stream spectra are all read from those runs, so figures 6, 7, 8 and 9-10
share them (one run directory per protocol run under ``--runs``).

Runs go through the shared run store :mod:`sdrepro.runs` (``ensure_run``:
reuse a complete run, resume an interrupted or shorter one, else start), with
the scenes of :func:`sdrepro.runs.paper_scene` (one directory per protocol
run under ``--runs``, default ``results/onset_runs``).

Times: every supercritical run starts at the final strain of its parent run;
the analyses use ``t - t_start`` (strain since the rate was switched on), the
quantity the paper plots on its time axes (figures 6, 8, 9, 16).

Fidelity levels (``--fidelity``, :data:`sdrepro.runs.FIDELITY`: the
integrators; the durations are this module's):

* ``paper``: the paper's durations and integrator (AB4, dt = 7.8125e-6 for the
  supercritical runs, section 3.2) -- about 100 times the cost of ``standard``;
* ``standard``: the paper's durations with the adaptive integrator;
* ``quick``: the same protocol with shortened runs (minutes to an hour on 2
  cores): onsets later than the run length are reported as "not reached".
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sdrepro import runs as store
from sdrepro.analysis import Trajectory

REPO = Path(__file__).resolve().parents[1]
DEFAULT_RUNS = REPO / "results" / "onset_runs"
FIDELITIES = store.FIDELITY_NAMES

#: Strain units of each supercritical run (section 3.2, figures 6 and 8: onsets
#: ~330 at 12 s^-1 down to ~50 at 100 s^-1; the time axes of figure 6 reach
#: 500, 400, 300 and 150). quick: a fraction of that.
DURATIONS = {
    "paper": {12.0: 500.0, 15.0: 400.0, 20.0: 300.0, 30.0: 200.0, 100.0: 150.0},
    "standard": {12.0: 500.0, 15.0: 400.0, 20.0: 300.0, 30.0: 200.0, 100.0: 150.0},
    "quick": {12.0: 100.0, 15.0: 30.0, 20.0: 60.0, 30.0: 40.0, 100.0: 80.0},
}
#: Length of the ordered 10 s^-1 (or 15 s^-1) start [strain]. paper: T_s = 500
#: of the paper's ordered runs (section 3). The lattice start relaxes to the
#: sliding layers within ~2 units and the state is then periodic in strain
#: (eta at strains 10 and 20 of the N = 25, 10 s^-1 run agree to 1e-15), so a
#: shorter run reaches the same final state: standard 50, quick 20.
ORDERED_DURATION = {"paper": 500.0, "standard": 50.0, "quick": 20.0}

#: D4 (section 3.2): dt = 1e-3 AB4, no overlap repulsion, 75 (30 s^-1) and 40
#: (100 s^-1) strain units; quick: 40 and 40 (the quick 30 s^-1 run is 40 long).
D4_DURATIONS = {"paper": {30.0: 75.0, 100.0: 40.0}, "standard": {30.0: 75.0, 100.0: 40.0},
                "quick": {30.0: 40.0, 100.0: 40.0}}

#: Onset reference: the ordered eta is averaged after the lattice transient
#: (T_e = 2 of scenes/ordered-n25.toml) [strain].
ORDERED_TE = 2.0



@dataclass(frozen=True)
class RunData:
    """One finished run: trajectory with time measured from its start.

    Attributes:
        name: run directory name.
        path: run directory.
        traj: :class:`Trajectory` with ``t`` = strain since the run started.
        t_start: absolute strain of the first sample.
        wall_s: engine wall time of the run [s] (from its summary; 0 if reused
            runs did not record it).
        reused: whether the run was already complete.
    """

    name: str
    path: Path
    traj: Trajectory
    t_start: float
    wall_s: float
    reused: bool


def _data(res: store.RunResult) -> RunData:
    with np.load(res.run_dir / "trajectory.npz") as d:
        t = np.asarray(d["t"], dtype=float)
        traj = Trajectory.from_arrays(t - t[0], d["positions"], d["box"], d["offsets"],
                                      d["velocities"] if "velocities" in d.files else None,
                                      d["eta"] if "eta" in d.files else None)
    return RunData(res.run_dir.name, res.run_dir, traj, float(t[0]), res.wall_s,
                   res.action == "reused")


def ensure(runs: Path, name: str, scene: dict, quiet: bool = True) -> RunData:
    """:func:`sdrepro.runs.ensure_run` of ``scene`` in ``runs/name``."""
    return _data(store.ensure_run(scene, Path(runs) / name, progress=not quiet))


def sequential_run(n: int, rate: float, fidelity: str) -> Path:
    """The run directory of the sequential protocol (random start at 0.1 s^-1,
    each rate from the previous one's final state, section 3.1) at ``rate`` for
    N particles: figure 3's store for N = 25, figure 14's for N = 36, 81, 100
    (``results/figure3[-<fidelity>]/runs/gdot_<rate>``,
    ``results/figure14[-<fidelity>]/runs/n<N>_gdot_<rate>``)."""
    suffix = "" if fidelity == "standard" else f"-{fidelity}"
    if n == 25:
        return REPO / "results" / f"figure3{suffix}" / "runs" / store.rate_label(rate)
    return REPO / "results" / f"figure14{suffix}" / "runs" / store.rate_label(rate, f"n{n}_gdot")


def ordered_start(runs: Path, fidelity: str, rate: float = 10.0, n: int = 25,
                  quiet: bool = True) -> RunData:
    """The ordered start at ``rate`` (5, 10 or 15 s^-1) for N particles.

    Paper/standard fidelity: the sequential protocol's run at that rate
    (:func:`sequential_run`: figure 3's for N = 25, figure 14's for N = 36, 81,
    100), whenever it is complete, as the paper does (section 3.2: "a
    configuration from a simulation for which gdot = 10 s^-1"; section 3.4:
    figures 15-16 start from the 10 and 15 s^-1 runs; O7 from 5 s^-1); run
    ``make figure3`` / ``make figure14`` first. Otherwise (quick fidelity, or
    no such run yet, with a note on stderr) a lattice start of
    :func:`sdrepro.runs.paper_scene` (no overlap repulsion) run for
    :data:`ORDERED_DURATION`. The two differ in their seed of the
    instability: the lattice start's layers are aligned to round-off
    (Delta y ~ 1e-14), figure 3's 10 s^-1 state to ~6e-13, and a perfect
    square lattice (N = 36, 100) slides affinely and never disorders.
    """
    name = f"n{n}_{store.rate_label(rate)}_ordered_{fidelity}"
    scene = store.paper_scene(rate, fidelity, n=n, init="lattice", disordered=False,
                              duration=ORDERED_DURATION[fidelity], name=name)
    if fidelity != "quick":
        seq = sequential_run(n, rate, fidelity)
        if store.is_complete(seq):
            return _data(store.load_run(seq))
        import sys

        print(f"note: {seq} is not complete (run `make {'figure3' if n == 25 else 'figure14'}` "
              f"first); using a lattice start instead of the sequential protocol's "
              f"{rate:g} 1/s state", file=sys.stderr)
    return ensure(runs, name, scene, quiet)


#: Section 3.2: the supercritical runs were "run sufficiently long in time so
#: that the onset of disorder could be observed". At paper/standard fidelity a
#: run whose eta shows no onset (:func:`onset_of`), or fewer than
#: :data:`POST_ONSET` strain units after it, is extended in steps of
#: :data:`EXTEND_STEP` up to ``EXTEND_FACTOR`` times its :data:`DURATIONS`
#: length. POST_ONSET: the paper's 12 s^-1 run returns to order ~30 strain
#: after its onset (claim O6) and figure 7's instants reach onset + 15.
POST_ONSET = 60.0
EXTEND_STEP = 100.0
EXTEND_FACTOR = 2.0


def supercritical(runs: Path, fidelity: str, rate: float, start: RunData, n: int = 25,
                  duration: float | None = None, quiet: bool = True,
                  extend: bool | None = None) -> RunData:
    """Shear ``start``'s final state at ``rate`` [1/s] with the overlap repulsion on.

    ``extend`` (default: on except at quick fidelity and when ``duration`` is
    given): lengthen the run until its onset is observed (:data:`POST_ONSET`,
    :data:`EXTEND_STEP`, :data:`EXTEND_FACTOR`). A run extended before is
    reused at its extended length, so every script sees the same run.
    """
    name = f"n{n}_{store.rate_label(rate)}_from_{start.name}"
    base = DURATIONS[fidelity][rate] if duration is None else float(duration)
    if extend is None:
        extend = duration is None and not store.FIDELITY[fidelity].quick

    def scene_of(length: float) -> dict:
        return store.paper_scene(rate, fidelity, n=n, init="run", path=str(start.path.resolve()),
                                 disordered=True, name=name, duration=length)

    length = base
    stored = store.stored_duration(Path(runs) / name)
    if extend and stored is not None and stored > base * (1 + 1e-12) and \
            store.plan_run(scene_of(stored), Path(runs) / name) in ("reuse", "resume"):
        length = stored  # extended before
    run = ensure(runs, name, scene_of(length), quiet)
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
        run = ensure(runs, name, scene_of(length), quiet)
    return run


def d4_check(runs: Path, fidelity: str, rate: float, start: RunData, quiet: bool = True) -> RunData:
    """D4 rerun: AB4 dt = 1e-3, no overlap repulsion, ``D4_DURATIONS[fidelity][rate]`` strain."""
    n = start.traj.n_particles
    name = f"n{n}_{store.rate_label(rate)}_d4_from_{start.name}"
    scene = store.paper_scene(rate, fidelity, n=n, init="run", path=str(start.path.resolve()),
                              disordered=False, name=name, duration=D4_DURATIONS[fidelity][rate])
    scene["integrator"] = {"name": "ab4", "dt": 1e-3}
    return ensure(runs, name, scene, quiet)


def ordered_eta(run: RunData, skip: float = ORDERED_TE) -> float:
    """Mean eta of an ordered run after its start transient (onset reference eta_0)."""
    t, eta = run.traj.t, run.traj.eta
    return float(np.mean(eta[t >= min(skip, t[-1] / 2)]))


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


def write_csv(path: Path, header: list[str], rows) -> None:
    """Small CSV writer (numbers with 10 significant digits)."""
    def fmt(v):
        if v is None:
            return ""
        if isinstance(v, (float, np.floating)):
            return f"{float(v):.10g}"
        return str(v)
    lines = [",".join(header)] + [",".join(fmt(v) for v in r) for r in rows]
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text("\n".join(lines) + "\n")


def output_dirs(args) -> tuple[Path, Path]:
    """``(out, runs)`` of a parsed :func:`base_parser`: the given folders, else
    ``results/<figure>`` and ``results/onset_runs`` at the standard level (what the make
    targets use) and the same with ``-<fidelity>`` appended otherwise, so that a quick
    look never replaces the standard verdicts or runs (as figure 3's ``default_out``)."""
    suffix = "" if args.fidelity == "standard" else f"-{args.fidelity}"
    out = Path(args.out) if args.out else REPO / "results" / f"{args.figure}{suffix}"
    runs = Path(args.runs) if args.runs else Path(f"{DEFAULT_RUNS}{suffix}")
    return out, runs


def base_parser(description: str, figure: str):
    """argparse with ``--fidelity``, ``--runs``, ``--out``, ``--verbose``."""
    import argparse

    p = argparse.ArgumentParser(description=description)
    p.add_argument("--fidelity", choices=FIDELITIES, default="standard")
    p.add_argument("--runs", default=None,
                   help="run store shared by figures 6-10, 15-16 (default results/onset_runs"
                        "[-<fidelity>])")
    p.add_argument("--out", default=None,
                   help=f"output folder (default results/{figure}[-<fidelity>])")
    p.set_defaults(figure=figure)
    p.add_argument("--verbose", action="store_true", default=True,
                   help="engine progress bars (the default)")
    p.add_argument("--quiet", dest="verbose", action="store_false", help="no progress bars")
    return p


#: Doublets are searched in [onset + a, onset + b] (the window of
#: :func:`sdrepro.analysis.evaluate.evaluate_onset`: figure 7 shows doublets
#: from t = 315, onset ~330, full disorder by 344.6).
DOUBLET_WINDOW = (-60.0, 20.0)

#: Delta y_D is followed until the pair separates beyond this [a] (centre
#: distance; contact is 2, the in-layer spacing R0 = 2.06).
BREAK_DISTANCE = 3.0


def onset_of(run: RunData, eta0: float):
    """Onset [strain since the start] by the :mod:`sdrepro.analysis.onset` rule, or None."""
    from sdrepro.analysis import onset as _onset

    res = _onset.detect_onset(run.traj.t, run.traj.eta, _onset.OnsetCriterion(), eta_ordered=eta0)
    return res.onset


def choose_doublet(traj: Trajectory, onset):
    """The doublet whose Delta y_D is followed (figures 8 and 16) and how it was chosen.

    Rule: with an onset, the most rotated doublet of
    :func:`sdrepro.analysis.doublets.find_doublets` in ``onset + DOUBLET_WINDOW``
    (``"doublet"``). Without an onset in the run, or no doublet found there,
    the in-layer neighbour pair (distance < 2.5, |dy| < 1 at t = 0) with the
    largest final |dy| (``"pre-onset pair"``): in the linear regime every
    pair's Delta y follows the same unstable mode, so its growth rate is the
    one a later doublet would show.

    The track is followed from the start of the run until the pair first
    separates beyond :data:`BREAK_DISTANCE` (after that Delta y_D no longer
    describes a doublet, :func:`sdrepro.analysis.doublets.delta_y_d`).

    Returns:
        ``(PairTrack, how, doublets_found)``.
    """
    from sdrepro.analysis import doublets as _doub
    from sdrepro.analysis.trajectory import pair_separations

    found = []
    if onset is not None:
        lo = max(0.0, onset + DOUBLET_WINDOW[0])
        hi = min(float(traj.t[-1]), onset + DOUBLET_WINDOW[1])
        found = _doub.find_doublets(traj, lo, hi)
    if found:
        best = _doub.select_doublet(found)
        track = _doub.track_pair(traj, best.i, best.j, break_distance=BREAK_DISTANCE)
        return track, "doublet", found
    ii, jj, dr = pair_separations(traj.positions[0], traj.offsets[0], traj.hx, traj.hy)
    r = np.hypot(dr[:, 0], dr[:, 1])
    cand = np.flatnonzero((r < 2.5) & (np.abs(dr[:, 1]) < 1.0))
    if cand.size == 0:
        raise ValueError("traj: no in-layer neighbour pair (distance < 2.5 a, |dy| < 1 a) at t = 0")
    tracks = [_doub.track_pair(traj, int(ii[c]), int(jj[c]), break_distance=BREAK_DISTANCE)
              for c in cand]
    best = max(tracks, key=lambda tr: tr.delta_y[-1])
    return best, "pre-onset pair", found


#: Shortest exponential-growth window [samples]: 5 strain units at 10 samples
#: per unit, i.e. five layer-passing periods of the Delta y_D oscillation.
#: With the default of :func:`sdrepro.analysis.growth.growth_window` (5
#: samples, 0.4 strain) round-off-level noise (Delta y_D ~ 1e-13 in runs that
#: do not grow) yields windows with R^2 >= 0.95 and > 1 decade, e.g. the quick
#: 20 s^-1 run: 4.0-4.7, "rate" 4.8. D1, D2, Z5 and S6 are judged with this
#: floor.
MIN_FIT_POINTS = 51


def fit_growth(t, y, r2_min: float = 0.95):
    """:func:`sdrepro.analysis.growth.growth_window` with :data:`MIN_FIT_POINTS`; None if none."""
    from sdrepro.analysis import growth as _grow

    try:
        return _grow.growth_window(t, y, r2_min=r2_min, min_points=MIN_FIT_POINTS)
    except ValueError:
        return None


def fit_summary(fit) -> dict | None:
    """JSON-friendly view of an :class:`~sdrepro.analysis.growth.ExponentialFit`."""
    if fit is None:
        return None
    return {"rate": fit.rate, "stderr": fit.stderr, "r2": fit.r2,
            "window": [fit.t_start, fit.t_stop], "decades": fit.decades}


def growth_series(track) -> tuple[np.ndarray, np.ndarray]:
    """``(t, Delta y_D)`` of a pair track without the samples where Delta y_D is
    exactly 0 (an exactly aligned pair, e.g. at the unperturbed lattice start):
    the log-linear fits of :mod:`sdrepro.analysis.growth` need y > 0."""
    keep = track.delta_y > 0.0
    return track.t[keep], track.delta_y[keep]


def run_main(main) -> int:
    """Run a script's ``main`` and turn an interrupted or failed run (``RunFailed``,
    its checkpoint kept) into exit code 1 with the resume hint, as figure 3 does."""
    import sys

    try:
        return main()
    except store.RunFailed as exc:
        print(f"{Path(sys.argv[0]).name}: {exc}\n{Path(sys.argv[0]).name}: rerun the same "
              "command to resume.", file=sys.stderr)
        return 1
