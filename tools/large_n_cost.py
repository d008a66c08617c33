"""What a run at large N costs per strain unit, measured on a short run (issue 17 item 4).

A run of ``--strain`` strain units at 20 1/s with the standard level's disordered numerics
(``sdrepro.runs.paper_scene(..., disordered=True)``: adaptive steps capped at dt_max, the far
field rebuilt every T_inv = 0.01 strain at Ewald tol 1e-6, electrostatics and overlap
repulsion), from the square lattice ("layered": the state the Delta y_D growth runs start
from), a random start ("disordered") or a stored run's final state ("run", ``--run DIR``:
e.g. the N = 400 growth run past its onset, the state a supercritical run is in once it
disorders), once per solver (``integrator.solver``: the direct
Cholesky and the PCG of ``sdrepro.engine.PCGSolver``), in this one process, one after the
other. For each it prints the counts (steps, evaluations, far-field rebuilds; exact) and the
wall time split into the far-field rebuilds (``engine.far_field_anchor``, timed by wrapping it)
and the rest, then the same per strain unit and for a 150-strain run.

Run: OPENBLAS_NUM_THREADS=1 .venv/bin/python tools/large_n_cost.py [--n 400] [--strain 0.05]
Wall times are from whatever machine runs it: quote them with its load, and only ratios
measured in one run.
"""
import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

from sdrepro import engine, runs  # noqa: E402
from sdrepro.scene import Scene  # noqa: E402

#: the shear rate of item 4's target run [1/s] (supercritical, paper section 3.2)
RATE = 20.0
#: the target run's length [strain] (paper section 3: 100-150)
TARGET_STRAIN = 150.0


def measure(n: int, start: str, solver: str, strain: float, warm: float, run_dir=None) -> dict:
    init = {"layered": "lattice", "disordered": "random", "run": "run"}[start]
    if init == "run" and run_dir is None:
        raise SystemExit("--starts run: needs --run DIR (a stored run of N particles)")
    d = runs.paper_scene(RATE, "standard", n=n, init=init, seed=1 if init == "random" else None,
                         path=None if init != "run" else str(run_dir), disordered=True,
                         duration=warm + strain)
    d["integrator"]["solver"] = solver
    scene = Scene.from_dict(d)
    sim = engine.Simulation(scene, solver=solver)
    if warm > 0:  # past the start (the random start's first steps are short)
        sim.run(sim.state.strain + warm)
    spent = {"far": 0.0}
    real = engine.far_field_anchor

    def timed(*a, **k):
        t0 = time.perf_counter()
        try:
            return real(*a, **k)
        finally:
            spent["far"] += time.perf_counter() - t0

    s0 = sim.state
    builds0 = sim.cache.n_far_builds
    p = sim.cache.pcg
    pcg0 = None if p is None else (p.n_factor, p.n_pcg, p.iterations)
    engine.far_field_anchor = timed
    try:
        t0 = time.perf_counter()
        sim.run(s0.strain + strain)
        wall = time.perf_counter() - t0
    finally:
        engine.far_field_anchor = real
    st = sim.state
    out = {"n": n, "start": start, "solver": solver, "strain": st.strain - s0.strain,
           "steps": st.step - s0.step, "evals": st.n_evals - s0.n_evals,
           "far_builds": sim.cache.n_far_builds - builds0, "wall_s": wall, "far_s": spent["far"]}
    if p is not None:
        out.update(pcg_factor=p.n_factor - pcg0[0], pcg_solves=p.n_pcg - pcg0[1],
                   pcg_iterations=p.iterations - pcg0[2])
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=400, help="particles (a square number for the lattice)")
    ap.add_argument("--strain", type=float, default=0.05, help="measured strain per case")
    ap.add_argument("--warm", type=float, default=0.02, help="strain run before measuring")
    ap.add_argument("--starts", default="layered,disordered", help="of layered, disordered, run")
    ap.add_argument("--run", default=None, help="stored run directory for the start 'run'")
    ap.add_argument("--solvers", default="direct,pcg")
    a = ap.parse_args(argv)
    for start in a.starts.split(","):
        for solver in a.solvers.split(","):
            r = measure(a.n, start, solver, a.strain, a.warm, a.run)
            per = 1.0 / r["strain"]
            rest = r["wall_s"] - r["far_s"]
            extra = "".join(f" {k}={r[k]}" for k in ("pcg_factor", "pcg_solves", "pcg_iterations") if k in r)
            print(f"N={r['n']} {start:10s} {solver:6s}: {r['strain']:.3f} strain, {r['steps']} steps, "
                  f"{r['evals']} evaluations, {r['far_builds']} far-field rebuilds;{extra}")
            print(f"    wall {r['wall_s']:.2f} s = rebuilds {r['far_s']:.2f} s + the rest {rest:.2f} s;"
                  f" per strain unit {r['wall_s'] * per:.1f} s ({r['far_s'] * per:.1f} + {rest * per:.1f});"
                  f" a {TARGET_STRAIN:g}-strain run ~{r['wall_s'] * per * TARGET_STRAIN / 3600:.2f} h", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
