"""Cost of the matrix-free far-field product against N (issue 17 item 4; docs/fast_far_field.md).

For jittered square lattices at phi_a = 0.74 (N = 100 ... 1600), strain 0.37, z_cell = 100 h,
tol 1e-10, NUFFT eps 1e-13, one thread: the set-up of ``SpectralEwaldMobility`` (k_z-integral
multipliers, sparse real-space blocks, NUFFT plans) and one product M∞·L (best of 3), split into
its real-space and reciprocal parts; where the dense mobility is built (``--dense-max``, default
400) its build time, its product M @ L and the relative max-norm difference of the two products.

Run: OPENBLAS_NUM_THREADS=1 .venv/bin/python tools/spectral_cost.py [--sizes 100,400,900,1600]
Wall times are from whatever machine runs it: quote them with its load.
"""
import argparse
import math
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from sdrepro.hydro.far_field import mobility  # noqa: E402
from sdrepro.hydro.spectral_ewald import SpectralEwaldMobility  # noqa: E402


def lattice(n: int, seed: int = 3):
    side = math.isqrt(n)
    h = math.sqrt(n * math.pi / 0.74)
    g = np.arange(side) * h / side
    pos = np.array([(x, y) for x in g for y in g])
    return pos + np.random.default_rng(seed).uniform(-0.3, 0.3, pos.shape), h


def best(f, reps=3):
    t = []
    for _ in range(reps):
        t0 = time.perf_counter()
        out = f()
        t.append(time.perf_counter() - t0)
    return min(t), out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="100,400,900,1600")
    ap.add_argument("--dense-max", type=int, default=400)
    a = ap.parse_args(argv)
    SpectralEwaldMobility(*lattice(4)[:1], (4.1, 4.1)).apply(np.zeros(24))  # compile / load caches
    pos, h = lattice(256)
    mobility(pos, (h, h), strain=0.37)  # the dense build's threaded kernel (N >= 200), compiled here
    print("| N | modes | set-up [s] | real-space blocks | product [ms] (real + reciprocal) | dense build [s] "
          "| dense M·L [ms] | max rel. difference |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for n in (int(s) for s in a.sizes.split(",")):
        pos, h = lattice(n)
        t0 = time.perf_counter()
        op = SpectralEwaldMobility(pos, (h, h), strain=0.37)
        loads = np.random.default_rng(0).normal(size=6 * n)
        op.apply(loads)  # plans made here
        setup = time.perf_counter() - t0
        tr, _ = best(lambda: op.apply_real(loads))
        tk, _ = best(lambda: op.apply_reciprocal(loads))
        tp, u = best(lambda: op.apply(loads))
        dense = ["–", "–", "–"]
        if n <= a.dense_max:
            tb, M = best(lambda: mobility(pos, (h, h), strain=0.37), reps=1)
            tm, ref = best(lambda: M @ loads)
            dense = [f"{tb:.2f}", f"{tm * 1e3:.1f}", f"{np.abs(u - ref).max() / np.abs(ref).max():.1e}"]
        print(f"| {n} | {op.n_modes[0]} x {op.n_modes[1]} | {setup:.2f} | {len(op.pairs[0])} | "
              f"{tp * 1e3:.0f} ({tr * 1e3:.1f} + {tk * 1e3:.0f}) | " + " | ".join(dense) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
