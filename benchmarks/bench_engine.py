"""Benchmarks of one engine time step (issue 5 item 10), beside the bare factorisation (the floor).

* Full SD (the paper's ordered scene: Ewald far field cached between T_inv refreshes,
  exact lubrication, electrostatics, AB4): N = 25, 36, 100. Floor: LAPACK dpotrf of the
  same 6N x 6N resistance (``floor6N``) and of the 3N x 3N kinematic block the step
  actually factorises (``floor3N``), measured in the same run; ``ratio_to_floor3N`` = best
  single step / floor3N, ``ratio20_to_floor3N`` = best mean of 20 consecutive steps / floor3N
  (issue 17 item 3: target <= 2.5 at N = 25). ``test_step_loop_full_sd``: the same steps as
  ``Simulation.run`` takes them between its stops, in the compiled multi-step loop
  (``ratio_loop20_to_floor3N``, ``ratio_loop100_to_floor3N``: best per-step mean of a 20- /
  100-step call over floor3N, N = 25 and 100). ``test_step_loop_adaptive``: the same for the
  adaptive (Bogacki–Shampine) steps of the standard disordered N = 25 scene, the compiled
  loop (``engine._bs_loop_nb``) beside the composed path (``ratio_composed_to_loop``).
* Lubrication only (no far field: sparse solve): N = 100, 400, 1000 at phi_a = 0.3 with
  the near-field forms (cutoff 2.1), overlap repulsion on. Floor: SuperLU of the same
  3N x 3N sparse kinematic block.
* Memory: peak resident memory of a short N = 100 full-SD run (one Ewald build and 20
  steps) in a fresh interpreter (its VmHWM: ru_maxrss of a child carries the parent's
  peak across fork + exec, which made this read pytest's 310-370 MB); target <= 300 MB.

Run with ``make bench``; ``extra_info`` of each benchmark holds the floor (us) and ratio.
On a shared 2-core machine set OPENBLAS_NUM_THREADS=1 (BLAS threads on small matrices
cost more than they save).
"""
import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from scipy.linalg.lapack import dpotrf

from sdrepro.engine import Simulation, assemble, r_inf_for, sparse_tables
from sdrepro.hydro.system import pair_triplets_nb
from sdrepro.scene import (
    Electrostatic,
    FarField,
    Flow,
    Integrator,
    Lubrication,
    OverlapRepulsion,
    Particles,
    Scene,
)


def _best_us(fn, number=20, repeat=7):
    fn()
    best = math.inf
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t) / number)
    return best * 1e6


def full_scene(n):
    return Scene(
        name=f"bench-full-{n}",
        particles=Particles(n=n, phi_a=0.74, init="lattice"),
        flow=Flow(shear_rate=10.0),
        far_field=FarField(t_inv=1e6),  # built once: the cached far field of a step between refreshes
        lubrication=Lubrication(form="exact", cutoff=4.0),
        electrostatic=Electrostatic(),
        integrator=Integrator(name="ab4", dt=1e-3),
        duration=1.0, sample_every=0.1,
    )


def lub_scene(n):
    return Scene(
        name=f"bench-lub-{n}",
        particles=Particles(n=n, phi_a=0.3, init="random", seed=1),
        flow=Flow(gdot_star=math.inf),
        lubrication=Lubrication(form="lubrication", cutoff=2.1),
        overlap_repulsion=OverlapRepulsion(),
        integrator=Integrator(name="ab4", dt=1e-4),
        duration=1.0, sample_every=0.1,
    )


