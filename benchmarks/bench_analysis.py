"""Speed of the trajectory analysis on run-sized synthetic trajectories.

pytest-benchmark; not collected by ``make test`` (run ``make bench``).
Configuration: a square lattice of spacing R0 = (pi/0.74)^(1/2) sheared in
layers (N = 25 and 100, the paper's smallest and largest systems), 5000
samples (500 strain units at 10 samples per unit, the paper's T_s for ordered
runs), each particle jittered by 0.05 a. Pure NumPy (no warm-up needed).
Minimum times on the shared 2-core development machine (N = 25 / N = 100):
g(y) 0.04 / 0.76 s, layer fraction 0.04 / 0.64 s, doublet search over the
whole run 0.015 / 0.14 s, near-contact angles 0.41 / 2.1 s.
"""
import math

import numpy as np
import pytest

from sdrepro.analysis.doublets import find_doublets
from sdrepro.analysis.microstructure import g_of_y, layer_fraction, near_contact_angles
from sdrepro.analysis.trajectory import Trajectory

R0 = math.sqrt(math.pi / 0.74)
NS = [25, 100]
SAMPLES = 5000


def _trajectory(n):
    side = int(round(math.sqrt(n)))
    h = side * R0
    t = np.arange(SAMPLES) * 0.1
    ix, iy = np.meshgrid(np.arange(side), np.arange(side), indexing="ij")
    x0, y0 = (ix.ravel() + 0.5) * R0, (iy.ravel() + 0.5) * R0
    rng = np.random.default_rng(n)
    x = (x0[None, :] + y0[None, :] * t[:, None]) % h + rng.normal(0, 0.05, (SAMPLES, n))
    y = np.broadcast_to(y0, x.shape) + rng.normal(0, 0.05, (SAMPLES, n))
    return Trajectory.from_arrays(t, np.stack([x % h, y % h], axis=-1), (h, h))


@pytest.fixture(scope="module", params=NS, ids=lambda n: f"N{n}")
def traj(request):
    return _trajectory(request.param)


def test_bench_g_of_y(benchmark, traj):
    benchmark.pedantic(g_of_y, args=(traj,), rounds=3, iterations=1)


def test_bench_layer_fraction(benchmark, traj):
    benchmark.pedantic(layer_fraction, args=(traj, R0), rounds=3, iterations=1)


def test_bench_near_contact_angles(benchmark, traj):
    benchmark.pedantic(near_contact_angles, args=(traj,), rounds=1, iterations=1)


def test_bench_find_doublets(benchmark, traj):
    benchmark.pedantic(find_doublets, args=(traj,), rounds=3, iterations=1)
