"""``python -m sdrepro floquet``: Floquet exponents of layered states (beyond the paper).

Usage::

    python -m sdrepro floquet --n 25 --rates 10,20,100 [--base lattice|layered|layered:RUN]
        [--dt 1e-3] [--t-inv 0.1] [--eps 1e-7] [--periods 30] [--json]

Prints the leading in-layer exponent per rate [1/strain], its along-layer
sector and the zero crossing (:func:`sdrepro.floquet.floquet_summary`);
``--json`` prints the whole summary. Exit codes: 0 success, 2 bad input (the
message names the option).
"""
from __future__ import annotations

import argparse
import math
import sys


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="sdrepro floquet",
                                description="Floquet exponents of layered states with the full SD model")
    p.add_argument("--n", type=int, required=True, help="particles (a perfect square >= 16)")
    p.add_argument("--rates", required=True, help="comma-separated shear rates [1/s]")
    p.add_argument("--base", default="lattice", help="lattice, layered or layered:RUN (a run directory)")
    p.add_argument("--dt", type=float, default=1e-3, help="AB4 step [strain] (paper: 1e-3)")
    p.add_argument("--t-inv", type=float, default=0.1, help="far-field refresh [strain] (paper: 0.1)")
    p.add_argument("--eps", type=float, default=1e-7, help="finite-difference step [a]")
    p.add_argument("--periods", type=int, default=30, help="FTLE periods, layered base (>= 30)")
    p.add_argument("--json", action="store_true", help="print the full summary as JSON")
    return p


def _bad(message: str) -> int:
    print(f"sdrepro floquet: {message}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    """Entry point (``sdrepro.__main__`` routes ``floquet`` here)."""
    args = _parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    try:
        rates = [float(v) for v in args.rates.split(",") if v.strip()]
    except ValueError:
        return _bad(f"--rates: comma-separated numbers [1/s] expected, got {args.rates!r}")
    if not rates or any(not (r > 0 and math.isfinite(r)) for r in rates):
        return _bad(f"--rates: positive finite shear rates [1/s] expected, got {args.rates!r}")
    if args.n < 16 or math.isqrt(args.n) ** 2 != args.n:
        return _bad(f"--n: a perfect square >= 16 is needed (the 4 a lubrication cutoff must fit "
                    f"half the cell), got {args.n}")
    if args.periods < 30 and args.base.startswith("layered"):
        return _bad(f"--periods: at least 30 renormalisation periods, got {args.periods}")
    if not (args.dt > 0 and args.t_inv > 0 and args.eps > 0):
        return _bad("--dt, --t-inv and --eps must be > 0")
    from sdrepro import floquet as fq
    from sdrepro.cli_stability import dumps

    try:
        fq.parse_base(args.base)
        summary = fq.floquet_summary(args.n, rates, args.base, dt=args.dt, t_inv=args.t_inv,
                                     eps=args.eps, periods=args.periods,
                                     progress=None if args.json else print)
    except (ValueError, FileNotFoundError) as exc:
        return _bad(str(exc))
    if args.json:
        print(dumps(summary))
    else:
        c = summary["critical_rate"]
        print(f"critical rate (zero crossing of the leading in-layer exponent): "
              f"{c['rate']:.4g} 1/s ({c['status']})" if c["rate"] == c["rate"] else
              f"critical rate: none in the given rates ({c['status']})")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
