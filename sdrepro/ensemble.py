"""Verdicts over ensembles of chaotic histories, scheduled on ``dask.distributed``.

A sheared suspension from a random start is chaotic: a round-off change gives another,
equally valid trajectory, and a claim judged on one trajectory (V4's critical rate, the
doublet claims D3 and O8, G4's maximum) can flip with it. A *history* is one complete
protocol run from its own random start or its own small perturbation; this module

* schedules histories (or any independent, resumable runs) on a ``dask.distributed``
  cluster: a :class:`distributed.LocalCluster` sized to the machine by default, or an
  existing scheduler by address (:func:`run_tasks`). Each task writes to the run store
  (:mod:`sdrepro.runs`), which reuses finished runs and resumes checkpointed ones, so a
  task whose worker dies is rescheduled on another worker and resumes there;
* turns the per-history verdicts of one claim into an ensemble verdict by the rule of
  ``reference_data/ensemble.toml`` (:func:`ensemble_verdict`): the values' median, the
  16-84 % interval, min/max, the fraction of histories passing, the verdict, and a
  "history-dependent" flag.

Nothing in the single-run path imports this module, and this module imports dask only
inside :func:`run_tasks` (dask is needed for ensembles only).
"""
from __future__ import annotations

import json
import math
import os
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from sdrepro.validation import (Claim, atomic_write_text, in_band, load_claims, load_deviations,
                                matches_record, normalise_key, reference_dir)

#: Verdicts a history can give a claim (validation.VERDICTS) and the ensemble's extra flag.
HISTORY_DEPENDENT = "history-dependent"


# ----------------------------------------------------------------------------- the rule
@dataclass(frozen=True)
class EnsembleRule:
    """The ensemble verdict rule (``reference_data/ensemble.toml``, fixed before the runs).

    Attributes:
        min_pass_fraction: pass needs at least this fraction of histories passing (and,
            for a banded numeric claim, the band to hold the median).
        history_dependent: (lo, hi): the claim is reported as history-dependent when its
            pass fraction lies in [lo, hi].
        interval_percentiles: percentiles of the quoted interval (16, 84).
    """

    min_pass_fraction: float = 0.5
    history_dependent: tuple[float, float] = (0.2, 0.8)
    interval_percentiles: tuple[float, float] = (16.0, 84.0)


def load_ensemble_rule(path: str | Path | None = None) -> EnsembleRule:
    """Read the rule table of ``ensemble.toml``."""
    path = Path(path) if path is not None else reference_dir() / "ensemble.toml"
    with open(path, "rb") as fh:
        rule = tomllib.load(fh)["rule"]
    return EnsembleRule(min_pass_fraction=float(rule["min_pass_fraction"]),
                        history_dependent=tuple(float(x) for x in rule["history_dependent"]),
                        interval_percentiles=tuple(float(x) for x in rule["interval_percentiles"]))


# ------------------------------------------------------------------------ the statistics
def _number(value: Any) -> float | None:
    if isinstance(value, bool):
        return None
    try:
        x = float(value)
    except (TypeError, ValueError):
        return None
    return x


def _stats(xs: Sequence[float], percentiles: tuple[float, float]) -> dict | None:
    """Median, interval, min and max of the finite values (None when there are none)."""
    finite = np.array([x for x in xs if x is not None and math.isfinite(x)], dtype=float)
    if finite.size == 0:
        return None
    lo, hi = np.percentile(finite, percentiles)
    return {"median": float(np.median(finite)), "interval": [float(lo), float(hi)],
            "min": float(finite.min()), "max": float(finite.max()), "n_finite": int(finite.size)}


def value_statistics(values: Sequence[Any], percentiles=(16.0, 84.0)) -> dict | None:
    """Statistics of one claim's values over histories.

    Numbers give ``{median, interval, min, max, n_finite}``; mappings of numbers (a value
    per shear rate, say) give those statistics per key, under ``"per_key"``; anything
    else (qualitative values) gives None.
    """
    nums = [_number(v) for v in values]
    if values and all(x is not None for x in nums):
        return _stats(nums, percentiles)
    if values and all(isinstance(v, Mapping) for v in values):
        rows = [{normalise_key(k): x for k, x in v.items()} for v in values]
        keys = sorted({k for r in rows for k in r}, key=lambda k: (_number(k) is None, _number(k) or 0, k))
        per = {}
        for k in keys:
            col = [_number(r.get(k)) for r in rows]
            if any(x is not None for x in col):
                per[k] = _stats([x for x in col if x is not None], percentiles)
        return {"per_key": per} if per else None
    return None