@pytest.mark.parametrize("n", [25, 36, 100])
def test_step_full_sd(benchmark, n):
    sim = Simulation(full_scene(n))
    for _ in range(4):  # past the RK4 start-up: AB4 steps, one solve each
        sim.step()
    st = sim.state
    R, _ = assemble(sim.scene, st.positions, st.strain, r_inf_for(sim.scene, st, sim.cache), sim.cache.box)
    kin = (6 * np.arange(n)[:, None] + np.arange(3)).ravel()
    rvv = np.asfortranarray(R[np.ix_(kin, kin)])
    floor6 = _best_us(lambda: dpotrf(R, lower=1, clean=0))
    floor3 = _best_us(lambda: dpotrf(rvv, lower=1, clean=0))
    step20 = _best_us(sim.step, number=20, repeat=5 if n > 50 else 10)  # best mean of 20 consecutive steps
    benchmark.pedantic(sim.step, rounds=30 if n > 50 else 100, iterations=1, warmup_rounds=3)
    step_us = benchmark.stats.stats.min * 1e6
    benchmark.extra_info.update(floor6N_us=floor6, floor3N_us=floor3, step_us=step_us, step20_us=step20,
                                ratio_to_floor6N=step_us / floor6, ratio_to_floor3N=step_us / floor3,
                                ratio20_to_floor3N=step20 / floor3)


@pytest.mark.parametrize("n", [25, 100])
def test_step_loop_full_sd(benchmark, n):
    """The steps of ``Simulation.run`` between its stops: the compiled AB4 loop
    (``engine._ab4_loop_nb`` through ``Simulation._ab4_steps``, no run targets), per step,
    beside the 3N x 3N dpotrf it makes every step (``floor3N``, measured in the same run,
    before and after). ``loop20_us`` / ``loop100_us``: best per-step mean of a call of 20 /
    100 steps (each call from the same state after the start-up); the pytest-benchmark stats are
    of one 20-step call."""
    from sdrepro.engine import _SINGLE_STEP_STOPS

    sim = Simulation(full_scene(n))
    for _ in range(4):  # past the RK4 start-up
        sim.step()
    dt = sim.scene.integrator.dt
    rvv = np.asfortranarray(sim.cache.kin_inf[1])

    start = sim.state

    def loop(k):  # the same k steps from the same state every call
        def go():
            new, _ = sim._ab4_steps(start, dt, k, _SINGLE_STEP_STOPS)
            assert new.step == start.step + k
        return go

    floor3 = _best_us(lambda: dpotrf(rvv, lower=1, clean=0))
    big = n > 50
    loop20 = _best_us(loop(20), number=1, repeat=10 if big else 40) / 20
    loop100 = _best_us(loop(100), number=1, repeat=3 if big else 15) / 100
    floor3 = min(floor3, _best_us(lambda: dpotrf(rvv, lower=1, clean=0)))
    benchmark.pedantic(loop(20), rounds=10 if big else 30, iterations=1, warmup_rounds=1)
    benchmark.extra_info.update(floor3N_us=floor3, loop20_us=loop20, loop100_us=loop100,
                                ratio_loop20_to_floor3N=loop20 / floor3,
                                ratio_loop100_to_floor3N=loop100 / floor3,
                                loop20_call_min_per_step_us=benchmark.stats.stats.min * 1e6 / 20)


def test_step_loop_adaptive(benchmark):
    """The adaptive (Bogacki–Shampine) steps of ``Simulation.run`` between its stops in the
    compiled loop (``engine._bs_loop_nb`` through ``Simulation._bs_steps``, no run targets)
    beside the same steps by the composed path (``Simulation.step``, the loop off): the
    standard disordered N = 25 scene at 20 1/s (random start, seed 5, electrostatics and
    overlap repulsion, gap controls; the far field cached, no T_inv refresh), 20 steps from the
    same state at strain 0.05 each call.
    ``loop20_us`` / ``composed20_us``: best per-step mean of a 20-step call / of 20 composed
    steps; ``evals20``: the evaluations of those 20 steps (3 a try); the pytest-benchmark
    stats are of one 20-step loop call."""
    from sdrepro.runs import paper_scene

    d = paper_scene(20.0, "standard", n=25, init="random", seed=5, disordered=True, duration=1.0)
    d["effects"]["far_field"]["t_inv"] = 1e6  # built once: the cached far field between refreshes
    sc = Scene.from_dict(d)
    sim = Simulation(sc)
    sim.run(0.05)
    start = sim.state
    tol = 1e-9 * sc.integrator.dt
    stops = np.array([math.inf, tol, math.inf, 0.0, math.inf, math.inf, start.far_strain, math.inf])
    done = {}

    def loop():
        new, _ = sim._bs_steps(start, 20, stops)
        assert new.step == start.step + 20
        done["loop"] = new

    ref = Simulation(sc, start)
    ref._fast_bs = False

    def composed():
        ref.state = start
        for _ in range(20):
            ref.step()
        done["composed"] = ref.state

    loop20 = _best_us(loop, number=1, repeat=40) / 20
    composed20 = _best_us(composed, number=1, repeat=15) / 20
    a, b = done["loop"], done["composed"]
    assert np.array_equal(a.positions, b.positions) and a.n_evals == b.n_evals  # the same steps
    benchmark.pedantic(loop, rounds=30, iterations=1, warmup_rounds=1)
    benchmark.extra_info.update(loop20_us=loop20, composed20_us=composed20,
                                ratio_composed_to_loop=composed20 / loop20, evals20=a.n_evals - start.n_evals,
                                rejected20=a.n_rejected - start.n_rejected)


