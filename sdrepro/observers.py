"""Observers: what a run records at its sampling strains, and block averages.

A scene declares its observers by name (``Scene.observers``); only those are
built (:func:`build_observers`) and only those run. The engine calls
:meth:`Observer.sample` once per sampling strain (``k * scene.sample_every``,
k = 0, 1, ...), with the engine state and the kinematics it computed there:

* ``state.positions`` (N, 2) [a], ``state.strain`` [-], ``state.step`` (int);
  ``state.dt`` (the last step [strain]) if the engine keeps it;
* ``kin.U`` (N, 2) translational velocities [gdot a], ``kin.omega`` (N,)
  angular velocities [gdot], as ``sdrepro.engine.Kinematics`` defines them
  (absolute: U includes the imposed (y, 0) at the particle's own y);
* for "viscosity": the hydrodynamic and interparticle parts of eq. (7),
  read from ``kin`` (see :func:`_eta_parts` for the accepted names).

Everything needed later (g(y), doublets, Delta y_D, Fourier spectra) follows
from the stored positions and velocities, so no rerun is needed.

Each observer keeps plain float64 buffers; :meth:`Observer.state_dict` and
:meth:`Observer.load_state_dict` move them in and out of checkpoints without
any loss (bitwise).

The statistical error of a time average is estimated by the sub-average
(block-average) method of Allen & Tildesley (1987, section 6.4), as the paper
does (section 2, last paragraph): :func:`block_average`, defined in
:mod:`sdrepro.analysis.timeseries` (the statistics belong to the analysis layer) and
re-exported here.
"""
from __future__ import annotations

import math
from typing import Iterable

import numpy as np

from sdrepro.analysis.microstructure import NEAR_CONTACT_GAP
from sdrepro.analysis.timeseries import BlockAverage, block_average, block_average_detail

__all__ = [
    "NEAR_CONTACT_GAP",
    "Observer",
    "StrainObserver",
    "PositionsObserver",
    "VelocitiesObserver",
    "ViscosityObserver",
    "GapsObserver",
    "StepsObserver",
    "OBSERVERS",
    "build_observers",
    "surface_gaps",
    "BlockAverage",
    "block_average",
    "block_average_detail",
]

# NEAR_CONTACT_GAP: the gap [a] below which a pair counts as near contact (issue 5 item 5;
# claim G4), defined in sdrepro.analysis.microstructure.


class Observer:
    """Base class: a named recorder with float64 buffers.

    Subclasses set ``name``, ``columns`` (scalar series written to
    ``timeseries.csv``) and/or ``arrays`` (per-particle series written to the
    trajectory ``.npz``), and implement :meth:`_measure`.
    """

    name: str = ""
    #: scalar series: name -> unit/description
    columns: dict[str, str] = {}
    #: per-sample arrays: name -> (shape suffix as a function of N, description)
    arrays: dict[str, str] = {}

    def __init__(self):
        self._buffers: dict[str, list] = {k: [] for k in (*self.columns, *self.arrays)}

    def sample(self, scene, state, kin) -> None:
        """Record one sample at ``state.strain`` (see the module docstring)."""
        values = self._measure(scene, state, kin)
        for key, buf in self._buffers.items():
            value = values[key]
            buf.append(np.array(value, dtype=np.float64,
                                copy=True) if key in self.arrays else float(value))

    def _measure(self, scene, state, kin) -> dict:  # pragma: no cover - abstract
        raise NotImplementedError

    def __len__(self) -> int:
        first = next(iter(self._buffers.values()), [])
        return len(first)

    def latest(self, column: str) -> float | None:
        """The last sample of the scalar ``column`` (None before the first sample)."""
        buf = self._buffers[column]
        return buf[-1] if buf else None

    def series(self) -> dict[str, np.ndarray]:
        """Scalar columns as float64 arrays, one entry per sample."""
        return {k: np.asarray(self._buffers[k], dtype=np.float64) for k in self.columns}

    def stacked(self) -> dict[str, np.ndarray]:
        """Per-particle arrays stacked along a leading sample axis."""
        out = {}
        for k in self.arrays:
            buf = self._buffers[k]
            out[k] = np.stack(buf) if buf else np.zeros((0,), dtype=np.float64)
        return out

    def state_dict(self) -> dict[str, np.ndarray]:
        """The buffers as arrays (for checkpoints); inverse of :meth:`load_state_dict`."""
        return {**self.series(), **self.stacked()}

    def load_state_dict(self, d: dict) -> None:
        """Restore buffers saved by :meth:`state_dict`."""
        for k in self._buffers:
            arr = np.asarray(d[k], dtype=np.float64)
            self._buffers[k] = ([float(v) for v in arr] if k in self.columns
                                else [np.array(a, copy=True) for a in arr])

    def truncate(self, n: int) -> None:
        """Keep only the first ``n`` samples."""
        for k in self._buffers:
            del self._buffers[k][n:]


class StrainObserver(Observer):
    """The sampling strain [-] (and so time, in units of 1/gdot); always present."""

    name = "strain"
    columns = {"strain": "strain of the sample [-]"}

    def _measure(self, scene, state, kin):
        return {"strain": float(state.strain)}


class PositionsObserver(Observer):
    """Particle centres (N, 2) [a] in the primary cell, and the strain [-]."""

    name = "positions"
    columns = {}
    arrays = {"positions": "(T, N, 2) particle centres [a], wrapped into the primary cell"}

    def _measure(self, scene, state, kin):
        return {"positions": np.asarray(state.positions, dtype=np.float64)}