def ensemble_verdict(claim_id: str, history_verdicts: Sequence[Mapping], *,
                     rule: EnsembleRule | None = None, claims: Mapping[str, Claim] | None = None,
                     deviations: Mapping[str, dict] | None = None) -> dict:
    """The ensemble verdict on one claim from its verdict in each history.

    Args:
        claim_id: an id of ``claims.toml``.
        history_verdicts: one ``Verdict.as_dict()``-shaped mapping per history
            (``value``, ``verdict``, ``reason``), in history order.
        rule, claims, deviations: preloaded tables (default: read reference_data/).

    Returns:
        ``{values, median, interval, min, max, band, pass_fraction, histories, verdict,
        history_dependent, reason}`` (``median``/``interval`` None for qualitative
        values; ``per_key`` statistics for mapping values). Histories whose verdict is
        "not run" do not count; all "not run" gives "not run".

    The rule (``ensemble.toml``): pass when at least ``min_pass_fraction`` of the
    histories pass and, for a banded claim with numeric values, the band holds the median
    (each key's median for mapping values). Otherwise "deviation" when at least
    ``min_pass_fraction`` of the histories pass or are documented deviations and every
    non-passing history matches the deviation's record; else "miss".
    """
    rule = load_ensemble_rule() if rule is None else rule
    claims = load_claims() if claims is None else claims
    deviations = load_deviations() if deviations is None else deviations
    claim = claims[claim_id]
    ran = [v for v in history_verdicts if v.get("verdict") != "not run"]
    out: dict[str, Any] = {"histories": len(ran), "values": [v.get("value") for v in ran],
                           "median": None, "interval": None, "min": None, "max": None,
                           "band": None if claim.band is None else [float(b) for b in claim.band]}
    if not ran:
        out.update(pass_fraction=None, verdict="not run", history_dependent=False,
                   reason=f"not run in any of {len(history_verdicts)} histories")
        return out
    n_pass = sum(v.get("verdict") == "pass" for v in ran)
    frac = n_pass / len(ran)
    stats = value_statistics(out["values"], rule.interval_percentiles)
    if stats and "per_key" not in stats:
        out.update({k: stats[k] for k in ("median", "interval", "min", "max")})
    elif stats:
        out["per_key"] = stats["per_key"]
    median_ok = True
    if claim.band is not None and stats is not None:
        if "per_key" in stats:
            median_ok = all(s is not None and in_band(s["median"], claim.band) for s in stats["per_key"].values())
        else:
            median_ok = in_band(stats["median"], claim.band)
    lo, hi = rule.history_dependent
    out["pass_fraction"] = frac
    out["history_dependent"] = bool(lo <= frac <= hi)
    where = f"{n_pass}/{len(ran)} histories pass"
    if stats is not None and "per_key" not in stats:
        where += f"; median {stats['median']:.4g}, {rule.interval_percentiles[0]:g}-" \
                 f"{rule.interval_percentiles[1]:g} % [{stats['interval'][0]:.4g}, {stats['interval'][1]:.4g}]"
    if frac >= rule.min_pass_fraction and median_ok:
        verdict = "pass"
        reason = where
    else:
        failing = [v for v in ran if v.get("verdict") != "pass"]
        documented = [v for v in failing if v.get("verdict") == "deviation"]
        entry = deviations.get(claim_id)
        all_recorded = entry is not None and all(matches_record(entry, v.get("value"))[0] for v in failing)
        if (n_pass + len(documented)) / len(ran) >= rule.min_pass_fraction and all_recorded and documented:
            verdict = "deviation"
            reason = f"{where}; the others are the documented deviation"
        else:
            verdict = "miss"
            reason = where + ("" if median_ok else "; the band does not hold the median")
    out["verdict"] = verdict
    out["reason"] = reason + (f" ({HISTORY_DEPENDENT})" if out["history_dependent"] else "")
    return out