@pytest.mark.parametrize("n", [100, 400, 1000])
def test_step_lubrication_only(benchmark, n):
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    from sdrepro.hydro.pair_blocks import KK_TO_SD

    sim = Simulation(lub_scene(n))
    for _ in range(4):
        sim.step()
    st = sim.state
    i, j, dr, t11, t12 = sparse_tables(sim.scene, st.positions, st.strain, sim.cache.box)
    nnz = 3 * n + 36 * len(i)
    rows, cols, vals = np.empty(nnz, np.int64), np.empty(nnz, np.int64), np.empty(nnz)
    pair_triplets_nb(n, i, j, dr, t11, t12, KK_TO_SD, np.zeros((n, 3)), rows, cols, vals, np.empty(3 * n))
    A = sp.csc_matrix((vals, (rows, cols)), shape=(3 * n, 3 * n))
    floor = _best_us(lambda: splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                  options={"SymmetricMode": True}), number=5)
    benchmark.pedantic(sim.step, rounds=20, iterations=1, warmup_rounds=2)
    step_us = benchmark.stats.stats.min * 1e6
    benchmark.extra_info.update(floor_splu_us=floor, step_us=step_us, ratio_to_floor=step_us / floor,
                                pairs=int(len(i)))


_MEMORY_SCRIPT = r"""
import importlib.util, json
def load(path, name):
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod
full_scene = load({engine!r}, "bench_engine").full_scene
from sdrepro.engine import Simulation
from sdrepro.observers import build_observers
sc = full_scene(100)
sim = Simulation(sc)
obs = build_observers(("positions", "velocities", "gaps", "steps"))
sim.run(0.02, observers=obs)
print(json.dumps({{"maxrss_mb": load({memory!r}, "bench_memory").peak_rss_mb()}}))
"""


def test_peak_memory_full_n100(benchmark):
    here = os.path.dirname(os.path.abspath(__file__))
    script = _MEMORY_SCRIPT.format(engine=os.path.join(here, "bench_engine.py"),
                                   memory=os.path.join(here, "memory.py"))

    def run():
        out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])["maxrss_mb"]

    peak = benchmark.pedantic(run, rounds=1, iterations=1)
    benchmark.extra_info["peak_rss_mb"] = peak
    assert peak <= 300.0, f"peak memory {peak:.0f} MB exceeds the 300 MB target"


@pytest.mark.parametrize("n", [25, 100])
def test_far_field_refresh(benchmark, n):
    """Cost of one (M_inf)^-1 rebuild (every T_inv = 0.1 strain = 100 AB4 steps at dt = 1e-3)."""
    from sdrepro.engine import far_field_resistance

    sc = full_scene(n)
    sim = Simulation(sc)
    st = sim.state
    benchmark.pedantic(lambda: far_field_resistance(sc, st.positions, st.strain), rounds=3, iterations=1,
                       warmup_rounds=1)
    build_us = benchmark.stats.stats.min * 1e6
    steps = round(0.1 / 1e-3)
    benchmark.extra_info.update(build_us=build_us, amortised_per_step_us=build_us / steps)
