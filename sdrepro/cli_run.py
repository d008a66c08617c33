"""``sdrepro run`` and ``sdrepro validate``: run a scene, write its outputs, checkpoint, resume.

Usage::

    sdrepro run SCENE.toml --out DIR [--set key=value ...] [--resume] [--quiet] [--force]
    sdrepro validate SCENE.toml [--set key=value ...]

Exit codes: 0 success; 1 the run failed or was interrupted (a resumable
checkpoint is left in DIR); 2 bad input (the message names the field and the
fix; no output that looks complete is left behind).

The run advances in segments that end at the checkpoint strains
``k * checkpoint_every`` (and at the end strain); after each segment the full
engine state and the observer buffers are saved atomically to
``DIR/checkpoint.npz`` and the partial trajectory / time series are
rewritten. ``summary.json`` is written only when the run reaches its
duration. The run covers ``duration`` strain units from the strain of its
initial state (0, except for a continuation of another run, which the engine
starts at that run's final strain modulo the Lees-Edwards period), and T_e
(``equilibration``) counts from there too. A resumed run (``--resume``) starts
from the checkpoint and goes
through the same segments as an uninterrupted one, so it gives the same
result bitwise. Ctrl-C (or SIGTERM) stops the run and leaves the last
checkpoint (at worst the one written at the start) for ``--resume``; a
SIGKILL loses at most the segment in progress.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import math
import signal
import sys
import time
from pathlib import Path

import numpy as np

from sdrepro import gsd_io, io as sio
from sdrepro.observers import build_observers
from sdrepro.scene import Scene, SceneError, check_no_overlap, load_scene, parse_overrides

__all__ = ["main_run", "main_validate", "checkpoint_strains", "RunDriver"]

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT = 0, 1, 2

#: Strains closer than this (relative to the checkpoint interval) count as equal.
_STRAIN_EPS = 1e-9


def _engine_module():
    """The engine (imported lazily; tests substitute a stand-in here)."""
    from sdrepro import engine

    return engine


class _ArgumentParser(argparse.ArgumentParser):
    """argparse that raises instead of exiting, so the exit code stays ours."""

    def error(self, message):
        raise SceneError("command line", message, f"see: {self.prog} --help")


def _err(prog: str, message: str) -> None:
    print(f"{prog}: error: {message}", file=sys.stderr)


def checkpoint_strains(start: float, duration: float, every: float) -> list[float]:
    """Segment ends after ``start``: multiples of ``every`` below ``duration``, then ``duration``.

    Computed as ``k * every`` (not by repeated addition) so an uninterrupted
    and a resumed run use the same floating-point strains.
    """
    eps = _STRAIN_EPS * every
    k = math.floor(start / every + _STRAIN_EPS) + 1
    out = []
    while k * every < duration - eps:
        out.append(k * every)
        k += 1
    if duration > start + eps:
        out.append(float(duration))
    return out


def _rng_for(scene: Scene) -> np.random.Generator:
    seed = scene.particles.seed
    return np.random.default_rng(0 if seed is None else seed)


#: Deepest overlap [a] accepted in the initial state of a continuation (``particles.init =
#: "run"``): a run's final state, not user input (module comment in :func:`build_initial_state`).
RUN_OVERLAP_TOL = 1e-3


def build_initial_state(scene: Scene):
    """Initial engine state, checked for overlaps (``SceneError`` naming ``particles.*``)."""
    engine = _engine_module()
    try:
        state = engine.initial_state(scene, _rng_for(scene))
    except SceneError:
        raise
    except (ValueError, OSError) as exc:  # the engine names the field in its message
        field, _, problem = str(exc).partition(": ")
        if not problem or " " in field:
            field, problem = "particles", str(exc)
        raise SceneError(field, problem, "fix the [particles] table of the scene") from None
    positions = np.asarray(state.positions)
    if positions.shape != (scene.particles.n, 2):
        raise SceneError("particles.n", f"the initial state has {positions.shape[0]} particles, "
                         f"the scene {scene.particles.n}", "make particles.n match the source")
    # A continuation (init = "run") starts from the engine's own final state, which may hold
    # the tiny overlaps a run tolerates (floored at MIN_GAP and counted; with the overlap
    # repulsion of eq. 6 gaps of -1e-7 .. -1e-5 a occur): accepted down to -RUN_OVERLAP_TOL.
    tol = RUN_OVERLAP_TOL if scene.particles.init == "run" else 0.0
    check_no_overlap(positions, scene.box, float(state.strain),
                     field_name=f"particles.init ({scene.particles.init})", tol=tol)
    return state


class RunDriver:
    """Advances a simulation segment by segment, checkpointing and writing outputs.

    Args:
        scene: the validated scene.
        out: output directory (created).
        state: the engine state to start from.
        observers: observers from :func:`sdrepro.observers.build_observers`
            (with restored buffers when resuming).
        extra: bookkeeping carried across resumes (``wall_s``, ``segments``, ``started``).
        quiet: no progress bar.
    """

    def __init__(self, scene: Scene, out: Path, state, observers, extra: dict | None = None,
                 quiet=False):
        self.scene = scene
        self.out = Path(out)
        self.state = state
        self.observers = observers
        self.extra = dict(extra or {})
        self.extra.setdefault("wall_s", 0.0)
        self.extra.setdefault("started", _dt.datetime.now(_dt.timezone.utc).isoformat())
        self.extra.setdefault("start_strain", float(state.strain))
        #: the strain at which the run ends: initial strain + duration
        self.end_strain = float(self.extra["start_strain"]) + scene.duration
        self.extra.setdefault("resumes", 0)
        self.quiet = quiet
        self._t0 = time.perf_counter()
        self._wall_before = float(self.extra["wall_s"])
        self._bar = None
        self._last_postfix = 0.0

    # -- bookkeeping ---------------------------------------------------------

    def wall_s(self) -> float:
        return self._wall_before + (time.perf_counter() - self._t0)

    def _columns(self) -> dict[str, np.ndarray]:
        cols: dict[str, np.ndarray] = {}
        for obs in self.observers:
            cols.update(obs.series())
        return cols

    def save_checkpoint(self) -> None:
        self.extra["wall_s"] = self.wall_s()
        sio.save_checkpoint(self.out / sio.OUTPUT_FILES["checkpoint"], scene=self.scene,
                            state=self.state, observers=self.observers, extra=self.extra)

    def write_outputs(self, *, complete: bool, error: str | None = None) -> dict | None:
        """Trajectory, time series and metadata; the summary too when ``complete``."""
        cols = self._columns()
        t = cols.get("strain", np.zeros(0))
        arrays = {}
        for obs in self.observers:
            arrays.update(obs.stacked())
        if "eta" in cols:
            arrays["eta"] = cols["eta"]
        h = self.scene.cell_size
        # Lees-Edwards offset of the layer at +h, in [-h/2, h/2) (REFERENCE.md section 6)
        offsets = (t * h + h / 2.0) % h - h / 2.0
        sio.write_trajectory(self.out / sio.OUTPUT_FILES["trajectory"], t, arrays, (h, h), offsets)
        gsd_io.append(self.out / sio.OUTPUT_FILES["gsd"], t, arrays, cols, (h, h), offsets)
        sio.write_timeseries_csv(self.out / sio.OUTPUT_FILES["timeseries"], cols)
        steps = int(getattr(self.state, "step", 0))
        meta = {
            **sio.schema_record("metadata"),
            "scene": self.scene.to_dict(),
            "scene_hash": self.scene.hash(),
            "seed": self.scene.particles.seed,
            "git_revision": sio.git_revision(),
            "versions": sio.package_versions(),
            "started": self.extra["started"],
            "updated": _dt.datetime.now(_dt.timezone.utc).isoformat(),
            "wall_s": self.wall_s(),
            "steps": steps,
            "final_strain": float(self.state.strain),
            "samples": int(t.size),
            "resumes": int(self.extra.get("resumes", 0)),
            "complete": bool(complete),
            "error": error,
            "command": self.extra.get("command"),
        }
        for key in ("n_evals", "n_rejected", "n_forced", "n_far_field_builds"):
            if hasattr(self.state, key):
                meta[key] = int(getattr(self.state, key))
        sio.write_json(self.out / sio.OUTPUT_FILES["metadata"], meta)
        if not complete:
            return None
        start = float(self.extra["start_strain"])
        summary = sio.make_summary(t, cols, equilibration=start + self.scene.equilibration,
                                   steps=steps, wall_s=self.wall_s(), complete=True)
        summary["equilibration"] = self.scene.equilibration
        summary["start_strain"] = start
        summary["scene"] = self.scene.name
        sio.write_json(self.out / sio.OUTPUT_FILES["summary"], summary)
        return summary

    # -- progress ------------------------------------------------------------

    def _latest(self, column: str):
        for obs in self.observers:
            if column in obs.columns and len(obs):
                return obs._buffers[column][-1]
        return None

    def _progress(self, *args, **kwargs) -> None:
        """Progress callback for the engine: accepts a state (``.strain``) or a strain."""
        if self._bar is None:
            return
        strain = kwargs.get("strain")
        if strain is None and args:
            strain = getattr(args[0], "strain", args[0])
        try:
            strain = float(strain)
        except (TypeError, ValueError):
            return
        self._bar.n = min(strain, self.end_strain)
        now = time.perf_counter()
        if now - self._last_postfix > 0.5:
            self._last_postfix = now
            post = {}
            info = args[0] if args else None
            eta, gap = self._latest("eta"), self._latest("min_gap")
            if eta is None:
                eta = _finite_or_none(getattr(info, "eta", None))
            if gap is None:
                gap = _finite_or_none(getattr(info, "min_gap", None))
            if eta is not None:
                post["eta"] = f"{eta:.3g}"
            if gap is not None:
                post["min_gap"] = f"{gap:.2e}"
            self._bar.set_postfix(post, refresh=False)
            self._bar.refresh()

    # -- the run ---------------------------------------------------------------

    def run(self) -> dict:
        """Run to ``start_strain + scene.duration``; returns the summary dict."""
        engine = _engine_module()
        self.out.mkdir(parents=True, exist_ok=True)
        if not self.quiet:
            from tqdm import tqdm

            self._bar = tqdm(total=self.end_strain, initial=float(self.state.strain),
                             unit="strain", desc=self.scene.name, dynamic_ncols=True,
                             bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:g} "
                                        "[{elapsed}<{remaining}{postfix}]")
        try:
            self.save_checkpoint()  # a resumable point exists from the very start
            sim = engine.Simulation(self.scene, self.state)
            for target in checkpoint_strains(float(self.state.strain), self.end_strain,
                                             self.scene.checkpoint_every):
                sim.run(until_strain=target, observers=self.observers, checkpoint_cb=None,
                        progress_cb=self._progress)
                self.state = sim.state
                self._progress(self.state)
                self.save_checkpoint()
                self.write_outputs(complete=False)
            return self.write_outputs(complete=True)
        finally:
            if self._bar is not None:
                self._bar.close()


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
    ckpt = out / sio.OUTPUT_FILES["checkpoint"]
    observers = build_observers(scene.observers)
    extra: dict = {}
    try:
        if out.exists() and not out.is_dir():
            raise SceneError("--out", f"{out} exists and is not a directory",
                             "give a directory path")
        if args.resume:
            state, extra = sio.load_checkpoint(ckpt, scene, observers)
            extra["resumes"] = int(extra.get("resumes", 0)) + 1
            done = float(state.strain) - float(extra.get("start_strain", 0.0))
            if done > scene.duration * (1 + _STRAIN_EPS):
                raise SceneError("duration", f"{scene.duration:g} is below the strain already run, "
                                 f"{done:g}", "resume with a duration >= that strain")
        else:
            existing = [n for n in (sio.OUTPUT_FILES["checkpoint"], sio.OUTPUT_FILES["summary"])
                        if (out / n).exists()]
            if existing and not args.force:
                raise SceneError("--out", f"{out} already holds a run ({', '.join(existing)})",
                                 "add --resume to continue it, --force to overwrite it, "
                                 "or pick a new --out")
            state = build_initial_state(scene)
    except (SceneError, sio.CheckpointError) as exc:
        _err(prog, str(exc))
        return EXIT_BAD_INPUT
    if not args.resume:
        for name in sio.OUTPUT_FILES.values():  # --force: no stale file may outlive the new run
            (out / name).unlink(missing_ok=True)
    extra["command"] = ["sdrepro", "run", *argv]
    driver = RunDriver(scene, out, state, observers, extra, quiet=args.quiet)
    previous = _sigterm_as_interrupt()
    try:
        summary = driver.run()
    except KeyboardInterrupt:
        _safe_partial(driver, "interrupted (Ctrl-C)")
        again = " ".join(["sdrepro run", str(args.scene), "--out", str(out), "--resume"]
                         + [f"--set {s}" for s in args.set])
        at = float(driver.state.strain)
        _err(prog, f"interrupted; the last checkpoint is at strain {at:.6g}; resume with: {again}")
        return EXIT_FAILED
    except Exception as exc:  # noqa: BLE001 - report any engine failure with exit code 1
        _safe_partial(driver, f"{type(exc).__name__}: {exc}")
        _err(prog, f"the run failed at strain {float(driver.state.strain):.6g}: "
                   f"{type(exc).__name__}: {exc}; the last checkpoint is in {out}")
        return EXIT_FAILED
    finally:
        _restore_sigterm(previous)
    if not args.quiet:
        print(f"{scene.name}: eta_mean = {summary['eta_mean']}, +- {summary['eta_std_error']}, "
              f"min_gap = {summary['min_gap']}, steps = {summary['steps']}, "
              f"wall = {summary['wall_s']:.1f} s -> {out}")
    return EXIT_OK


def _sigterm_as_interrupt():
    """Treat SIGTERM like Ctrl-C (a resumable stop); returns the previous handler."""
    def handler(signum, frame):
        raise KeyboardInterrupt

    try:
        return signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not the main thread: leave signals alone
        return None


def _restore_sigterm(previous) -> None:
    if previous is not None:
        signal.signal(signal.SIGTERM, previous)


def _finite_or_none(value):
    return value if isinstance(value, float) and math.isfinite(value) else None


def _safe_partial(driver: RunDriver, error: str) -> None:
    """Write the partial outputs of a stopped run (never the summary); ignore secondary failures."""
    try:
        if driver.out.exists():
            driver.write_outputs(complete=False, error=error)
    except Exception:  # noqa: BLE001 - the primary error is what the user must see
        pass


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
        + (f" (fixed; {math.ceil(scene.duration / i.dt):d} steps)" if i.name != "adaptive"
           else f" in [{i.dt_min:g}, {i.dt_max:g}]"),
        f"  duration {scene.duration:g}, T_e {scene.equilibration:g}, "
        f"samples every {scene.sample_every:g}, checkpoints every {scene.checkpoint_every:g}; "
        f"observers: {', '.join(scene.observers) or 'none'}",
    ]
    return "\n".join(lines)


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
        state = build_initial_state(scene)
        from sdrepro.observers import surface_gaps

        gaps = surface_gaps(state.positions, scene.box, float(state.strain))
        min_gap = float(gaps.min()) if gaps.size else math.inf
    except SceneError as exc:
        _err(prog, str(exc))
        return EXIT_BAD_INPUT
    print(describe(scene, min_gap))
    return EXIT_OK
