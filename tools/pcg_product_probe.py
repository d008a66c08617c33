"""The PCG's product R_VV p by numpy's ``@`` or by scipy's dsymv, alternated on one state (issue 17 item 4).

numpy and scipy each bring their own OpenBLAS, each with its own thread pool. The PCG
(``engine.PCGSolver``) alternates the product and scipy's dpotrs in every iteration; this
probe times the engine's evaluations with the product through numpy (the engine's until
commit "PCG: the product by scipy's dsymv") and through scipy's dsymv (the engine's now),
in alternating windows of ``--strain`` on one run, so both see the same states. It starts
from a stored run's final state (``--run DIR``, e.g. the N = 400 growth run past its
layers' breakup) at 20 1/s with the standard level's disordered numerics and the PCG, and
prints, per window, the counts (steps, evaluations, CG iterations, refreshes, rebuilds;
exact, the same for both products at a given window) and the wall time per evaluation
besides the far-field rebuilds.

With ``--budgets 20,33,60`` it alternates the PCG's refresh budget (``PCGSolver.refresh_iterations``,
in CG iterations; the product stays dsymv) instead of the product.

Run it once per thread count, e.g.
  OPENBLAS_NUM_THREADS=2 .venv/bin/python tools/pcg_product_probe.py --run DIR
Quote only ratios measured in one run.
"""
import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from sdrepro import engine, runs  # noqa: E402
from sdrepro.io import load_final_positions  # noqa: E402
from sdrepro.scene import Scene  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--run", required=True, help="stored run directory (its final state is the start)")
    ap.add_argument("--strain", type=float, default=0.04, help="strain per window")
    ap.add_argument("--rounds", type=int, default=2, help="numpy/dsymv window pairs")
    ap.add_argument("--warm", type=float, default=0.01)
    ap.add_argument("--budgets", default=None, help="compare refresh budgets instead, e.g. 20,33,60")
    a = ap.parse_args(argv)
    n = len(load_final_positions(a.run))
    d = runs.paper_scene(20.0, "standard", n=n, init="run", path=a.run, disordered=True,
                         duration=a.warm + 2 * a.rounds * a.strain + 1.0)
    d["integrator"]["solver"] = "pcg"
    sim = engine.Simulation(Scene.from_dict(d), solver="pcg")
    sim.run(sim.state.strain + a.warm)
    dsymv = engine._dsymv

    def numpy_product(alpha, A, x, lower=1):
        return A @ x

    real_far = engine.far_field_anchor
    spent = {"far": 0.0}

    def timed(*args, **kw):
        t0 = time.perf_counter()
        try:
            return real_far(*args, **kw)
        finally:
            spent["far"] += time.perf_counter() - t0

    if a.budgets:
        cases = [(f"budget {b}", dsymv, int(b)) for b in a.budgets.split(",")]
    else:
        cases = [("numpy", numpy_product, None), ("dsymv", dsymv, None)]
    per = {name: [] for name, _, _ in cases}
    engine.far_field_anchor = timed
    try:
        for _ in range(a.rounds):
            for name, f, budget in cases:
                engine._dsymv = f
                sim.cache.pcg.refresh_iterations = budget
                s0, p, c = sim.state, sim.cache.pcg, sim.cache
                it0, f0, b0, far0 = p.iterations, p.n_factor, c.n_far_builds, spent["far"]
                t0 = time.perf_counter()
                sim.run(s0.strain + a.strain)
                wall = time.perf_counter() - t0
                ev = sim.state.n_evals - s0.n_evals
                far = spent["far"] - far0
                per[name].append((wall - far) / ev * 1e3)
                print(f"N = {n}, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}, {name}: "
                      f"{sim.state.step - s0.step} steps, {ev} evaluations, {p.iterations - it0} CG iterations, "
                      f"{p.n_factor - f0} refreshes, {c.n_far_builds - b0} rebuilds ({far:.2f} s); wall {wall:.2f} s, "
                      f"{per[name][-1]:.1f} ms per evaluation besides the rebuilds", flush=True)
    finally:
        engine._dsymv = dsymv
        engine.far_field_anchor = real_far
    for name, v in per.items():
        print(f"{name}: median {np.median(v):.1f} ms per evaluation besides the rebuilds")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
