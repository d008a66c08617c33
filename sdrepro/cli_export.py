"""``sdrepro export RUN --gsd``: convert an existing run folder to a GSD trajectory.

Usage::

    sdrepro export RUN --gsd [--out FILE.gsd]

Reads ``RUN/trajectory.npz`` (positions, velocities, omega, offsets) and
``RUN/timeseries.csv`` (eta, min_gap, ... as logged quantities) and writes
``RUN/trajectory.gsd`` (or ``FILE.gsd``) in the layout of
:mod:`sdrepro.gsd_io`; a file that is already up to date is left as it is,
one with missing frames gets them appended, any other is rebuilt.
Runs written before the GSD writer existed convert the same way.

Exit codes: 0 written; 2 bad input (no such run folder, no positions, no
format chosen; the message names the argument and the fix).
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["main"]

EXIT_OK, EXIT_BAD_INPUT = 0, 2


class _ArgumentParser(argparse.ArgumentParser):
    def error(self, message):
        raise ValueError(f"command line: {message}; see: {self.prog} --help")


def _parser() -> argparse.ArgumentParser:
    p = _ArgumentParser(prog="sdrepro export",
                        description="Convert a run folder to a format read by other tools.")
    p.add_argument("run", metavar="RUN", help="the --out directory of an sdrepro run")
    p.add_argument("--gsd", action="store_true",
                   help="write a GSD (HOOMD schema) trajectory, read by freud, OVITO, MDAnalysis")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="output file (default RUN/trajectory.gsd)")
    return p


def main(argv: list[str] | None = None) -> int:
    """``sdrepro export``; returns the exit code."""
    prog = "sdrepro export"
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        _parser().print_help()
        return EXIT_OK
    try:
        args = _parser().parse_args(argv)
        if not args.gsd:
            raise ValueError("format: none chosen; add --gsd")
        run = Path(args.run)
        if not run.is_dir():
            raise ValueError(f"RUN: {run} is not a directory; give the --out directory of a run")
        from sdrepro import gsd_io

        path, frames = gsd_io.export_run(run, args.out)
    except ValueError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(f"{path}: {frames} frames")
    return EXIT_OK
