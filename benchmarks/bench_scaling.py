"""Cost of full SD against N (issue 17 item 4): the step, the far-field refresh and peak memory.

For N = 25, 100, 400, 900, 1600 at phi_a = 0.74 (paper section 3), an ordered square
lattice and a disordered state (``engine.random_positions``, seed 1), at 20 1/s
(supercritical, electrostatics on), Ewald far field with exact lubrication (cutoff
4 a), AB4 at dt = 1e-3 — the paper's scene. Each point runs in a fresh interpreter
(``measure`` below), so its peak resident memory is its own:

* ``far_field_s``: one (M_inf)^-1 refresh as the engine makes it (``engine.r_inf_for``:
  Ewald sums of the 6N x 6N mobility and its inverse), every T_inv = 0.1 strain;
* ``step_s``: the best of a few AB4 steps past the RK4 start-up (far field cached);
  ``step_mean_s`` their mean;
* ``floor3N_s``: LAPACK dpotrf of a 3N x 3N SPD block of the size the step factorises
  (the cached far field's kinematic block; dense Cholesky costs the same for any SPD values);
* ``pcg_step_s`` (``pcg_step_mean_s``): the best (mean) of as many steps continued with the
  opt-in PCG solve (``Simulation(solver="pcg")``), after one step that makes its factor;
  ``pcg_refreshes``, ``pcg_solves``, ``pcg_iterations``: its counters over those steps;
* ``peak_rss_mb``: the peak resident memory of the process (far field, cache, steps).

The pytest-benchmark time of each point is the whole measurement (one round), the
numbers above are in its ``extra_info``. ``tools/scaling_report.py`` fits the
log–log exponents from the saved benchmark JSON and draws
``results/scaling/scaling.png`` (``make scaling`` does both, to N = 1600).

Cost control: N = 900 and 1600 take 20 s and 67 s on 2 cores (the far field is O(N^3):
a 9600 x 9600 inverse at N = 1600, 3.8 GB peak), so a default ``make bench`` stops at
N = 400 (``SDREPRO_SCALING_MAX_N``, default 400; ``make scaling`` sets 1600). One BLAS
thread unless OPENBLAS_NUM_THREADS says otherwise.
"""
import json
import math
import os
import subprocess
import sys
import time

import pytest

#: the sizes of issue 17 item 4 (square numbers: the lattice)
SIZES = (25, 100, 400, 900, 1600)
#: the largest N a plain ``make bench`` measures (env ``SDREPRO_SCALING_MAX_N``)
MAX_N_ENV = "SDREPRO_SCALING_MAX_N"
DEFAULT_MAX_N = 400
STATES = ("ordered", "disordered")


def max_n() -> int:
    raw = os.environ.get(MAX_N_ENV, str(DEFAULT_MAX_N))
    try:
        return int(raw)
    except ValueError:
        raise ValueError(f"{MAX_N_ENV}={raw!r}: give an integer N (e.g. 1600)") from None


def scaling_scene(n: int, state: str):
    """The scene of one point: phi_a = 0.74, 20 1/s, Ewald + exact lubrication, AB4 at 1e-3."""
    from sdrepro.scene import Electrostatic, FarField, Flow, Integrator, Lubrication, Particles, Scene

    if state not in STATES:
        raise ValueError(f"state: {state!r}; choose one of {STATES}")
    init = dict(init="lattice") if state == "ordered" else dict(init="random", seed=1)
    return Scene(
        name=f"scaling-{state}-{n}",
        particles=Particles(n=n, phi_a=0.74, **init),
        flow=Flow(shear_rate=20.0),
        far_field=FarField(t_inv=1e6),  # built once, timed apart; the steps reuse it
        lubrication=Lubrication(form="exact", cutoff=4.0),
        electrostatic=Electrostatic(),
        integrator=Integrator(name="ab4", dt=1e-3),
        duration=1.0, sample_every=1.0,
    )


def measure(n: int, state: str, steps: int) -> dict:
    """One point, in this process (call it in a fresh interpreter for ``peak_rss_mb``)."""
    import numpy as np
    from scipy.linalg.lapack import dpotrf

    from sdrepro.engine import PCGSolver, Simulation, r_inf_for

    t = time.perf_counter()
    sim = Simulation(scaling_scene(n, state))
    init_s = time.perf_counter() - t
    t = time.perf_counter()
    r_inf_for(sim.scene, sim.state, sim.cache)
    far_s = time.perf_counter() - t
    for _ in range(4):  # the RK4 start-up (4 evaluations each) and a first AB4 step (numba's cache load)
        sim.step()
    times = []
    for _ in range(steps):
        t = time.perf_counter()
        sim.step()
        times.append(time.perf_counter() - t)
    # the same run on with the opt-in PCG solve (engine.PCGSolver, defaults): its first
    # evaluation factorises, the later ones iterate on that factor until it is refreshed
    sim.cache.pcg = PCGSolver()
    sim._fast_ab4 = False
    sim.step()
    pcg_times = []
    for _ in range(steps):
        t = time.perf_counter()
        sim.step()
        pcg_times.append(time.perf_counter() - t)
    pcg = sim.cache.pcg
    rvv = np.asfortranarray(sim.cache.kin_inf[1])
    floor = math.inf
    for _ in range(3 if n >= 900 else 10):
        t = time.perf_counter()
        dpotrf(rvv, lower=1, clean=0)
        floor = min(floor, time.perf_counter() - t)
    return dict(n=n, state=state, init_s=init_s, far_field_s=far_s, step_s=min(times),
                step_mean_s=sum(times) / len(times), steps=steps, floor3N_s=floor,
                step_to_floor3N=min(times) / floor, n_far_builds=sim.cache.n_far_builds,
                pcg_step_s=min(pcg_times), pcg_step_mean_s=sum(pcg_times) / len(pcg_times),
                pcg_refreshes=pcg.n_factor, pcg_solves=pcg.n_pcg, pcg_iterations=pcg.iterations,
                peak_rss_mb=_memory().peak_rss_mb())


def _memory():
    """``benchmarks/memory.py`` (by path: this module also runs in a bare interpreter)."""
    import importlib.util

    path = os.path.join(os.path.dirname(os.path.abspath(__file__)), "memory.py")
    spec = importlib.util.spec_from_file_location("bench_memory", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod



_SCRIPT = r"""
import importlib.util, json
spec = importlib.util.spec_from_file_location("bench_scaling", {path!r})
mod = importlib.util.module_from_spec(spec)
spec.loader.exec_module(mod)
print(json.dumps(mod.measure({n}, {state!r}, {steps})))
"""


def measure_fresh(n: int, state: str, steps: int) -> dict:
    script = _SCRIPT.format(path=os.path.abspath(__file__), n=n, state=state, steps=steps)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    if out.returncode != 0:
        raise RuntimeError(f"scaling point N = {n} ({state}) failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("state", STATES)
@pytest.mark.parametrize("n", [n for n in SIZES if n <= max_n()])
def test_scaling(benchmark, n, state):
    steps = 3 if n >= 900 else 10
    res = benchmark.pedantic(lambda: measure_fresh(n, state, steps), rounds=1, iterations=1)
    benchmark.extra_info.update(res)
    assert res["n"] == n and res["n_far_builds"] == 1  # one refresh, reused by every step
