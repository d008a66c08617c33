"""Histories of a protocol and their ensembles (issue 14 items 2, 4, 5).

A *history* is one complete protocol run with its own seed of chaos:

* the sequential protocol (paper section 3.1, :mod:`sdrepro.protocols.sequential`):
  its own random starts, seed = base seed + 2k for the 0.1 s^-1 start (1997, 1999, ...)
  and for the gdot* = inf start (1998, 2000, ...): every start of the ensemble distinct
  (:func:`sequential_history_spec`, :func:`sdrepro.ensemble.history_seeds`);
* the onset protocol (section 3.2, :mod:`sdrepro.protocols.onset`): its own small
  perturbation of the ordered start, normal displacements of the paper's ~1e-10 a
  (section 3.4; ``reference_data/ensemble.toml`` ``[histories] perturbation``) seeded by k
  (:func:`perturbed_positions`, :func:`perturbed_start_file`).

History 0 is the single-history path: the same scenes and seeds (no perturbation), so
``--histories 1`` is today's run, unchanged, in today's folder.

**Layout.** ``K >= 2`` histories of ``<figure>`` at ``<fidelity>`` live under
``<results>/ensemble/<figure>[-<fidelity>]/h<kk>/`` (:func:`history_dir`), each with the
figure's normal layout (its runs in ``h<kk>/runs`` for the sequential protocol; the onset
figures share ``<results>/ensemble/onset_runs[-<fidelity>]/h<kk>`` as their run store, as
figures 6-10 share ``onset_runs`` today), reused and resumed by the run store
(:mod:`sdrepro.runs`) like a single run. The ensemble verdicts (:func:`sdrepro.ensemble.ensemble_table`)
are ``<results>/ensemble/<figure>[-<fidelity>]/verdicts.json``.

**Scheduling.** A history task (:func:`run_script_history`, module level and picklable)
runs one history of a reproduction script -- the script itself, in a child process,
with ``--history k --out h<kk>`` -- so that its protocol and its evaluator are the
script's own, and writes that history's ``verdicts.json``. :func:`dispatch` sends the K
tasks to :func:`sdrepro.ensemble.run_tasks` (a dask LocalCluster of ``--workers`` or the
scheduler at ``--scheduler``). A worker killed mid-history kills its child
(``PR_SET_PDEATHSIG``); the scheduler reruns the task on another worker, which reuses the
finished runs and resumes the interrupted one from its checkpoint.

Units: shear rates in 1/s, displacements in a (the particle radius).
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from sdrepro import paths
from sdrepro.validation import ENSEMBLE_FOLDER

__all__ = [
    "ENSEMBLE_FOLDER",
    "history_config",
    "ensemble_dir",
    "history_dir",
    "onset_runs_dir",
    "refine_critical",
    "sequential_history_spec",
    "perturbed_positions",
    "perturbed_start_file",
    "add_history_options",
    "check_history_options",
    "ScriptHistory",
    "run_script_history",
    "Ensemble",
    "dispatch",
    "dispatch_or_exit",
    "figure3_runs",
    "read_rows_csv",
    "critical_rate_distribution",
    "add_critical_distribution",
    "sequential_ensemble_entries",
    "size_study_disorder",
    "stored_spread",
]

#: The options :func:`add_history_options` adds (stripped from a history's command line).
_OPTIONS = ("--histories", "--scheduler", "--workers", "--history", "--out", "--runs",
            "--report-finished")


def history_config(path: str | Path | None = None) -> dict:
    """The ``[histories]`` table of ``reference_data/ensemble.toml`` (perturbation [a],
    refined_critical_rates [1/s])."""
    from sdrepro.validation import reference_dir

    path = Path(path) if path is not None else reference_dir() / "ensemble.toml"
    with open(path, "rb") as fh:
        table = tomllib.load(fh)["histories"]
    return {"perturbation": float(table["perturbation"]),
            "refined_critical_rates": tuple(float(r) for r in table["refined_critical_rates"])}


# ----------------------------------------------------------------------------- layout
def ensemble_dir(figure: str, fidelity: str = "standard", results=None) -> Path:
    """``<results>/ensemble/<figure>[-<fidelity>]`` (the ensemble verdicts' folder)."""
    return paths.figure_dir(figure, fidelity, paths.results_root(results) / ENSEMBLE_FOLDER)


def history_dir(figure: str, fidelity: str, k: int, results=None) -> Path:
    """History k's folder, ``ensemble_dir(...)/h<kk>`` (:func:`sdrepro.ensemble.iter_history_dirs`)."""
    from sdrepro.ensemble import iter_history_dirs

    return list(iter_history_dirs(ensemble_dir(figure, fidelity, results), int(k) + 1))[-1]


def onset_runs_dir(fidelity: str, k: int, results=None) -> Path:
    """History k's run store of the onset figures (``ensemble/onset_runs[-<fidelity>]/h<kk>``)."""
    return history_dir("onset_runs", fidelity, k, results)


# ----------------------------------------------------------------------------- sequential
#: Seed step between histories of the sequential protocol: its two random starts (0.1
#: s^-1 and gdot* = inf) have consecutive base seeds (1997, 1998).
SEED_STRIDE = 2


def refine_critical(rates: Sequence[float]) -> tuple[float, ...]:
    """``rates`` with the refined critical grid (``[histories] refined_critical_rates``:
    10, 11, ..., 15 1/s) inserted, increasing."""
    return tuple(sorted(set(float(r) for r in rates) | set(history_config()["refined_critical_rates"])))


def sequential_history_spec(spec, k: int):
    """History k of a :class:`~sdrepro.protocols.sequential.SequentialSpec`: its random
    starts with seed + s k and hs_seed + s k (k = 0: ``spec`` itself), s =
    :data:`SEED_STRIDE`, whether or not the spec runs hard spheres (figure 14's N = 25
    and figures 4, 5 reuse figure 3's history k), so that no two random starts of an
    ensemble share a seed (with s = 1 history k's 0.1 s^-1 start would be history k-1's
    gdot* = inf start)."""
    from sdrepro.ensemble import history_seeds

    k = _check_k(k)
    stride = SEED_STRIDE
    return dataclasses.replace(spec, seed=history_seeds(spec.seed, k + 1, stride)[k],
                               hs_seed=history_seeds(spec.hs_seed, k + 1, stride)[k])


def _check_k(k) -> int:
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 0:
        raise ValueError(f"history: need an integer >= 0 (0 = the single-history path), got {k!r}")
    return int(k)


# ----------------------------------------------------------------------------- onset
def perturbed_positions(x: np.ndarray, k: int, scale: float | None = None) -> np.ndarray:
    """``x`` (N, 2) [a] plus history k's displacements: normal, standard deviation
    ``scale`` [a] per component (default ``[histories] perturbation`` = 1e-10, section
    3.4), from ``numpy.random.default_rng(k)``. History 0: ``x`` unchanged (a copy)."""
    k = _check_k(k)
    x = np.array(x, dtype=float)
    if k == 0:
        return x
    scale = history_config()["perturbation"] if scale is None else float(scale)
    return x + np.random.default_rng(k).normal(0.0, scale, size=x.shape)


def perturbed_start_file(run_dir: str | Path, k: int, out_dir: str | Path, n: int | None = None,
                         scale: float | None = None) -> Path:
    """History k's start: the final positions of the run in ``run_dir`` perturbed by
    :func:`perturbed_positions`, written to ``out_dir/<run name>_h<kk>.npz`` (a
    ``particles.init = "file"`` source, at strain 0).

    Raises:
        ValueError: the run's final strain is not a whole Lees-Edwards period (the file
            start is at strain 0, so its image lattice would change); k = 0 (use the run).
    """
    from sdrepro import io as sdio

    k = _check_k(k)
    if k == 0:
        raise ValueError("history: 0 is the unperturbed start; use the run itself")
    run_dir = Path(run_dir)
    strain = float(sdio.load_final_strain(run_dir))
    if abs(strain - round(strain)) > 1e-9:
        raise ValueError(f"{run_dir}: final strain {strain!r} is not a whole Lees-Edwards period; "
                         "a file start (strain 0) would shift its image lattice: end the run "
                         "at a whole strain")
    x = perturbed_positions(sdio.load_final_positions(run_dir, n), k, scale)
    path = Path(out_dir) / f"{run_dir.name}_h{k:02d}.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    import io as _io

    buf = _io.BytesIO()
    np.savez(buf, positions=x)
    sdio.atomic_write_bytes(path, buf.getvalue())
    return path


# ----------------------------------------------------------------------------- options
def add_history_options(parser: argparse.ArgumentParser, internal_runs: str | None = None) -> None:
    """``--histories K``, ``--scheduler ADDRESS``, ``--workers W`` (and the internal
    ``--history k`` a history task runs with).

    ``internal_runs``: what a single history of this script runs on the cluster when
    ``--workers`` / ``--scheduler`` come without ``--histories`` (its independent runs:
    figure 6's rates, figure 14's sizes, figure 15's starts; :func:`internal_cluster`);
    None: the options schedule histories only."""
    g = parser.add_argument_group("ensembles (sdrepro.protocols.histories)")
    g.add_argument("--histories", type=int, default=1,
                   help="K >= 2: run K histories on dask under <results>/ensemble/ and write "
                        "the ensemble verdicts (default 1: the single-history path)")
    g.add_argument("--scheduler", default=None,
                   help="address of a running dask scheduler (tcp://host:8786); default a "
                        "LocalCluster on this machine")
    also = f"; with --histories 1: {internal_runs} run on the cluster" if internal_runs else ""
    g.add_argument("--workers", type=int, default=None,
                   help=f"LocalCluster workers (default: one per core){also}")
    g.add_argument("--report-finished", action="store_true",
                   help="with --histories K: run nothing; write the ensemble verdicts over the "
                        "histories that have finished (marked partial; a report while the "
                        "ensemble runs elsewhere or after it was interrupted)")
    g.add_argument("--history", type=int, default=None, help=argparse.SUPPRESS)
    parser.set_defaults(internal_runs=internal_runs)


def check_history_options(args) -> None:
    """Refuse bad ``--histories`` / ``--workers`` / ``--scheduler`` before any work."""
    if args.histories is None or args.histories < 1:
        raise ValueError(f"--histories: need K >= 1 (1 = the single-history path), got {args.histories}")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers: need W >= 1, got {args.workers}")
    if args.histories == 1 and (args.workers is not None or args.scheduler is not None) \
            and not getattr(args, "internal_runs", None):
        raise ValueError("--workers/--scheduler schedule histories here: give --histories K >= 2 too "
                         "(figures 6, 14 and 15 also run their independent runs on a cluster "
                         "with --histories 1)")
    if args.history is not None:
        _check_k(args.history)
    if getattr(args, "report_finished", False) and args.histories < 2:
        raise ValueError("--report-finished: give --histories K >= 2 (the ensemble to report on)")
    if args.scheduler is not None:
        from sdrepro.ensemble import ClusterSpec

        ClusterSpec(scheduler=args.scheduler)


def internal_cluster(args):
    """The :class:`sdrepro.ensemble.ClusterSpec` a single history runs its independent runs
    on (issue 14 item 3): ``--workers`` / ``--scheduler`` given with ``--histories 1`` on a
    script that has such runs (``add_history_options(internal_runs=...)``); None otherwise,
    and always inside a history task (its history already has a worker)."""
    if args.history is not None or args.histories != 1 or not getattr(args, "internal_runs", None):
        return None
    if args.workers is None and args.scheduler is None:
        return None
    from sdrepro.ensemble import ClusterSpec

    return ClusterSpec(scheduler=args.scheduler, workers=args.workers)


def run_independent(fn: Callable, items: Sequence, cluster, desc: str) -> list:
    """Run a protocol's independent runs ``fn(item)`` on ``cluster`` (a
    :class:`sdrepro.ensemble.ClusterSpec` from :func:`internal_cluster`, issue 14 item 3)
    before the protocol's own serial pass, which then finds every run in the store and
    reuses it, so the results are the serial path's (same scenes, same run folders).
    ``cluster`` None: nothing (the serial pass runs them); dask is imported only when a
    cluster is given. ``fn`` must be a module-level function (dask pickles it by reference)."""
    if cluster is None or not items:
        return []
    from sdrepro.ensemble import run_tasks  # noqa: PLC0415 - dask for clusters only

    return run_tasks(fn, list(items), cluster=cluster, desc=desc)


def _strip(argv: Sequence[str], names: Sequence[str]) -> list[str]:
    """``argv`` without the options ``names`` and their values (``--x v`` and ``--x=v``)."""
    out, skip = [], False
    for a in argv:
        if skip:
            skip = False
            continue
        name = a.split("=", 1)[0]
        if name in names:
            skip = "=" not in a
            continue
        out.append(a)
    return out


# ----------------------------------------------------------------------------- tasks
@dataclass(frozen=True)
class ScriptHistory:
    """One history task: ``python <script> <argv>`` (argv holds ``--history k --out folder``).

    Attributes:
        script: path of the reproduction script; argv: its arguments;
        k: the history; folder: its output folder (``verdicts.json``, ``history.log``).
    """

    script: str
    argv: tuple
    k: int
    folder: str


def _die_with_parent() -> None:  # pragma: no cover - runs in the child
    """The child dies with its worker (Linux PR_SET_PDEATHSIG), so that a killed worker's
    rescheduled history never runs beside an orphan writing the same run."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)
    except (OSError, AttributeError):
        pass


def run_script_history(task: ScriptHistory) -> dict:
    """Run one history (module level: dask pickles it by reference).

    Returns ``{k, folder, exit_code, wall_s}``; exit codes 0 and 1 (a claim misses) are
    results, anything else (an interrupted run, a bad option) raises with the log's tail
    (dask retries the task; the run store resumes it).
    """
    folder = Path(task.folder)
    folder.mkdir(parents=True, exist_ok=True)
    log = folder / "history.log"
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", NUMBA_NUM_THREADS="1")
    t0 = time.perf_counter()
    with open(log, "ab") as fh:
        fh.write(f"\n# {time.strftime('%Y-%m-%dT%H:%M:%S')} {task.script} "
                 f"{' '.join(task.argv)}\n".encode())
        fh.flush()
        proc = subprocess.run([sys.executable, task.script, *task.argv], stdout=fh,
                              stderr=subprocess.STDOUT, env=env,
                              preexec_fn=_die_with_parent if os.name == "posix" else None)
    wall = time.perf_counter() - t0
    if proc.returncode not in (0, 1) or not (folder / "verdicts.json").is_file():
        tail = log.read_text(errors="replace")[-2000:]
        raise RuntimeError(f"history {task.k} ({task.script}) exited {proc.returncode}; "
                           f"log {log}:\n{tail}")
    return {"k": task.k, "folder": str(folder), "exit_code": proc.returncode, "wall_s": wall}


@dataclass
class Ensemble:
    """A finished ensemble: its folder, per-history folders and the ensemble table.

    ``exit_code``: 1 when a claim's ensemble verdict is a miss, else 0.
    """

    figure: str
    folder: Path
    history_dirs: list
    table: dict
    wall_s: float

    @property
    def exit_code(self) -> int:
        return int(any(v["verdict"] == "miss" for v in self.table["verdicts"].values()))


def dispatch(args, argv: Sequence[str] | None, *, script: str | Path, figure: str,
             onset_runs: bool = False, extra_argv: Sequence[str] = (), finish: Callable[["Ensemble"], None] | None = None,
             log: Callable[[str], None] = print) -> Ensemble | None:
    """The ensemble path of a reproduction script, or None for the single-history path.

    Args:
        args: parsed arguments (with :func:`add_history_options`'s and ``fidelity``,
            ``results``).
        argv: the script's arguments (None: ``sys.argv[1:]``); each history runs the
            script with them, less the ensemble options, plus ``--history k --out h<kk>``
            (and ``--runs`` its onset run store with ``onset_runs``), after ``extra_argv``
            (figure 3: ``--jobs 1``, one process per history).
        script: the script's path (``__file__``).
        figure: the figure's folder name (``figure3``, ``figure6``, ...).
        finish: called with the :class:`Ensemble` before its table is written (adds
            figure-specific entries to ``ens.table``, draws the ensemble figure).

    Returns None when ``--histories 1`` or inside a history task (``--history k``): the
    script goes on as today. Else runs the K histories through
    :func:`sdrepro.ensemble.run_tasks`, writes ``verdicts.json`` of the ensemble
    (:func:`sdrepro.ensemble.ensemble_table`) and returns the :class:`Ensemble`.
    """
    check_history_options(args)
    if args.history is not None or args.histories == 1:
        return None
    from sdrepro.ensemble import (ClusterSpec, TaskFailed, ensemble_table, format_ensemble_table, run_tasks,
                                  write_ensemble_table)

    argv = list(sys.argv[1:] if argv is None else argv)
    base = _strip(argv, _OPTIONS)
    fid = args.fidelity
    folder = ensemble_dir(figure, fid, args.results)
    tasks = []
    for k in range(args.histories):
        hdir = history_dir(figure, fid, k, args.results)
        extra = [*extra_argv, "--history", str(k), "--out", str(hdir)]
        if onset_runs:
            extra += ["--runs", str(onset_runs_dir(fid, k, args.results))]
        tasks.append(ScriptHistory(str(Path(script).resolve()), tuple(base + extra), k, str(hdir)))
    log(f"{figure}: {args.histories} histories at fidelity {fid} in {folder}/h00..h{args.histories - 1:02d}")
    t0 = time.perf_counter()

    def done(i, res):
        log(f"  history {res['k']:2d} done in {res['wall_s']:.0f} s (exit {res['exit_code']}): "
            f"{res['folder']}/verdicts.json")

    hdirs = [Path(t.folder) for t in tasks]
    if getattr(args, "report_finished", False):
        hdirs = [h for h in hdirs if (h / "verdicts.json").is_file()]
        if not hdirs:
            raise ValueError(f"--report-finished: no history under {folder} has finished "
                             "(no h<kk>/verdicts.json yet); run the ensemble without it")
        log(f"{len(hdirs)} of {args.histories} histories finished: {', '.join(h.name for h in hdirs)}")
    failed = []
    if not getattr(args, "report_finished", False):
        # a history that fails (e.g. a jammed layer: a scene error a resume replays) is
        # named in the table and left out of the verdicts, not the end of the ensemble
        results = run_tasks(run_script_history, tasks,
                            cluster=ClusterSpec(scheduler=args.scheduler, workers=args.workers),
                            desc=f"{figure} histories", on_done=done, log=log, keep_going=True)
        failed = [{"history": hdirs[r.index].name, "error": r.error} for r in results
                  if isinstance(r, TaskFailed)]
        bad = {f["history"] for f in failed}
        hdirs = [h for h in hdirs if h.name not in bad]
        if not hdirs:
            raise RuntimeError(f"{figure}: every history failed; the first: {failed[0]['error']}")
    tables = [json.loads((h / "verdicts.json").read_text()) for h in hdirs]
    meta = {"fidelity": fid, "figure": figure, "history_dirs": [h.name for h in hdirs],
            "histories_requested": args.histories, "partial": len(hdirs) < args.histories,
            "failed": failed,
            "scheduler": None if getattr(args, "report_finished", False) else
            args.scheduler or f"LocalCluster({args.workers or os.cpu_count()} workers)",
            "command": [Path(script).name, *base]}
    ens = Ensemble(figure, folder, hdirs, ensemble_table(figure, tables, meta=meta),
                   time.perf_counter() - t0)
    ens.table["meta"]["wall_s"] = ens.wall_s
    if finish is not None:
        finish(ens)
    write_ensemble_table(folder / "verdicts.json", ens.table)
    log(format_ensemble_table(ens.table))
    log(f"ensemble of {len(hdirs)} histories in {ens.wall_s:.0f} s; verdicts in {folder}/verdicts.json")
    return ens


def dispatch_or_exit(args, argv, script, figure: str, **kw) -> Ensemble | None:
    """:func:`dispatch`, a bad ensemble option ending the script with exit status 2 and
    the message (before any work)."""
    try:
        if getattr(args, "runs_from", None) and (args.histories > 1 or args.history is not None):
            raise ValueError("--runs-from: each history reads its own figure-3 history "
                             "(results/ensemble/figure3[-<fidelity>]/h<kk>); drop --runs-from")
        return dispatch(args, argv, script=script, figure=figure, **kw)
    except ValueError as exc:
        print(f"{Path(script).name}: error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None


def figure3_runs(args) -> Path:
    """Where a figure that reuses figure 3's runs (figures 4, 5, 14's N = 25) finds them:
    history k's figure-3 folder inside a history task, else ``--runs-from``, else figure
    3's folder."""
    if args.history is not None:
        return history_dir("figure3", args.fidelity, args.history, args.results)
    if getattr(args, "runs_from", None):
        return Path(args.runs_from).resolve()
    return paths.figure_dir("figure3", args.fidelity, args.results)


