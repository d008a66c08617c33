"""Split one compiled AB4 loop step (engine._ab4_loop_nb) of the N = 25 full-SD bench scene into
its parts, each timed by a compiled loop of R repeats in this one process (issue 17 item 3).

Run: OPENBLAS_NUM_THREADS=1 .venv/bin/python tools/profile_step_loop.py [N]
Times are best-of-repeat means per step [us]; only their ratios mean anything on a shared machine.
"""
import math
import os
import sys
import time

import numpy as np
from numba import njit

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "benchmarks"))
from bench_engine import full_scene  # noqa: E402

from sdrepro.box import offset_nb, wrap_nb  # noqa: E402
from sdrepro.engine import _SINGLE_STEP_STOPS, Simulation, _ab4_finish_nb, _kin_inf, r_inf_for  # noqa: E402
from sdrepro.forces import pair_forces_kernel  # noqa: E402
from sdrepro.hydro import system  # noqa: E402
from sdrepro.hydro.lapack_nb import dpotrf_lower, dpotrs_lower  # noqa: E402
from sdrepro.hydro.pair_blocks import KK_TO_SD  # noqa: E402
from sdrepro.hydro.pair_correction import (  # noqa: E402
    kinematic_correction_fused_nb,
    kinematic_correction_fused_pair_nb,
    kinematic_correction_nb,
    kinematic_tables,
)
from sdrepro.neighbors import all_pairs_nb  # noqa: E402


@njit
def t_search(R, pos, hx, hy, strain, cutoff):
    s = 0
    for _ in range(R):
        delta = offset_nb(strain, hx, hy)
        w = np.empty_like(pos)
        wrap_nb(pos, hx, hy, delta, w)
        ii, jj, dr = all_pairs_nb(w, hx, hy, delta, cutoff)
        s += ii.shape[0]
    return s


@njit
def t_forces(R, n, ii, jj, dr, fc, forces):
    v = 0.0
    for _ in range(R):
        v += pair_forces_kernel(n, ii, jj, dr, fc[0], fc[1], fc[2], fc[3], fc[4], fc[5], forces)
    return v


@njit
def _copy_nb(A0, A):
    """A[:] = A0, column by column, as the loop copies R_VV's far-field part."""
    n3 = A.shape[0]
    for b in range(n3):
        for a in range(n3):
            A[a, b] = A0[a, b]