def ensemble_table(name: str, tables: Sequence[Mapping], *, meta: Mapping | None = None,
                   rule: EnsembleRule | None = None, claims=None, deviations=None) -> dict:
    """The ensemble verdicts of every claim in ``tables`` (one verdicts.json dict per history).

    Returns ``{"name", "meta", "verdicts": {claim id: ensemble_verdict(...)}}``; a claim
    missing from a history's table counts as "not run" there.
    """
    rule = load_ensemble_rule() if rule is None else rule
    claims = load_claims() if claims is None else claims
    deviations = load_deviations() if deviations is None else deviations
    ids: list[str] = []
    for t in tables:
        ids += [cid for cid in t.get("verdicts", {}) if cid not in ids]
    verdicts = {}
    for cid in ids:
        per = [t.get("verdicts", {}).get(cid, {"verdict": "not run", "value": None}) for t in tables]
        verdicts[cid] = ensemble_verdict(cid, per, rule=rule, claims=claims, deviations=deviations)
    return {"name": name, "meta": dict(meta or {}, histories=len(tables),
                                       rule={"min_pass_fraction": rule.min_pass_fraction,
                                             "history_dependent": list(rule.history_dependent),
                                             "interval_percentiles": list(rule.interval_percentiles)}),
            "verdicts": verdicts}