# ----------------------------------------------------------------------------- figure 3
def read_rows_csv(path: str | Path) -> dict[float, dict]:
    """The per-rate rows of a figure-3 CSV (:func:`sdrepro.protocols.sequential.write_rows_csv`):
    rate [1/s] (inf: hard spheres) -> {column: float or bool}."""
    rows = {}
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            row = {}
            for key, text in r.items():
                if text in ("True", "False"):
                    row[key] = text == "True"
                else:
                    try:
                        row[key] = float(text)
                    except (TypeError, ValueError):
                        row[key] = text
            rows[float(r["gdot"])] = row
    return rows


def critical_rate_distribution(values: Sequence[float], disordered: Sequence[Mapping[float, bool]],
                               grid: Sequence[float] | None = None) -> dict:
    """The critical rate (V4, Z3) over histories as a distribution on the rate grid.

    Args:
        values: each history's critical rate [1/s] (:func:`sdrepro.evaluate.critical_rate`;
            inf: no order-to-disorder transition).
        disordered: each history's rate -> the run disordered (finite rates).
        grid: the rates reported (default: every rate of ``disordered``).

    Returns ``{grid, values, critical_fraction: {rate: fraction of histories whose
    critical rate it is}, none_fraction (no transition), disordering_fraction: {rate:
    fraction of histories whose run at that rate disorders}, histories}``.
    """
    k = len(values)
    if k == 0 or len(disordered) != k:
        raise ValueError(f"values, disordered: need one entry per history, got {k} and {len(disordered)}")
    grid = sorted({float(g) for d in disordered for g in d} if grid is None else map(float, grid))
    vals = [float(v) for v in values]
    crit = {f"{g:g}": sum(v == g for v in vals) / k for g in grid}
    dis = {f"{g:g}": sum(bool(d.get(g, False)) for d in disordered) / sum(g in d for d in disordered)
           for g in grid if any(g in d for d in disordered)}
    return {"grid": grid, "values": [v if math.isfinite(v) else "inf" for v in vals],
            "critical_fraction": crit, "none_fraction": sum(not math.isfinite(v) for v in vals) / k,
            "disordering_fraction": dis, "histories": k}


