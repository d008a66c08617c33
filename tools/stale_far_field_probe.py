"""How wrong is a stale far field, and do two cheap updates of it help? (issue 17 item 4)

A run of N spheres at 20 1/s with the standard level's disordered numerics (from a random
start or the lattice) is advanced past ``--warm`` strain; then, at strains ``dT`` after an
anchor, the velocities of the full SD system at the current positions x are computed with
four far fields (``engine._evaluate``, stresslets included, the current near field always):

* ``fresh``: (M_inf)^-1 rebuilt at x (the reference);
* ``stale``: (M_inf)^-1 of the anchor (what T_inv = dT gives at its worst);
* ``two-body``: the stale one plus, for every pair within ``--cutoff`` at either time, the
  change of its free two-body far-field resistance R2B_inf (``two_body_far.r2b_inf_table``,
  less the isolated-sphere limit) from the anchor to now, tapered to zero at the cutoff;
* ``extrapolated``: linear in strain from the anchor and the one ``--period`` before it.

It prints the relative velocity error ||V - V_fresh|| / ||V_fresh|| and the viscosity error
of each. docs/findings.md ("Large N") quotes its output.

Run: OPENBLAS_NUM_THREADS=1 .venv/bin/python tools/stale_far_field_probe.py [--start random|lattice]
"""
import argparse
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from sdrepro import runs  # noqa: E402
from sdrepro.engine import EngineCache, Simulation, _evaluate, far_field_resistance, force_params  # noqa: E402
from sdrepro.hydro.pair_blocks import KK_TO_SD  # noqa: E402
from sdrepro.hydro.system import add_pairs_dense_nb  # noqa: E402
from sdrepro.hydro.two_body_far import r2b_inf_table  # noqa: E402
from sdrepro.neighbors import pairs_within  # noqa: E402
from sdrepro.scene import Scene  # noqa: E402


def taper(r, r1, rc):
    """1 below r1, 0 from rc on, smoothstep between."""
    t = np.clip((r - r1) / (rc - r1), 0.0, 1.0)
    return 1.0 - t * t * (3.0 - 2.0 * t)


def two_body_update(R0, box, x0, s0, x1, s1, r1, rc):
    """R0 plus sum over pairs of taper * [R2B_inf(now) - R2B_inf(anchor)] (isolated limit removed)."""
    R = R0.copy()
    keys = set()
    for x, s in ((x0, s0), (x1, s1)):
        i, j, _ = pairs_within(x, box, s, rc)
        keys |= set(zip(i.tolist(), j.tolist()))
    if not keys:
        return R
    ii = np.array([k[0] for k in keys])
    jj = np.array([k[1] for k in keys])
    inf = r2b_inf_table(np.array([1e7]))[0]  # the isolated spheres' values
    for x, s, sign in ((x1, s1, 1.0), (x0, s0, -1.0)):
        dr = box.minimum_image(x[jj] - x[ii], s)
        r = np.hypot(dr[:, 0], dr[:, 1])
        t = (r2b_inf_table(r) - inf) * (sign * taper(r, r1, rc))[:, None]
        add_pairs_dense_nb(R, ii, jj, dr, np.ascontiguousarray(t[:, 0::2]),
                           np.ascontiguousarray(t[:, 1::2]), KK_TO_SD)
    return R


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=25)
    ap.add_argument("--start", choices=("random", "lattice"), default="random")
    ap.add_argument("--warm", type=float, default=None, help="strain before the anchors (default 2 random, 1 lattice)")
    ap.add_argument("--period", type=float, default=0.1, help="strain between the two anchors (extrapolation)")
    ap.add_argument("--cutoff", type=float, default=4.0, help="two-body update: pairs within [a]")
    ap.add_argument("--taper-from", type=float, default=3.0, help="two-body update: taper start [a]")
    a = ap.parse_args(argv)
    warm = a.warm if a.warm is not None else (2.0 if a.start == "random" else 1.0)
    d = runs.paper_scene(20.0, "standard", n=a.n, init=a.start,
                         seed=1 if a.start == "random" else None, disordered=True, duration=1e3)
    scene = Scene.from_dict(d)
    box = scene.box
    sim = Simulation(scene)
    sim.run(warm)

    def kinematics(x, s, R):
        k = _evaluate(scene, x, s, EngineCache(force_params=force_params(scene), box=box), R,
                      want_stresslets=True)
        return k.V, k.eta

    xm, sm = sim.state.positions.copy(), sim.state.strain
    Rm = far_field_resistance(scene, xm, sm)
    sim.run(sm + a.period)
    x0, s0 = sim.state.positions.copy(), sim.state.strain
    R0 = far_field_resistance(scene, x0, s0)
    print(f"N = {a.n}, {a.start} start, anchor at strain {s0:.3f}; errors against the rebuilt far field")
    print(f"{'dT':>6} | {'stale':>9} {'two-body':>9} {'extrap':>9} (|dV|/|V|) | eta  {'stale':>9} {'two-body':>9} {'extrap':>9}")
    for dT in (0.01, 0.02, 0.05, 0.1, 0.2):
        sim.run(s0 + dT)
        x1, s1 = sim.state.positions.copy(), sim.state.strain
        vt, et = kinematics(x1, s1, far_field_resistance(scene, x1, s1))
        cases = {"stale": R0, "two-body": two_body_update(R0, box, x0, s0, x1, s1, a.taper_from, a.cutoff),
                 "extrap": R0 + ((s1 - s0) / (s0 - sm)) * (R0 - Rm)}
        dv, de = [], []
        for R in cases.values():
            try:
                v, e = kinematics(x1, s1, R)
                dv.append(f"{np.linalg.norm(v - vt) / np.linalg.norm(vt):9.2e}")
                de.append(f"{e - et:+9.2e}")
            except Exception as exc:  # a broken update: R_VV not SPD
                dv.append(f"{'not SPD':>9}" if "SPD" in str(exc) else f"{type(exc).__name__:>9}")
                de.append(f"{'':>9}")
        print(f"{dT:6.2f} | {' '.join(dv)}            | {et:5.2f} {' '.join(de)}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
