"""sdrepro: a validated Stokesian Dynamics reproduction suite.

Reproduces Dratler, Schowalter & Hoffman (1997), "Dynamic simulation of shear
thickening in concentrated colloidal suspensions", J. Fluid Mech. 353, 1-30:
a sheared monolayer of charge-stabilized spheres simulated with Stokesian
Dynamics, and the paper's linear stability analysis of a string of particles.

Units (paper section 2, used everywhere unless a docstring says otherwise):
lengths by the sphere radius a, time by 1/gdot (so time = strain), velocities
by gdot*a, forces by 6 pi eta_s a^2 gdot, torques and stresslets by
6 pi eta_s a^3 gdot, viscosity by the solvent viscosity eta_s.

Python API (README section "Python API"); each name is imported on first use,
so ``import sdrepro`` itself loads neither NumPy nor the engine:

* :func:`load_scene` (path, overrides) and :class:`Scene` — a validated scene
  (:mod:`sdrepro.scene`);
* :func:`run` — reuse, resume or start the run of a scene in a folder and
  return its :class:`RunResult` (``summary``, ``timeseries``, ``trajectory``,
  ``eta``); the same function as :func:`ensure_run` (:mod:`sdrepro.runs`);
* :func:`load_run` — the complete run in a folder, without computing;
* :func:`judge` — a measured value as a verdict on a claim of
  ``reference_data/claims.toml`` (:mod:`sdrepro.validation`).
"""
from __future__ import annotations

import importlib as _importlib


def _version() -> str:
    """The installed distribution's version (pyproject.toml is the one source)."""
    from importlib import metadata

    try:
        return metadata.version("sdrepro")
    except metadata.PackageNotFoundError:  # run from a source tree that is not installed
        return "0+unknown"


__version__ = _version()

#: public name -> (module, attribute), imported on first access (PEP 562)
_LAZY: dict[str, tuple[str, str]] = {
    "Scene": ("sdrepro.scene", "Scene"),
    "SceneError": ("sdrepro.scene", "SceneError"),
    "load_scene": ("sdrepro.scene", "load_scene"),
    "run": ("sdrepro.runs", "ensure_run"),
    "ensure_run": ("sdrepro.runs", "ensure_run"),
    "load_run": ("sdrepro.runs", "load_run"),
    "RunResult": ("sdrepro.runs", "RunResult"),
    "RunFailed": ("sdrepro.runs", "RunFailed"),
    "judge": ("sdrepro.validation", "judge"),
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str):
    try:
        module, attr = _LAZY[name]
    except KeyError:
        raise AttributeError(f"module 'sdrepro' has no attribute {name!r}") from None
    value = getattr(_importlib.import_module(module), attr)
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
