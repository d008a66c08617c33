"""Accuracy vs cost of the integrators at N = 25 (issue 6 item 3).

Strain units per wall-clock second and the mean viscosity eta over the same short
interval, for

* hard spheres (``scenes/hard-sphere-n25.toml``: gdot* = inf, overlap repulsion
  tau1 = 1e6, Ewald + exact lubrication, random start): ``adaptive`` (its scene
  settings) and ``rosenbrock`` (atol 1e-4, gap_fraction 0.5, dt_max 0.02) over 0.5
  strain units, and the same two with ``ab4`` at the paper's dt = 7.8125e-6
  (section 3; ~100x slower) over 0.04 ("short-");
* the ordered lattice at 10 1/s and 0.1 1/s (``scenes/ordered-n25.toml``):
  ``ab4`` at the paper's dt = 1e-3, ``adaptive`` (atol 1e-6) and ``rosenbrock``.

Each run starts after 0.1 strain units of warm-up (JIT loading, the random start's
first transient). ``extra_info``: strain_per_s, eta_mean, steps, evals. Compare
eta_mean between schemes on the same scene and interval (the accuracy), and
strain_per_s (the cost). Run with ``make bench`` (OPENBLAS_NUM_THREADS=1).
"""
import math
import time
from pathlib import Path

import pytest

from sdrepro.engine import Simulation
from sdrepro.scene import Integrator, load_scene

SCENES = Path(__file__).resolve().parents[1] / "scenes"


def _scene(name, interval, rate=None):
    # sampling every 0.05 (0.01 on short intervals): multiples of both paper steps
    ov = {"duration": 0.1 + interval, "equilibration": 0.0,
          "sample_every": 0.05 if interval >= 0.5 else 0.01}
    if rate is not None:
        ov["flow.shear_rate"] = rate
    return load_scene(SCENES / f"{name}.toml", ov)


def _measure(benchmark, sc, integrator, interval):
    sim = Simulation(sc, integrator=integrator)
    sim.run(0.1)
    s0 = sim.state
    etas = []

    def go():
        sim.run(0.1 + interval, progress_cb=lambda info: etas.append(info.eta))

    t = time.perf_counter()
    benchmark.pedantic(go, rounds=1, iterations=1)
    wall = time.perf_counter() - t
    st = sim.state
    eta = [e for e in etas[1:] if math.isfinite(e)]
    benchmark.extra_info.update(
        strain_per_s=interval / wall, eta_mean=sum(eta) / len(eta), steps=st.step - s0.step,
        evals=st.n_evals - s0.n_evals, rejected=st.n_rejected - s0.n_rejected)


ROS_HS = Integrator(name="adaptive", dt=1e-4, dt_min=1e-9, dt_max=0.02, gap_fraction=0.5, atol=1e-4)
HS = {  # scheme -> (integrator settings or None for the scene's, interval)
    "adaptive": (None, 0.5),
    "rosenbrock": (ROS_HS, 0.5),
    "short-adaptive": (None, 0.04),
    "short-rosenbrock": (ROS_HS, 0.04),
    "short-ab4-paper-dt": (Integrator(name="ab4", dt=7.8125e-6), 0.04),
}


@pytest.mark.parametrize("scheme", sorted(HS))
def test_hard_spheres_n25(benchmark, scheme):
    integ, interval = HS[scheme]
    sc = _scene("hard-sphere-n25", interval)
    if integ is not None:
        sc = sc.replace(integrator=integ)
    _measure(benchmark, sc, "ab4" if "ab4" in scheme else scheme.replace("short-", ""), interval)


ORD = {
    "ab4-paper-dt": Integrator(name="ab4", dt=1e-3),
    "adaptive": Integrator(name="adaptive", dt=1e-3, dt_min=1e-9, dt_max=0.01, atol=1e-6),
    "rosenbrock": Integrator(name="adaptive", dt=1e-3, dt_min=1e-9, dt_max=0.05, gap_fraction=0.5,
                             atol=1e-4),
}


@pytest.mark.parametrize("rate", [10.0, 0.1])
@pytest.mark.parametrize("scheme", sorted(ORD))
def test_ordered_n25(benchmark, scheme, rate):
    sc = _scene("ordered-n25", 1.0, rate).replace(integrator=ORD[scheme])
    _measure(benchmark, sc, "ab4" if scheme.startswith("ab4") else scheme, 1.0)
