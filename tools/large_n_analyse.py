"""The large-N protocol's analysis of a stored supercritical run (issue 17 item 5).

``sdrepro.protocols.large_n.analyse`` (onset, the layers' breakup with eta-bar after it, the
followed pair and its growth fit) on a run directory made elsewhere, e.g. by an earlier
commit's ``make large-n`` whose store layout this one does not reuse. eta_0 is the ordered
start's mean eta (``onset.ordered_eta``), read from ``--start``.

Run: .venv/bin/python tools/large_n_analyse.py RUN_DIR --start START_DIR [--json OUT]
"""
import argparse
import json
import math
import sys

from sdrepro.io import atomic_write_text
from sdrepro.protocols import large_n, onset as po


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="the supercritical run's directory")
    ap.add_argument("--start", required=True, help="the ordered start's run directory (eta_0)")
    ap.add_argument("--json", default=None, help="write the result (without the series) here")
    a = ap.parse_args(argv)
    run = po.load_run(a.run)
    eta0 = po.ordered_eta(po.load_run(a.start))
    n = run.traj.positions.shape[1]
    if math.isqrt(n) ** 2 != n:
        sys.exit(f"run: {n} particles is not a square number (the breakup needs sqrt(N) layers)")
    res = large_n.analyse(run, eta0, n)
    out = {k: v for k, v in res.items() if k not in ("t", "delta_y")}
    out.update(run=str(a.run), n=n, eta0=eta0, strain=float(run.traj.t[-1]), engine_wall_s=run.wall_s)
    text = json.dumps(out, indent=1, default=str)
    print(text)
    if a.json:
        atomic_write_text(a.json, text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
