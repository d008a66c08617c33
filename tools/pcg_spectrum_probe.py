"""How the PCG's stale factor falls short: the spectrum of the preconditioned R_VV (issue 17 item 4).

``engine.PCGSolver`` preconditions R_VV of one evaluation by the Cholesky factor L of an
earlier one (same far-field anchor). CG's iterations are set by the spectrum of
L^-1 R_VV L^-T: a few eigenvalues far from 1 would mean a few stiff pairs changed, and a
low-rank (Woodbury) update of the factor for those pairs would remove them; a cluster
spread over every eigenvalue means the whole matrix moved, and only a refactorisation helps.

A run at 20 1/s from a random start (the standard level's disordered numerics, PCG), past
its first ``--warm`` strain; over the next ``--strain`` strain every CG solve's matrix and
factor are kept, and for about six of them the script prints how many solves ago the factor
was made (``since``: CG iterations since the refresh), the eigenvalue range and how many of
the 3N eigenvalues lie off 1 by more than 10 %, 1 %, 0.1 % and 1e-5 (in |log lambda|).

Run: OPENBLAS_NUM_THREADS=1 .venv/bin/python tools/pcg_spectrum_probe.py [--n 100]
"""
import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import scipy.linalg as sl  # noqa: E402

from sdrepro import engine, runs  # noqa: E402
from sdrepro.scene import Scene  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--warm", type=float, default=0.1)
    ap.add_argument("--strain", type=float, default=0.003)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args(argv)
    d = runs.paper_scene(20.0, "standard", n=a.n, init="random", seed=a.seed, disordered=True,
                         duration=a.warm + a.strain + 1.0)
    d["integrator"]["solver"] = "pcg"
    sim = engine.Simulation(Scene.from_dict(d), solver="pcg")
    sim.run(a.warm)
    kept = []
    real = engine.PCGSolver.solve

    def solve(self, rvv, rhs, anchor=None):
        if self.factor is not None and anchor is self._anchor:
            kept.append((rvv.copy(), self.factor.copy(), self.since))
        return real(self, rvv, rhs, anchor)

    engine.PCGSolver.solve = solve
    try:
        sim.run(a.warm + a.strain)
    finally:
        engine.PCGSolver.solve = real
    p = sim.cache.pcg
    print(f"N = {a.n}: {len(kept)} CG solves kept; the solver's log (iterations, 0 = refresh): {p.log[-30:]}")
    for A, c, since in kept[::max(1, len(kept) // 6)]:
        L = np.tril(c)
        X = sl.solve_triangular(L, A, lower=True)
        P = sl.solve_triangular(L, X.T, lower=True)
        ev = np.linalg.eigvalsh(0.5 * (P + P.T))
        off = np.abs(np.log(ev))
        counts = ", ".join(f"{int((off > t).sum())} > {t:g}" for t in (0.1, 0.01, 1e-3, 1e-5))
        print(f"  since {since:3d} iterations: eigenvalues {ev.min():.3f} .. {ev.max():.3f}; "
              f"of {len(ev)} off 1 (|log|): {counts}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
