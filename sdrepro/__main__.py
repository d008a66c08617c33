"""Command-line entry point: ``python -m sdrepro <command> ...`` (also ``sdrepro``).

Commands are dispatched to the module that owns them, imported lazily so that
``sdrepro stability`` does not pay for the engine's imports and vice versa.
Exit codes: 0 success, 1 a claim or run failed, 2 bad input (names the field).
"""
from __future__ import annotations

import importlib
import os
import sys

# One BLAS thread unless the user says otherwise: SD matrices here are small
# (6N <= 600) and threaded BLAS is several times slower for them on few cores.
# Must happen before numpy is imported by the command's module.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

#: command -> (module, function, one-line help)
COMMANDS = {
    "run": ("sdrepro.cli_run", "main_run", "run a scene: sdrepro run SCENE.toml --out DIR [--set k=v ...] [--resume]"),
    "validate": ("sdrepro.cli_run", "main_validate", "check a scene without running it"),
    "stability": ("sdrepro.cli_stability", "main", "linear stability of a sliding layer (paper 3.3); 'stability map' for gdot_c*(tau, phi_a)"),
    "export": ("sdrepro.cli_export", "main", "convert a run folder: sdrepro export RUN --gsd [--out FILE.gsd]"),
    "floquet": ("sdrepro.cli_floquet", "main", "Floquet exponents of layered states with the full SD model: floquet --n N --rates R1,R2 [--base lattice|layered[:RUN]] [--json]"),
}


def _usage() -> str:
    lines = ["usage: sdrepro <command> [options]   (also: python -m sdrepro <command> ...)",
             "       sdrepro --version", "", "commands:"]
    lines += [f"  {name:10s} {info[2]}" for name, info in COMMANDS.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    if argv[0] in ("-V", "--version"):
        from sdrepro import __version__

        print(f"sdrepro {__version__}")
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"sdrepro: unknown command {name!r}\n\n{_usage()}", file=sys.stderr)
        return 2
    module_name, func_name, _ = COMMANDS[name]
    func = getattr(importlib.import_module(module_name), func_name)
    return int(func(rest) or 0)


if __name__ == "__main__":
    sys.exit(main())
