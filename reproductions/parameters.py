"""Judge the parameter claims of paper section 2 / Table 1 (R0, tau, tau1, phi_a, gdot*/gdot, Pe)
and N3 (the paper's protocol as a named setting); part of ``make quick`` and ``make stability``.

Each value is the one the simulations use or compute, not the paper's number read
back: tau, gdot*/gdot, phi_a and the Peclet number are computed from the SI inputs
of Table 1 (:data:`sdrepro.parameters.TABLE1`); R0 is the layer spacing of the
N = 25 cell the runs are built in (h_cell / 5, :func:`sdrepro.runs.paper_scene`),
tau1 and gdot1* the overlap repulsion the disordered runs switch on, and N3 the
``paper`` fidelity level of :data:`sdrepro.runs.FIDELITY`. Takes a second.

Outputs (``--results DIR`` / ``parameters``, or ``--out``): ``verdicts.json``. Exit
status 1 when a claim misses.
"""
from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: small matrices, busy cores
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

from sdrepro import runs as rs  # noqa: E402
from sdrepro.parameters import TABLE1, paper_values  # noqa: E402
from sdrepro.paths import figure_dir  # noqa: E402
from sdrepro.scene import Scene  # noqa: E402
from sdrepro.validation import VerdictTable, judge, load_claims, load_deviations, load_rules  # noqa: E402


def verdicts() -> VerdictTable:
    claims, deviations = load_claims(), load_deviations()
    kw = dict(claims=claims, deviations=deviations)
    pv = paper_values()
    ordered = Scene.from_dict(rs.paper_scene(10.0, "paper"))
    disordered = rs.paper_scene(12.0, "paper")
    rep = disordered["effects"]["overlap_repulsion"]
    g_c = float(load_rules()["evaluators"]["peclet_shear_rate"].value)  # [1/s]
    paper = rs.FIDELITY["paper"]
    n3 = {"integrator_ordered": dict(paper.integrator_ordered),
          "integrator_disordered": dict(paper.integrator_disordered), "t_inv": paper.t_inv,
          "T_s_ordered": paper.duration_ordered, "T_s_disordered": paper.duration_disordered}
    # section 3, opening paragraph: AB4, dt = 1e-3 ordered, 7.8125e-6 disordered, T_inv = 0.1,
    # T_s = 500 ordered, "about 100-150" disordered
    n3_ok = (n3["integrator_ordered"] == {"name": "ab4", "dt": 1e-3}
             and n3["integrator_disordered"] == {"name": "ab4", "dt": 7.8125e-6}
             and n3["t_inv"] == 0.1 and n3["T_s_ordered"] == 500.0
             and 100.0 <= n3["T_s_disordered"] <= 150.0)
    table = VerdictTable("parameters", [
        judge("tau", TABLE1.tau, reason=f"a kappa from Table 1 (a = {TABLE1.radius:g} m, 1/kappa = "
              f"{TABLE1.debye_length:g} m); the runs use the paper's "
              f"{ordered.electrostatic.tau:g}", **kw),
        judge("gdot_star_per_gdot", TABLE1.gdot_star_per_gdot,
              reason="6 pi eta_s a^2 / (2 pi eps eps0 psi0^2) [s] from Table 1", **kw),
        judge("phi_a", TABLE1.phi_a, reason=f"3 sqrt(3)/4 phi_v, phi_v = {TABLE1.phi_v:g}; the runs "
              f"use {ordered.particles.phi_a:g}", **kw),
        judge("R0", ordered.cell_size / math.isqrt(ordered.particles.n),
              reason=f"h_cell / sqrt(N) of the N = {ordered.particles.n} cell of the runs; "
                     f"(pi/phi_a)^(1/2) = {pv.R0:.6f}", **kw),
        judge("peclet_critical", TABLE1.peclet(g_c),
              reason=f"6 pi eta_s a^3 gdot / kT at gdot = {g_c:g} 1/s, T = {TABLE1.temperature:g} K "
                     "(assumed; not in the paper)", **kw),
        judge("tau1", rep, passed=rep == {"tau1": 1e6, "gdot1_star": 1.0},
              reason="the overlap repulsion of the disordered runs (paper section 2: tau1 = 10^6, "
                     "gdot1* = 1)", **kw),
        judge("N3_protocol", n3, passed=n3_ok,
              reason="the 'paper' fidelity level vs section 3's opening paragraph", **kw),
    ], meta={"fidelity": "n/a", "wall_s_total_runs": 0.0})
    return table


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="parameters.py", description=__doc__.splitlines()[0])
    p.add_argument("--results", default=None, help="results root (default: sdrepro.paths)")
    p.add_argument("--out", default=None, help="this target's folder (overrides --results)")
    args = p.parse_args(argv)
    out = Path(args.out).resolve() if args.out else figure_dir("parameters", "standard", args.results)
    table = verdicts()
    return table.finish(out)


if __name__ == "__main__":
    sys.exit(main())
