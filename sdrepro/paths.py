"""Where the suite reads and writes its generated results.

One rule for every reproduction script, protocol and test, so that a script run
from any working directory reads and writes the same files:

1. an explicit folder (a script's ``--results DIR``) wins;
2. else ``$SDREPRO_RESULTS``;
3. else ``results/`` of the source checkout this package lives in (the folder
   holding ``pyproject.toml`` beside the ``sdrepro`` package);
4. else (an installed, non-editable package) ``./results`` of the working directory.

Output folders of a figure follow the fidelity level: ``<root>/<figure>`` for the
``standard`` level (what ``make <figure>`` makes), ``<root>/<figure>-<fidelity>``
otherwise, so that a quick look never replaces the standard verdicts or runs.
"""
from __future__ import annotations

import os
from pathlib import Path

#: Environment variable that moves the results root.
RESULTS_ENV = "SDREPRO_RESULTS"


def checkout_root() -> Path | None:
    """The source checkout holding this package, or None for an installed package."""
    root = Path(__file__).resolve().parents[1]
    return root if (root / "pyproject.toml").is_file() and (root / "sdrepro").is_dir() else None


def results_root(override: str | os.PathLike | None = None) -> Path:
    """The results folder by the rule of this module's docstring (absolute)."""
    if override is not None and str(override) != "":
        return Path(override).expanduser().resolve()
    env = os.environ.get(RESULTS_ENV)
    if env:
        return Path(env).expanduser().resolve()
    root = checkout_root()
    return (root / "results") if root is not None else (Path.cwd() / "results").resolve()


def figure_dir(figure: str, fidelity: str = "standard", results: str | os.PathLike | None = None) -> Path:
    """Output folder of ``figure`` at ``fidelity`` under :func:`results_root`."""
    name = figure if fidelity == "standard" else f"{figure}-{fidelity}"
    return results_root(results) / name