@njit
def t_copy(R, rvv0, rvv, rhs0, rhs, forces):
    n3 = rvv.shape[0]
    for _ in range(R):
        _copy_nb(rvv0, rvv)
        for a in range(n3 // 3):
            rhs[3 * a] = rhs0[3 * a] + forces[a, 0]
            rhs[3 * a + 1] = rhs0[3 * a + 1] + forces[a, 1]
            rhs[3 * a + 2] = rhs0[3 * a + 2]
    return rvv[0, 0]


@njit
def t_fullcopy(R, A0, A):
    for _ in range(R):
        _copy_nb(A0, A)
    return A[0, 0]


@njit
def t_scalars(R, dr, min_gap, g, near, panels, far, edges, coef, fused):
    """The scalars as add_pairs_kinematic_exact_nb takes them: two pairs at once where both gaps
    are in the fused table's range, else one."""
    nk = g.shape[0]
    row = np.empty(nk)
    row_b = np.empty(nk)
    inf = np.empty(nk)
    inf_all = np.empty(22)
    t11 = np.zeros(11)
    t12 = np.zeros(11)
    t11_b = np.zeros(11)
    t12_b = np.zeros(11)
    acc = 0.0
    P = dr.shape[0]
    for _ in range(R):
        m = 0
        while m < P:
            r = math.sqrt(dr[m, 0] ** 2 + dr[m, 1] ** 2)
            if m + 1 < P:
                r_b = math.sqrt(dr[m + 1, 0] ** 2 + dr[m + 1, 1] ** 2)
                fa, fb = kinematic_correction_fused_pair_nb(r, r_b, min_gap, g, fused, row, row_b, t11, t12,
                                                            t11_b, t12_b)
                if fa >= 0:
                    acc += t11[0] + t11_b[0]
                    m += 2
                    continue
            f = kinematic_correction_fused_nb(r, min_gap, g, fused, row, t11, t12)
            if f < 0:
                kinematic_correction_nb(r, min_gap, g, near, panels, far, edges, coef, fused, row, inf, inf_all,
                                        t11, t12)
            acc += t11[0]
            m += 1
    return acc


@njit
def tables_of(dr, min_gap, g, near, panels, far, edges, coef, fused):
    nk = g.shape[0]
    row = np.empty(nk)
    inf = np.empty(nk)
    inf_all = np.empty(22)
    P = dr.shape[0]
    T11 = np.zeros((P, 11))
    T12 = np.zeros((P, 11))
    for m in range(P):
        r = math.sqrt(dr[m, 0] ** 2 + dr[m, 1] ** 2)
        kinematic_correction_nb(r, min_gap, g, near, panels, far, edges, coef, fused, row, inf, inf_all,
                                T11[m], T12[m])
    return T11, T12


@njit
def t_blocks(R, rvv, rhs, ii, jj, dr, T11, T12, factors):
    for _ in range(R):
        system.add_pairs_kinematic_nb(rvv, rhs, ii, jj, dr, T11, T12, factors)
    return rvv[0, 0]


@njit
def t_exact(R, rvv, rhs, ii, jj, dr, min_gap, g, near, panels, far, edges, coef, fused, factors):
    for _ in range(R):
        system.add_pairs_kinematic_exact_nb(rvv, rhs, ii, jj, dr, min_gap, g, near, panels, far, edges,
                                            coef, fused, factors)
    return rvv[0, 0]


@njit
def t_potrf(R, A0, A):
    for _ in range(R):
        _copy_nb(A0, A)
        dpotrf_lower(A)
    return A[0, 0]


@njit
def t_potrs(R, C, b0, b):
    for _ in range(R):
        b[:] = b0
        dpotrs_lower(C, b)
    return b[0]


@njit
def t_finish(R, pos, v, hist, dt, hx, hy, t_new, U, x_new, wrapped):
    c = 0
    for _ in range(R):
        c += _ab4_finish_nb(pos, v, hist[0], hist[1], hist[2], dt, hx, hy, t_new, U, x_new, wrapped)
    return c


def best(fn, R, repeat=7):
    fn(1)
    b = math.inf
    for _ in range(repeat):
        t = time.perf_counter()
        fn(R)
        b = min(b, (time.perf_counter() - t) / R)
    return b * 1e6


ROUNDS = 5


def main(n=25):
    sim = Simulation(full_scene(n))
    for _ in range(4):
        sim.step()
    st = sim.state
    cache = sim.cache
    dt = sim.scene.integrator.dt
    rvv0, rhs0 = _kin_inf(cache, r_inf_for(sim.scene, st, cache), n)
    box = cache.box
    hx, hy = box.hx, box.hy
    cutoff = float(sim.scene.lubrication.cutoff)
    fc = cache.force_params.kernel_constants
    min_gap = float(sim.scene.lubrication.gap_floor)
    tabs = kinematic_tables()
    pos = np.array(st.positions, dtype=np.float64)
    t = float(st.strain)
    delta = offset_nb(t, hx, hy)
    w = np.empty_like(pos)
    wrap_nb(pos, hx, hy, delta, w)
    ii, jj, dr = all_pairs_nb(w, hx, hy, delta, cutoff)
    P = len(ii)
    forces = np.zeros((n, 2))
    rvv = np.empty((3 * n, 3 * n), order="F")
    rhs = np.empty(3 * n)
    T11, T12 = tables_of(dr, min_gap, *tabs)
    # the real system, for the LAPACK parts
    t_copy(1, rvv0, rvv, rhs0, rhs, forces)
    system.add_pairs_kinematic_exact_nb(rvv, rhs, ii, jj, dr, min_gap, *tabs, KK_TO_SD)
    A0 = rvv.copy(order="F")
    b0 = rhs.copy()
    A = np.empty_like(A0, order="F")
    t_potrf(1, A0, A)
    C = A.copy(order="F")
    hist = np.array(st.history.derivs[:3], dtype=np.float64)
    v = b0.copy()
    dpotrs_lower(C, v)

    def loop(k):
        new, _ = sim._ab4_steps(st, dt, k, _SINGLE_STEP_STOPS)
        assert new.step == st.step + k

    R = 2000
    cases = {
        "loop step (20-step call)": (lambda r: [loop(20) for _ in range(r)], max(R // 100, 1), 20),
        "loop step (100-step call)": (lambda r: [loop(100) for _ in range(r)], max(R // 400, 1), 100),
        "pair search (wrap + all pairs)": (lambda r: t_search(r, pos, hx, hy, t, cutoff), R, 1),
        "forces": (lambda r: t_forces(r, n, ii, jj, dr, fc, forces), R, 1),
        "copy rvv0 -> rvv, rhs": (lambda r: t_copy(r, rvv0, rvv, rhs0, rhs, forces), R, 1),
        "per-pair scalars": (lambda r: t_scalars(r, dr, min_gap, *tabs), R, 1),
        "blocks + scatter": (lambda r: t_blocks(r, rvv, rhs, ii, jj, dr, T11, T12, KK_TO_SD), R, 1),
        "scalars + blocks: exact_nb": (lambda r: t_exact(r, rvv, rhs, ii, jj, dr, min_gap, *tabs, KK_TO_SD), R, 1),
        "dpotrf (+copy)": (lambda r: t_potrf(r, A0, A), R, 1),
        "(full copy, for dpotrf net)": (lambda r: t_fullcopy(r, A0, A), R, 1),
        "dpotrs": (lambda r: t_potrs(r, C, b0, v), R, 1),
        "AB4 finish": (lambda r: t_finish(r, pos, v, hist, dt, hx, hy, t + dt, np.empty((n, 2)),
                                          np.empty((n, 2)), np.empty((n, 2))), R, 1),
    }
    res = {k: math.inf for k in cases}
    for _ in range(ROUNDS):  # interleaved rounds, best of each
        for k, (fn, r, per) in cases.items():
            res[k] = min(res[k], best(fn, r, repeat=3) / per)
    potrf = res["dpotrf (+copy)"] - res["(full copy, for dpotrf net)"]
    parts = ["pair search (wrap + all pairs)", "forces", "copy rvv0 -> rvv, rhs",
             "scalars + blocks: exact_nb", "dpotrs", "AB4 finish"]
    print(f"N = {n}, pairs = {P}, load {os.getloadavg()}")
    for k, val in res.items():
        print(f"  {k:38s} {val:8.2f} us")
    print(f"  {'dpotrf net of its copy':38s} {potrf:8.2f} us")
    s = sum(res[k] for k in parts) + potrf
    print(f"  {'sum of the loop step parts':38s} {s:8.2f} us")
    lp = min(res["loop step (20-step call)"], res["loop step (100-step call)"])
    print(f"  loop / dpotrf net = {lp / potrf:.2f}; per pair: scalars {res['per-pair scalars'] / P * 1e3:.0f} ns, "
          f"blocks {res['blocks + scatter'] / P * 1e3:.0f} ns")

if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 25)
