"""The system-size protocol of paper section 3.4 (figure 14, claims Z1-Z4).

Paper section 3.4: the N = 25 simulations "have been repeated with N = 36, 81
and 100 ... all numerical parameters were identical"; "for N = 81 and 100
computational costs precluded performing simulations at supercritical shear
rates"; and the history test: "For N = 36 and 100, the suspension disordered at
10 s^-1 when simulations were initiated with configurations obtained from
1 s^-1 simulations. However, when initiated with configurations obtained from
5 s^-1 simulations, the suspension remained ordered".

Runs (all through :mod:`sdrepro.runs` by :func:`sdrepro.protocols.sequential.run_sequential`):

* N = 25: figure 3's sequence (its folder, no hard spheres);
* N = 36: the sequential protocol on every rate from a random start;
* N = 81: up to 10 s^-1; N = 100: up to 15 s^-1 (the highest rates at which
  the paper kept sliding layers);
* overlap repulsion from ``[system_size.repulsion_from]`` (12 s^-1) for every N
  (the rules table gives the reason: the caption has N = 36 only from 20 s^-1);
* the history test (``[system_size.z4_start_rates]``): N = 36 and 100 at 10 s^-1
  from the 1 s^-1 final state (``n<N>_from1_gdot_10``); the start from 5 s^-1 is
  the sequence's own 10 s^-1 run (its predecessor is 5 s^-1).

Quick fidelity: N = 36 on 0.1, 1, 5, 10, 15, 20 s^-1 from a random start; N = 81
on 5, 10 and N = 100 on 1, 5, 10 s^-1 from a lattice start. A perfect square
lattice slides affinely (an exact steady state: the same eta at every rate, never
disorders), so the quick N = 81 / 100 runs check Z1's plumbing and the ordered
eta only, and their history runs cannot show the paper's history effect.

``stored_only``: run nothing; each N's sequence up to its first rate without a
complete stored run (a report while long runs go on elsewhere).

Units: shear rates in 1/s, strains dimensionless.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from sdrepro import runs as rs
from sdrepro.ensemble import history_seeds
from sdrepro.protocols import histories
from sdrepro.protocols.sequential import (SequentialResult, SequentialSpec, analyse_run,
                                          figure3_spec, run_sequential)
from sdrepro.validation import load_rules

__all__ = ["SIZES", "SEEDS", "SystemSizeSpec", "SystemSizeResult", "plan", "stored_prefix",
           "run_system_size", "parse_sizes"]

#: The paper's system sizes (section 3.4).
SIZES: tuple[int, ...] = (25, 36, 81, 100)
#: Seeds of the random starts at the first rate, per N.
SEEDS = {36: 3601, 81: 8101, 100: 10001}
#: The rate of the history test [1/s] (section 3.4).
HISTORY_RATE = 10.0


def plan(fidelity) -> dict[int, tuple[tuple[float, ...], str]]:
    """{N: (rates, first_init)} for N = 36, 81, 100 at a fidelity level."""
    if rs.get_fidelity(fidelity).quick:
        return {36: ((0.1, 1.0, 5.0, 10.0, 15.0, 20.0), "random"), 81: ((5.0, 10.0), "lattice"),
                100: ((1.0, 5.0, 10.0), "lattice")}
    full = rs.PAPER_RATES
    return {36: (full, "random"), 81: (tuple(g for g in full if g <= 10.0), "random"),
            100: (tuple(g for g in full if g <= 15.0), "random")}


def parse_sizes(text: str) -> tuple[int, ...]:
    """``--sizes`` text ("25,36") -> sizes, each one of :data:`SIZES`."""
    try:
        sizes = tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ValueError(f"--sizes: expected integers, got {text!r}") from None
    if not sizes or not set(sizes) <= set(SIZES):
        raise ValueError(f"--sizes: choose from {SIZES}, got {text!r}")
    return sizes


def stored_prefix(folder, rates, prefix: str) -> tuple[float, ...]:
    """The leading ``rates`` whose runs (``folder/runs/<prefix>_<rate>``) are complete."""
    done = []
    for g in rates:
        if not rs.is_complete(Path(folder) / "runs" / rs.rate_label(g, prefix)):
            break
        done.append(g)
    return tuple(done)


@dataclass(frozen=True)
class SystemSizeSpec:
    """What :func:`run_system_size` runs.

    Attributes:
        fidelity: a :data:`sdrepro.runs.FIDELITY` key.
        sizes: the N to include (subset of :data:`SIZES`).
        max_rate: stop each N's sequence at this rate [1/s] (a partial study; None: all).
        stored_only: run nothing (module docstring).
        history: the history (:mod:`sdrepro.protocols.histories`): 0 is the study as it
            stands; k >= 1 starts N = 36, 81, 100 from seed SEEDS[N] + 2k and takes N = 25
            from figure 3's history k (:func:`~sdrepro.protocols.histories.sequential_history_spec`).
    """

    fidelity: str
    sizes: tuple[int, ...] = SIZES
    max_rate: float | None = None
    stored_only: bool = False
    history: int = 0

    def __post_init__(self):
        rs.get_fidelity(self.fidelity)
        if isinstance(self.history, bool) or not isinstance(self.history, int) or self.history < 0:
            raise ValueError(f"history: need an integer >= 0, got {self.history!r}")
        sizes = tuple(int(n) for n in self.sizes)
        if not sizes or not set(sizes) <= set(SIZES):
            raise ValueError(f"sizes: choose from {SIZES}, got {self.sizes!r}")
        object.__setattr__(self, "sizes", sizes)
        if self.max_rate is not None and not self.max_rate > 0:
            raise ValueError(f"max_rate: need a positive rate [1/s] or None, got {self.max_rate!r}")


@dataclass
class SystemSizeResult:
    """The runs of the system-size study.

    Attributes:
        spec: what was run.
        sequences: N -> its :class:`~sdrepro.protocols.sequential.SequentialResult`.
        history: ``(N, start_rate)`` -> the 10 s^-1 run started from that rate's state.
    """

    spec: SystemSizeSpec
    sequences: dict[int, SequentialResult]
    history: dict[tuple, rs.RunResult]
    _hist_rows: dict = field(default_factory=dict, repr=False)

    @property
    def rows(self) -> dict[int, dict[float, dict]]:
        """N -> rate -> :func:`~sdrepro.protocols.sequential.analyse_run`."""
        return {n: s.rows for n, s in self.sequences.items()}

    @property
    def history_rows(self) -> dict[tuple, dict]:
        for k, r in self.history.items():
            if k not in self._hist_rows:
                self._hist_rows[k] = analyse_run(r, n=k[0])
        return dict(self._hist_rows)

    @property
    def wall_s_total(self) -> float:
        return float(sum(s.wall_s_total for s in self.sequences.values())
                     + sum(r.wall_s for r in self.history.values()))


def _size_task(item: tuple) -> dict:
    """One N of :func:`run_system_size` as a cluster task (module level: dask pickles it by
    reference): ``(spec, n, folder, n25_folder)`` runs N's sequence (and its Z4 run) alone.
    The sizes' runs live in folders of their own (``n<N>_...``; N = 25 in figure 3's), so
    the tasks share nothing."""
    spec, n, folder, n25_folder = item
    res = run_system_size(dataclasses.replace(spec, sizes=(n,)), folder, n25_folder,
                          progress=False, log=lambda _s: None)
    return {"n": n, "wall_s": res.wall_s_total}


def run_system_size(spec: SystemSizeSpec, folder, n25_folder, *, progress: bool = True,
                    log: Callable[[str], None] = print, cluster=None) -> SystemSizeResult:
    """Run (or reuse) the system-size study: N = 36, 81, 100 under ``folder/runs``,
    N = 25 from figure 3's ``n25_folder`` (module docstring).

    ``cluster`` (a :class:`sdrepro.ensemble.ClusterSpec`, issue 14 item 3): each N's
    sequence, independent of the others, runs there first as a task; the serial pass
    after it reuses every run (same scenes, same folders). Within an N the rates stay
    sequential: each starts from the previous rate's final state (section 3.1).

    Raises:
        sdrepro.runs.RunFailed: a run stopped; calling again resumes it.
    """
    folder = Path(folder)
    if len(spec.sizes) > 1 and not spec.stored_only:
        histories.run_independent(_size_task, [(spec, n, folder, Path(n25_folder)) for n in spec.sizes],
                                  cluster, f"{len(spec.sizes)} sizes")
    rules = load_rules()["system_size"]
    repulsion_from = float(rules["repulsion_from"].value)
    lo, hi = (float(x) for x in rules["z4_start_rates"].value)
    sequences: dict[int, SequentialResult] = {}
    history: dict[tuple, rs.RunResult] = {}
    if 25 in spec.sizes:
        # figure 3's sequence (its disorder rule, gdot > 10, is repulsion from 12 on its rates)
        seq = histories.sequential_history_spec(figure3_spec(spec.fidelity, hard_spheres=False),
                                                spec.history)
        rates = stored_prefix(n25_folder, seq.rates, "gdot") if spec.stored_only else seq.rates
        if rates:
            sequences[25] = run_sequential(dataclasses.replace(seq, rates=rates), n25_folder,
                                           progress=progress, log=log)
    for n, (rates, first) in plan(spec.fidelity).items():
        if n not in spec.sizes:
            continue
        if spec.max_rate is not None:
            rates = tuple(g for g in rates if g <= spec.max_rate)
        prefix = f"n{n}_gdot"
        if spec.stored_only:
            rates = stored_prefix(folder, rates, prefix)
        if not rates:
            continue
        seq = SequentialSpec(spec.fidelity, rates, n=n, hard_spheres=False,
                             disordered_from=repulsion_from,
                             seed=history_seeds(SEEDS[n], spec.history + 1, histories.SEED_STRIDE)[-1],
                             first_init=first,
                             label_prefix=prefix)
        sequences[n] = res = run_sequential(seq, folder, progress=progress, log=log)
        if n in (36, 100) and lo in res.runs and HISTORY_RATE in rates:
            label = f"n{n}_from{lo:g}_gdot_{HISTORY_RATE:g}"
            if spec.stored_only and not rs.is_complete(folder / "runs" / label):
                continue
            d = rs.paper_scene(HISTORY_RATE, spec.fidelity, n=n, init="run",
                               path=f"../{res.runs[lo].run_dir.name}",
                               disordered=seq.is_disordered(HISTORY_RATE), name=f"figure14-{label}")
            history[(n, lo)] = rs.ensure_run(d, folder / "runs" / label, progress=progress)
            if hi in res.runs:
                history[(n, hi)] = res.runs[HISTORY_RATE]
    return SystemSizeResult(spec, sequences, history)
