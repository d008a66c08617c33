"""``sdrepro run`` and ``sdrepro validate``: argument parsing, the run driver's call, exit codes.

Usage::

    sdrepro run SCENE.toml --out DIR [--set key=value ...] [--resume] [--quiet] [--force]
    sdrepro validate SCENE.toml [--set key=value ...]

Exit codes: 0 success; 1 the run was interrupted or failed in a way a resume
can help (a resumable checkpoint is left in DIR); 2 bad input (the message
names the field and the fix; no output that looks complete is left behind),
including a scene the engine cannot run (refused before any step, every
problem at once) and a non-SPD resistance during the run (its likely cause is
named: a resume would repeat it bitwise).

The run itself (segments, checkpoints, outputs, resume) is
:func:`sdrepro.driver.run_scene`; this module only maps its exceptions to
exit codes and messages.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from sdrepro import driver
from sdrepro import io as sio
from sdrepro.scene import Scene, SceneError, load_scene, parse_overrides

__all__ = ["main_run", "main_validate", "describe", "describe_cost"]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = driver.EXIT_OK, driver.EXIT_FAILED, driver.EXIT_BAD_INPUT


class _ArgumentParser(argparse.ArgumentParser):
    """argparse that raises instead of exiting, so the exit code stays ours."""

    def error(self, message):
        raise SceneError("command line", message, f"see: {self.prog} --help")


def _err(prog: str, message: str) -> None:
    print(f"{prog}: error: {message}", file=sys.stderr)


def _run_parser() -> argparse.ArgumentParser:
    p = _ArgumentParser(prog="sdrepro run", description="Run a scene and write its outputs.")
    p.add_argument("scene", help="scene TOML file (see scenes/)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene field, dotted (e.g. --set integrator.dt=5e-4)")
    p.add_argument("--resume", action="store_true", help="continue from DIR/checkpoint.npz")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--force", action="store_true", help="overwrite an existing run in DIR")
    return p


def main_run(argv: list[str] | None = None) -> int:
    """``sdrepro run``; returns the exit code (0 ok, 1 failed/interrupted, 2 bad input)."""
    prog = "sdrepro run"
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        _run_parser().print_help()
        return EXIT_OK
    try:
        args = _run_parser().parse_args(argv)
        scene = load_scene(args.scene, parse_overrides(args.set))
    except SceneError as exc:
        _err(prog, str(exc))
        return EXIT_BAD_INPUT
    if scene.equilibration >= scene.duration and not args.quiet:
        print(f"{prog}: warning: equilibration T_e = {scene.equilibration:g} >= duration = "
              f"{scene.duration:g}: summary.json will have no eta average (--set equilibration=0)",
              file=sys.stderr)
    out = Path(args.out)
    try:
        summary = driver.run_scene(scene, out, resume=args.resume, force=args.force,
                                   progress=not args.quiet, command=["sdrepro", "run", *argv])
    except (SceneError, sio.CheckpointError) as exc:
        _err(prog, str(exc))
        return EXIT_BAD_INPUT
    except driver.RunInterrupted as exc:
        again = " ".join(["sdrepro run", str(args.scene), "--out", str(out), "--resume"]
                         + [f"--set {s}" for s in args.set])
        _err(prog, f"{exc}; resume with: {again}")
        return exc.exit_code
    except driver.RunError as exc:
        _err(prog, str(exc))
        return exc.exit_code
    if not args.quiet:
        print(f"{scene.name}: eta_mean = {summary['eta_mean']}, +- {summary['eta_std_error']}, "
              f"min_gap = {summary['min_gap']}, steps = {summary['steps']}, "
              f"wall = {summary['wall_s']:.1f} s -> {out}")
    return EXIT_OK


def _validate_parser() -> argparse.ArgumentParser:
    p = _ArgumentParser(prog="sdrepro validate",
                        description="Check a scene (and its initial state) without running it.")
    p.add_argument("scene", help="scene TOML file")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a scene field")
    return p


def describe(scene: Scene, min_gap: float) -> str:
    """A short human-readable account of what a scene computes."""
    f = scene.flow
    effects = [name for name in ("far_field", "lubrication", "electrostatic", "overlap_repulsion")
               if getattr(scene, name) is not None]
    if scene.stresslets:
        effects.append("stresslets")
    rate = f"{f.shear_rate} 1/s, " if f.shear_rate is not None else ""
    i = scene.integrator
    lines = [
        f"scene {scene.name!r}: OK",
        f"  particles: N = {scene.particles.n}, phi_a = {scene.particles.phi_a}, "
        f"init = {scene.particles.init}, "
        f"cell h = {scene.cell_size:.6g} a, initial min gap = {min_gap:.4g} a",
        f"  flow: {rate}gdot* = {f.gdot_star:.6g}",
        f"  effects: {', '.join(effects)}",
        f"  integrator: {i.name}, dt = {i.dt:g}"
        + (" (fixed steps)" if i.name in driver.FIXED_STEP_INTEGRATORS
           else f" in [{i.dt_min:g}, {i.dt_max:g}]"),
        f"  duration {scene.duration:g}, T_e {scene.equilibration:g}, "
        f"samples every {scene.sample_every:g}, checkpoints every {scene.checkpoint_every:g}; "
        f"observers: {', '.join(scene.observers) or 'none'}",
    ]
    return "\n".join(lines)


def describe_cost(cost: driver.Cost) -> str:
    """The estimated cost of a run (:func:`sdrepro.driver.estimate_cost`), as printed by validate."""
    steps = f"{cost.steps:d}" if cost.steps_exact else f">= {cost.steps:d} (duration / dt_max)"
    if cost.step_s is None:
        time = "time per step: no benchmark model without far field"
    else:
        time = (f"time per step ~{cost.step_s * 1e6:.3g} us, {cost.far_builds:d} far-field "
                f"rebuilds, wall ~{_duration(cost.wall_s)}"
                + ("" if cost.steps_exact else " or more"))
    mem = "; ".join(f"{k}: {driver.gib(v)}" for k, v in cost.memory_parts.items())
    return "\n".join([
        "  estimated cost (a model, not a measurement; sdrepro/driver.py):",
        f"    steps {steps}; {time}",
        f"    memory ~{driver.gib(cost.memory_bytes)} of arrays ({mem}), "
        f"beside the interpreter and compiled kernels",
    ])


def _duration(seconds: float) -> str:
    if seconds < 120:
        return f"{seconds:.3g} s"
    if seconds < 7200:
        return f"{seconds / 60:.3g} min"
    return f"{seconds / 3600:.3g} h"


def main_validate(argv: list[str] | None = None) -> int:
    """``sdrepro validate``: 0 if the scene and its initial state are valid, 2 otherwise."""
    prog = "sdrepro validate"
    argv = list(sys.argv[1:] if argv is None else argv)
    if any(a in ("-h", "--help") for a in argv):
        _validate_parser().print_help()
        return EXIT_OK
    try:
        args = _validate_parser().parse_args(argv)
        scene = load_scene(args.scene, parse_overrides(args.set))
        state = driver.preflight(scene)
        from sdrepro.observers import surface_gaps

        gaps = surface_gaps(state.positions, scene.box, float(state.strain))
        min_gap = float(gaps.min()) if gaps.size else math.inf
    except SceneError as exc:
        _err(prog, str(exc))
        return EXIT_BAD_INPUT
    print(describe(scene, min_gap))
    print(describe_cost(driver.estimate_cost(scene)))
    return EXIT_OK
