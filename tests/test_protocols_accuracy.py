"""``sdrepro.protocols.accuracy``: the perturbed-lattice start and the accuracy-vs-cost sweep.

The lattice is checked against its definition (sqrt(N) x sqrt(N) sites at the centres
of the cell's squares, displaced by at most ``PERTURBATION`` a, seeded); the sweep by
convergence of eta-bar as the integrator's tolerance tightens (an invariance of the
physics, not a stored number).
"""
from __future__ import annotations

import math
import os

import numpy as np
import pytest

from sdrepro.protocols import accuracy

JIT_OFF = os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0")
needs_jit = pytest.mark.skipif(JIT_OFF, reason="real-engine runs take minutes without numba's "
                               "JIT; run them with the JIT on")


def test_perturbed_lattice_is_a_seeded_displaced_square_lattice(tmp_path):
    path = accuracy.perturbed_lattice(tmp_path / "a")
    assert path.is_absolute() and path.name == "perturbed_lattice_n25.npz"
    with np.load(path) as z:
        x = z["positions"]
    h = math.sqrt(25 * math.pi / 0.74)  # N pi a^2 / h^2 = phi_a (section 2)
    sites = (np.arange(5) + 0.5) * h / 5
    grid = np.column_stack([np.tile(sites, 5), np.repeat(sites, 5)])
    d = x - grid
    assert x.shape == (25, 2) and np.abs(d).max() <= accuracy.PERTURBATION
    assert np.abs(d).max() > 0.5 * accuracy.PERTURBATION  # displaced, not the bare lattice
    again = accuracy.perturbed_lattice(tmp_path / "b")
    with np.load(again) as z:
        assert z["positions"].tobytes() == x.tobytes()  # seeded


@needs_jit
@pytest.mark.reproduction
def test_accuracy_sweep_error_falls_with_the_tolerance(tmp_path):
    """The accuracy-vs-cost sweep (``figure3.py --accuracy-sweep``) on a short ordered case
    (perturbed lattice, 10 s^-1, 1 strain): the adaptive integrator's eta-bar converges as
    atol is tightened. Judged against the atol = 1e-9 run (the paper-fidelity AB4 run the
    sweep reports against has an error of its own, ~1e-6 here): 1e-4 -> 1e-7 must cut the
    error at least 30-fold, and the tighter runs take more steps."""
    cases = {10.0: dict(init="perturbed", duration=1.0, t_e=0.0, sample_every=0.05)}
    settings = {"ordered": [(1e-4, 1e-2), (1e-7, 1e-2), (1e-9, 1e-2)], "disordered": []}
    rows = accuracy.accuracy_sweep(tmp_path, cases=cases, settings=settings, progress=False,
                               log=lambda *a: None)
    loose, tight, ref = rows["10"]["points"]
    err = [abs(p["eta_mean"] - ref["eta_mean"]) for p in (loose, tight)]
    assert err[1] < err[0] / 30.0, (err, rows)
    assert loose["steps"] < tight["steps"] < ref["steps"]
    assert loose["rel_err"] > 0 and (tmp_path / "accuracy_sweep.json").is_file()
    assert (tmp_path / "accuracy_sweep.png").is_file()