def sequential_ensemble_entries(ens: Ensemble, csv_name: str = "figure3.csv",
                                critical_claim: str = "V4_critical_shear_rate_N25") -> dict:
    """Figure-3 entries of a sequential ensemble, added to ``ens.table``:

    * ``eta_bar``: rate -> the eta-bar of each history (for the ensemble's spread);
    * ``verdicts[critical_claim]["distribution"]``: :func:`critical_rate_distribution` of
      the histories' critical rates (their verdicts' values) with the fraction of
      histories disordering at each rate (their CSV's ``disordered``).

    Returns the ``eta_bar`` mapping with float keys.
    """
    rows = [read_rows_csv(h / csv_name) for h in ens.history_dirs]
    rates = sorted({g for r in rows for g in r})
    spread = {g: [r[g]["eta_mean"] for r in rows if g in r] for g in rates}
    ens.table["eta_bar"] = {f"{g:g}": v for g, v in spread.items()}
    add_critical_distribution(ens, critical_claim, [
        {g: bool(x["disordered"]) for g, x in r.items() if math.isfinite(g)} for r in rows])
    return spread


def add_critical_distribution(ens: Ensemble, claim_id: str,
                              disordered: Sequence[Mapping[float, bool]]) -> dict | None:
    """Put :func:`critical_rate_distribution` of ``claim_id`` (V4, Z3) under
    ``ens.table["verdicts"][claim_id]["distribution"]``: the histories' critical rates
    (the values of their verdicts) and ``disordered`` (one rate -> disordered mapping per
    history, in history order). Histories where the claim was not run are left out."""
    entry = ens.table["verdicts"].get(claim_id)
    if entry is None:
        return None
    values, dis = [], []
    for h, d in zip(ens.history_dirs, disordered):
        v = json.loads((h / "verdicts.json").read_text())["verdicts"].get(claim_id, {})
        if v.get("verdict") in (None, "not run"):
            continue
        values.append(float(v["value"]))
        dis.append(d)
    if values:
        entry["distribution"] = critical_rate_distribution(values, dis)
        return entry["distribution"]
    return None


def size_study_disorder(path: str | Path, n: int = 36) -> dict[float, bool]:
    """rate -> disordered of N's sequential runs in a figure-14 CSV (Z3's input)."""
    out = {}
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            if int(float(r["N"])) == n and r["start"] == "sequential":
                out[float(r["gdot"])] = r["disordered"] == "True"
    return out


def stored_spread(figure: str, fidelity: str, results=None) -> dict | None:
    """The ``eta_bar`` spread (rate -> values over histories) of a stored sequential
    ensemble of ``figure`` (:func:`sequential_ensemble_entries`), or None without one."""
    path = ensemble_dir(figure, fidelity, results) / "verdicts.json"
    if not path.is_file():
        return None
    spread = json.loads(path.read_text()).get("eta_bar")
    return {float(g): v for g, v in spread.items()} if spread else None