class VelocitiesObserver(Observer):
    """Translational (N, 2) [gdot a] and angular (N,) [gdot] velocities."""

    name = "velocities"
    columns = {}
    arrays = {"velocities": "(T, N, 2) translational velocities [gdot a] (engine's Kinematics.U)",
              "omega": "(T, N) angular velocities about z [gdot]"}

    def _measure(self, scene, state, kin):
        return {"velocities": np.asarray(kin.U, dtype=np.float64),
                "omega": np.asarray(kin.omega, dtype=np.float64)}


def _eta_parts(kin) -> tuple[float, float]:
    """Hydrodynamic and interparticle parts of eq. (7) (each without the 1)."""
    for hydro, inter in (("eta_hydro", "eta_interparticle"), ("eta_h", "eta_p")):
        if hasattr(kin, hydro) and hasattr(kin, inter):
            return float(getattr(kin, hydro)), float(getattr(kin, inter))
    rheo = getattr(kin, "rheology", None) or getattr(kin, "viscosity", None)
    if rheo is not None and rheo is not kin:
        return _eta_parts(rheo)
    raise AttributeError("the viscosity observer needs kin.eta_hydro and kin.eta_interparticle "
                         "(the two non-solvent parts of eq. 7); the engine gave neither")


class ViscosityObserver(Observer):
    """Instantaneous relative viscosity of eq. (7) and its two parts.

    ``eta = 1 + eta_hydro + eta_interparticle`` with ``eta_hydro = 3 phi_a <S_xy>``
    and ``eta_interparticle = 3 phi_a (1/N) sum_{a<b} F_x^{ab} (y_b - y_a)``
    (paper eq. 7; docs/theory.md section 5); relative to the solvent viscosity.
    """

    name = "viscosity"
    columns = {"eta": "relative viscosity, eq. (7) [-]",
               "eta_hydro": "stresslet part 3 phi_a <S_xy> [-]",
               "eta_interparticle": "interparticle-force part of eq. (7) [-]"}

    def _measure(self, scene, state, kin):
        hydro, inter = _eta_parts(kin)
        total = getattr(kin, "eta", None)
        total = float(total) if total is not None else 1.0 + hydro + inter
        return {"eta": total, "eta_hydro": hydro, "eta_interparticle": inter}


def surface_gaps(positions, box, strain: float) -> np.ndarray:
    """Surface gaps r - 2 [a] of all N(N-1)/2 minimum-image pairs (i < j order)."""
    x = np.asarray(positions, dtype=np.float64)
    n = len(x)
    if n < 2:
        return np.zeros(0)
    i, j = np.triu_indices(n, 1)
    dr = box.minimum_image(x[j] - x[i], strain)
    return np.hypot(dr[:, 0], dr[:, 1]) - 2.0


class GapsObserver(Observer):
    """Minimum surface gap [a], near-contact (gap < 0.01) and overlap (gap < 0) counts."""

    name = "gaps"
    columns = {"min_gap": "smallest surface gap r - 2 over all pairs [a]",
               "n_near_contact": f"pairs with gap < {NEAR_CONTACT_GAP} [-]",
               "n_overlap": "pairs with gap < 0 [-]"}

    def __init__(self):
        super().__init__()
        self._box = None

    def _measure(self, scene, state, kin):
        if self._box is None:
            self._box = scene.box
        gaps = surface_gaps(state.positions, self._box, state.strain)
        return {"min_gap": float(gaps.min()) if gaps.size else math.inf,
                "n_near_contact": int(np.count_nonzero(gaps < NEAR_CONTACT_GAP)),
                "n_overlap": int(np.count_nonzero(gaps < 0.0))}


class StepsObserver(Observer):
    """Step-size history: step count, last step and mean step since the previous sample."""

    name = "steps"
    columns = {"step": "integrator steps taken so far [-]",
               "dt_last": "size of the last step [strain] (nan if the engine does not say)",
               "dt_mean": "mean step since the previous sample [strain] (nan for the first)"}

    def _measure(self, scene, state, kin):
        step = int(state.step)
        dt_last = getattr(state, "dt", None)
        dt_last = math.nan if dt_last is None else float(dt_last)
        if len(self):
            dsteps = step - self._buffers["step"][-1]
            dstrain = float(state.strain) - self._last_strain
            dt_mean = dstrain / dsteps if dsteps > 0 else math.nan
        else:
            dt_mean = math.nan
        self._last_strain = float(state.strain)
        return {"step": step, "dt_last": dt_last, "dt_mean": dt_mean}

    def load_state_dict(self, d):
        super().load_state_dict(d)
        if "_last_strain" in d:
            self._last_strain = float(np.asarray(d["_last_strain"]))

    def state_dict(self):
        out = super().state_dict()
        if len(self):
            out["_last_strain"] = np.float64(self._last_strain)
        return out


#: name -> observer class; the names a scene may declare.
OBSERVERS: dict[str, type[Observer]] = {
    cls.name: cls for cls in (PositionsObserver, VelocitiesObserver, ViscosityObserver,
                              GapsObserver, StepsObserver)
}


def build_observers(names: Iterable[str]) -> list[Observer]:
    """Fresh observers for the declared names, in the declared order.

    A :class:`StrainObserver` (the sampling strain, bookkeeping only) always
    comes first, so every output has its time axis.

    Raises:
        ValueError: an unknown name (naming the known ones).
    """
    out: list[Observer] = [StrainObserver()]
    for name in names:
        if name not in OBSERVERS:
            raise ValueError(f"observers: unknown observer {name!r}; "
                             f"choose from {', '.join(OBSERVERS)}")
        out.append(OBSERVERS[name]())
    return out