def _plain(obj: Any) -> Any:
    """JSON-ready copy: numpy scalars/arrays as Python, non-finite floats as strings."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    return obj


def write_ensemble_table(path: str | Path, table: Mapping) -> Path:
    """Write an ensemble table as JSON (atomically)."""
    return atomic_write_text(path, json.dumps(_plain(table), indent=2) + "\n")


def format_ensemble_table(table: Mapping) -> str:
    """Plain-text summary, one line per claim."""
    meta = table.get("meta", {})
    part = f" (partial: {meta['histories']} of {meta['histories_requested']} finished)" \
        if meta.get("partial") else ""
    lines = [f"{table.get('name', 'ensemble')}: verdicts over {meta.get('histories', '?')} histories{part}"]
    for f in meta.get("failed") or []:
        lines.append(f"  history {f['history']} FAILED and is not counted: {failure_line(f['error'])}")
    for cid, v in table["verdicts"].items():
        frac = "" if v.get("pass_fraction") is None else f"{v['pass_fraction']:.2f}"
        lines.append(f"  {cid:32s} {v['verdict'].upper():9s} pass fraction {frac:>5s}  {v['reason']}")
    return "\n".join(lines)


# ------------------------------------------------------------------------ the scheduler
@dataclass(frozen=True)
class ClusterSpec:
    """Where ensemble tasks run.

    Attributes:
        scheduler: address of an existing dask scheduler (``tcp://host:8786``), or None
            for a LocalCluster on this machine.
        workers: LocalCluster worker processes (None: one per core). Each worker runs one
            task at a time, single-threaded (BLAS too: the matrices are small).
        retries: how often a task is retried after an exception in it (a worker that dies
            is handled by the scheduler itself, which reschedules its task).
    """

    scheduler: str | None = None
    workers: int | None = None
    retries: int = 1

    def __post_init__(self):
        if self.workers is not None and int(self.workers) < 1:
            raise ValueError(f"workers = {self.workers}: give at least 1 worker (or None for one per core)")
        if self.scheduler is not None and "://" not in self.scheduler and ":" not in self.scheduler:
            raise ValueError(f"scheduler = {self.scheduler!r}: give an address such as tcp://host:8786")


def failure_line(error: str, width: int = 300) -> str:
    """The line of a failed task's error that says where its run failed (``the run failed at
    strain ...``), else its last non-empty line; cut to ``width`` characters."""
    lines = [ln.strip() for ln in error.splitlines() if ln.strip()]
    for ln in reversed(lines):
        k = ln.find("the run failed at strain")
        if k >= 0:
            return ln[k:k + width]
    return (lines[-1] if lines else error)[:width]


@dataclass(frozen=True)
class TaskFailed:
    """The result of a task that raised (after its retries), with ``keep_going``.

    Attributes:
        index: the task's position in ``items``.
        error: ``"ExceptionType: message"``, the message's last 1000 characters.
    """

    index: int
    error: str


def run_tasks(fn: Callable, items: Sequence, *, cluster: ClusterSpec | None = None,
              progress: bool = True, desc: str = "histories", log: Callable[[str], None] = print,
              on_done: Callable[[int, Any], None] | None = None, keep_going: bool = False) -> list:
    """Run ``fn(item)`` for every item on a dask cluster; results in item order.

    ``fn`` must be resumable (a rerun after a crash continues from its checkpoint, as the
    run store's runs do) and importable by the workers (a module-level function of an
    installed package). Prints the dashboard link; shows progress per finished task and
    calls ``on_done(index, result)`` as each task finishes (in finishing order).

    A task that raises (after ``cluster.retries``) raises here, the other tasks cancelled;
    with ``keep_going`` its result is a :class:`TaskFailed` instead (logged, ``on_done`` not
    called) and the other tasks go on.
    """
    from distributed import Client, LocalCluster, as_completed  # noqa: PLC0415 - ensembles only

    cluster = cluster or ClusterSpec()
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    local = None
    if cluster.scheduler is None:
        n = cluster.workers or os.cpu_count() or 1
        # one core per worker: the N >= 200 far field's numba threads too (set for the worker
        # processes only: numba refuses a new NUMBA_NUM_THREADS once its threads run here)
        local = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                             dashboard_address=":0", silence_logs=40,
                             env={"NUMBA_NUM_THREADS": os.environ.get("NUMBA_NUM_THREADS", "1")})
        client = Client(local)
    else:
        client = Client(cluster.scheduler)
    try:
        log(f"dask: {len(client.scheduler_info()['workers'])} workers; dashboard {client.dashboard_link}")
        futures = [client.submit(fn, item, key=f"{desc}-{i}-{time.time_ns()}", pure=False,
                                 retries=cluster.retries) for i, item in enumerate(items)]
        index = {f.key: i for i, f in enumerate(futures)}
        results: list = [None] * len(futures)
        bar = None
        if progress:
            from tqdm import tqdm  # noqa: PLC0415

            bar = tqdm(total=len(futures), desc=desc, unit="task")
        try:
            for fut in as_completed(futures):
                i = index[fut.key]
                if keep_going and fut.status == "error":
                    exc = fut.exception()
                    results[i] = TaskFailed(i, f"{type(exc).__name__}: {str(exc)[-1000:]}")
                    log(f"  task {i} failed: {results[i].error.splitlines()[0][:200]}")
                else:
                    results[i] = fut.result()
                    if on_done is not None:
                        on_done(i, results[i])
                if bar is not None:
                    bar.update(1)
        finally:
            if bar is not None:
                bar.close()
        return results
    finally:
        client.close()
        if local is not None:
            local.close()


def canary_task(spec: Mapping) -> dict:
    """A resumable stand-in task, for checking that a cluster reschedules and resumes.

    ``spec``: ``{"path": checkpoint file, "steps": n, "delay": seconds per step}``. It
    counts to ``steps``, writing its count atomically after every step, and resumes from
    the count on disk. Returns ``{"path", "started_at", "steps", "pid"}``; a rerun after a
    killed worker has ``started_at > 0``. (``sdrepro`` uses it in its tests; use it to try
    a new cluster before sending it real histories.)
    """
    path = Path(spec["path"])
    steps, delay = int(spec["steps"]), float(spec["delay"])
    count = int(path.read_text()) if path.is_file() else 0
    started = count
    while count < steps:
        time.sleep(delay)
        count += 1
        atomic_write_text(path, str(count))
    return {"path": str(path), "started_at": started, "steps": count, "pid": os.getpid()}


def history_seeds(base_seed: int, histories: int, stride: int = 1) -> list[int]:
    """Seeds of ``histories`` random-start histories: history k uses ``base_seed + stride k``
    (history 0 is the single-history path). A protocol with m random starts whose base
    seeds are consecutive (the sequential protocol's 1997 and 1998) uses ``stride = m``,
    so that no two starts of the ensemble share a seed."""
    if int(histories) < 1:
        raise ValueError(f"histories = {histories}: give at least 1")
    if int(stride) < 1:
        raise ValueError(f"stride = {stride}: give at least 1")
    return [int(base_seed) + int(stride) * k for k in range(int(histories))]


def iter_history_dirs(root: str | Path, histories: int) -> Iterable[Path]:
    """The run folder of each history under ``root``: ``root/h00``, ``root/h01``, ..."""
    return (Path(root) / f"h{k:02d}" for k in range(int(histories)))
