"""``sdrepro run`` / ``sdrepro validate``: outputs, exit codes, Ctrl-C, kill and resume.

Most tests drive the CLI with a small stand-in engine defined here (same
interface as ``sdrepro.engine``: ``initial_state(scene, rng)``,
``Simulation(scene, state).run(until_strain, observers, checkpoint_cb,
progress_cb)`` with ``.state``). Its dynamics are deliberately sensitive: a
soft pair repulsion, a two-step Adams-Bashforth history, a shortened step that
restarts the history, and a random kick from a generator kept in the state, so
any state the checkpoint failed to carry shows up as a bitwise difference.
The end-to-end tests at the bottom use the real engine.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import FakeKin
from sdrepro import cli_run, driver
from sdrepro import io as sio
from sdrepro.scene import load_scene

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent


# --- a stand-in engine ----------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class StandInState:
    positions: np.ndarray
    strain: float = 0.0
    step: int = 0
    history: tuple = ()
    rng: np.random.Generator | None = None
    next_sample: int = 0
    dt: float = math.nan
    n_forced: int = 0


class StandInEngine:
    """Module-like namespace: ``initial_state`` and ``Simulation``."""

    interrupt_at: float | None = None  # raise KeyboardInterrupt when a step passes this strain
    fail_at: float | None = None  # raise RuntimeError there
    collapse_at: float | None = None  # past this strain, put particle 1 0.01 a into particle 0
    force_from: float | None = None  # past this strain, count 600 forced steps per step
    sleep_per_step: float = 0.0

    @staticmethod
    def initial_state(scene, rng):
        from sdrepro import io as sdio

        if scene.particles.init == "file":
            x = sdio.load_positions(scene.particles.path, n=scene.particles.n)
        else:
            m = math.isqrt(scene.particles.n)
            s = scene.cell_size / m
            g = (np.arange(m) + 0.5) * s
            xx, yy = np.meshgrid(g, g)
            x = np.column_stack([xx.ravel(), yy.ravel()])
            x = x + 0.05 * rng.standard_normal(x.shape)
        return StandInState(positions=x, rng=np.random.default_rng(rng.integers(2**63)))

    class Simulation:
        def __init__(self, scene, state, solver="direct"):
            self.scene, self.state = scene, state

        def velocities(self, x, t):
            box = self.scene.box
            n = len(x)
            i, j = np.triu_indices(n, 1)
            dr = box.minimum_image(x[j] - x[i], t)
            r = np.hypot(dr[:, 0], dr[:, 1])
            f = (np.exp(-(r - 2.0)) / r)[:, None] * dr
            u = np.zeros_like(x)
            np.add.at(u, j, f)
            np.add.at(u, i, -f)
            u[:, 0] += x[:, 1]
            return u, float(np.sum(f[:, 0] * dr[:, 1]))

        def step(self, dt):
            st = self.state
            u, _ = self.velocities(st.positions, st.strain)
            if st.history and st.history[0] == dt:
                x = st.positions + dt * (1.5 * u - 0.5 * st.history[1])
            else:  # (re)start with Euler
                x = st.positions + dt * u
            rng = np.random.Generator(type(st.rng.bit_generator)())
            rng.bit_generator.state = st.rng.bit_generator.state
            x = x + 1e-6 * rng.standard_normal(x.shape)
            t = st.strain + dt
            x = self.scene.box.wrap(x, t)
            hist = (dt, u) if dt == self.scene.integrator.dt else ()
            self.state = dataclasses.replace(st, positions=x, strain=t, step=st.step + 1,
                                             history=hist,
                                             rng=rng, dt=dt)

        def run(self, until_strain, observers=(), checkpoint_cb=None, progress_cb=None):
            se, dt0 = self.scene.sample_every, self.scene.integrator.dt
            tol = 1e-9 * dt0
            while True:
                st = self.state
                t_sample = st.next_sample * se
                if st.strain >= t_sample - tol and t_sample <= until_strain + tol:
                    u, vir = self.velocities(st.positions, st.strain)
                    kin = FakeKin(u, -0.5 + 0 * u[:, 0], 0.1 * float(np.mean(u[:, 1] ** 2)), vir)
                    for ob in observers:
                        ob.sample(self.scene, st, kin)
                    self.state = st = dataclasses.replace(st, next_sample=st.next_sample + 1)
                    if progress_cb is not None:
                        progress_cb(st)
                if st.strain >= until_strain - tol:
                    return self.state
                target = min(until_strain, st.next_sample * se)
                dt = min(dt0, target - st.strain)
                stop = StandInEngine.interrupt_at
                if stop is not None and st.strain + dt > stop:
                    StandInEngine.interrupt_at = None
                    raise KeyboardInterrupt
                if StandInEngine.fail_at is not None and st.strain + dt > StandInEngine.fail_at:
                    raise RuntimeError("resistance matrix lost positive definiteness (stand-in)")
                if StandInEngine.sleep_per_step:
                    time.sleep(StandInEngine.sleep_per_step)
                self.step(dt)
                if StandInEngine.force_from is not None and self.state.strain > StandInEngine.force_from:
                    self.state = dataclasses.replace(self.state, n_forced=self.state.n_forced + 600)
                if StandInEngine.collapse_at is not None and self.state.strain > StandInEngine.collapse_at:
                    x = self.state.positions.copy()
                    x[1] = x[0] + np.array([1.99, 0.0])
                    self.state = dataclasses.replace(self.state, positions=x)
                if abs(self.state.strain - target) <= tol:
                    self.state = dataclasses.replace(self.state, strain=float(target))


def install_stand_in(monkeypatch=None):
    """Route the run driver to the stand-in engine and trust its state class in checkpoints."""
    trusted = sio.TRUSTED_MODULES + (StandInState.__module__.split(".")[0],)
    if monkeypatch is None:  # subprocess use
        driver._engine_module = lambda: StandInEngine
        sio.TRUSTED_MODULES = trusted
        return
    monkeypatch.setattr(driver, "_engine_module", lambda: StandInEngine)
    monkeypatch.setattr(sio, "TRUSTED_MODULES", trusted)
    monkeypatch.setattr(StandInEngine, "interrupt_at", None)
    monkeypatch.setattr(StandInEngine, "fail_at", None)
    monkeypatch.setattr(StandInEngine, "collapse_at", None)
    monkeypatch.setattr(StandInEngine, "force_from", None)
    monkeypatch.setattr(StandInEngine, "sleep_per_step", 0.0)


SCENE = """\
name = "cli"
duration = 1.0
sample_every = 0.05
checkpoint_every = 0.25
observers = ["positions", "velocities", "viscosity", "gaps", "steps"]

[particles]
n = 9
phi_a = 0.3
init = "lattice"

[flow]
gdot_star = 2.0

[effects.lubrication]
form = "exact"
cutoff = 3.0

[integrator]
name = "ab4"
dt = 0.01
"""


@pytest.fixture
def scene_file(tmp_path):
    f = tmp_path / "scene.toml"
    f.write_text(SCENE)
    return f


def run(argv):
    return cli_run.main_run([str(a) for a in argv])


def outputs(d: Path) -> dict:
    with np.load(d / "trajectory.npz") as z:
        traj = {k: z[k] for k in z.files}
    return {"traj": traj, "csv": (d / "timeseries.csv").read_text()}


def assert_same_run(a: Path, b: Path):
    oa, ob = outputs(a), outputs(b)
    assert oa["csv"] == ob["csv"]
    assert oa["traj"].keys() == ob["traj"].keys()
    for k in oa["traj"]:
        assert oa["traj"][k].tobytes() == ob["traj"][k].tobytes(), k
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (a, b))
    for k in ("eta_mean", "eta_std_error", "min_gap", "overlaps", "steps", "samples"):
        assert sa[k] == sb[k], k


def kill_after_strain(proc, out: Path, strain: float, *, timeout: float, poll: float) -> None:
    """SIGKILL the run in ``proc`` once its ``metadata.json`` reports ``final_strain >= strain``."""
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            meta = out / "metadata.json"
            if meta.exists() and json.loads(meta.read_text())["final_strain"] >= strain:
                break
            assert proc.poll() is None, proc.communicate()
            time.sleep(poll)
        else:
            pytest.fail(f"no checkpoint at strain {strain} within {timeout} s")
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


# --- a complete run ---------------------------------------------------------------------


def test_run_writes_all_outputs(tmp_path, scene_file, monkeypatch, capsys):
    install_stand_in(monkeypatch)
    out = tmp_path / "out"
    assert run([scene_file, "--out", out, "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(sio.OUTPUT_FILES.values())
    summary = json.loads((out / "summary.json").read_text())
    for key in ("eta_mean", "eta_std_error", "min_gap", "overlaps", "steps", "wall_s"):
        assert key in summary
    assert summary["complete"] and summary["steps"] == 100 and summary["samples"] == 21
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["complete"] and meta["steps"] == 100 and meta["scene"]["name"] == "cli"
    assert meta["git_revision"] and meta["versions"]["numpy"] == np.__version__
    assert meta["scene_hash"] == load_scene(scene_file).hash()
    cols = sio.read_timeseries_csv(out / "timeseries.csv")
    assert np.allclose(cols["strain"], np.arange(21) * 0.05, atol=1e-12)
    assert {"eta", "eta_hydro", "eta_interparticle", "min_gap", "n_near_contact", "n_overlap",
            "dt_mean"} <= set(cols)
    assert np.allclose(cols["eta"], 1 + cols["eta_hydro"] + cols["eta_interparticle"], rtol=0,
                       atol=1e-15)
    t = outputs(out)["traj"]
    assert t["positions"].shape == (21, 9, 2) and t["velocities"].shape == (21, 9, 2)
    assert t["omega"].shape == (21, 9) and t["t"].shape == (21,
                                                            ) and tuple(t["box"]) == pytest.approx(
        (math.sqrt(9 * math.pi / 0.3),) * 2)
    # the trajectory is in the layout sdrepro.analysis reads (offsets agree with its own formula)
    h = t["box"][0]
    d = t["t"] * h
    assert np.allclose(t["offsets"], d - h * np.floor(d / h + 0.5), atol=1e-12)
    from sdrepro.analysis.trajectory import Trajectory

    tr = Trajectory.from_npz(out / "trajectory.npz")
    assert tr.n_samples == 21 and tr.n_particles == 9
    assert np.array_equal(tr.eta, cols["eta"]) and np.array_equal(tr.positions, t["positions"])


def test_same_scene_gives_bitwise_identical_runs(tmp_path, scene_file, monkeypatch):
    install_stand_in(monkeypatch)
    assert run([scene_file, "--out", tmp_path / "a", "--quiet"]) == 0
    assert run([scene_file, "--out", tmp_path / "b", "--quiet"]) == 0
    assert_same_run(tmp_path / "a", tmp_path / "b")


def test_overrides_reach_the_run(tmp_path, scene_file, monkeypatch):
    install_stand_in(monkeypatch)
    out = tmp_path / "o"
    assert run([scene_file, "--out", out, "--quiet", "--set", "duration=0.5", "--set",
                "integrator.dt=5e-3"]) == 0
    meta = json.loads((out / "metadata.json").read_text())
    assert meta["scene"]["duration"] == 0.5 and meta["steps"] == 100


# --- Ctrl-C, kill, resume -------------------------------------------------------------------


def test_ctrl_c_leaves_a_checkpoint_and_resume_equals_uninterrupted(tmp_path, scene_file,
                                                                    monkeypatch, capsys):
    install_stand_in(monkeypatch)
    ref = tmp_path / "ref"
    assert run([scene_file, "--out", ref, "--quiet"]) == 0
    out = tmp_path / "cut"
    StandInEngine.interrupt_at = 0.61
    assert run([scene_file, "--out", out, "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "interrupted" in err and "--resume" in err
    assert (out / "checkpoint.npz").exists() and not (out / "summary.json").exists()
    meta = json.loads((out / "metadata.json").read_text())
    assert not meta["complete"] and meta["final_strain"] == 0.5
    assert run([scene_file, "--out", out, "--quiet", "--resume"]) == 0
    assert_same_run(ref, out)
    assert json.loads((out / "metadata.json").read_text())["resumes"] == 1


def test_ctrl_c_before_the_first_checkpoint_is_resumable(tmp_path, scene_file, monkeypatch):
    install_stand_in(monkeypatch)
    assert run([scene_file, "--out", tmp_path / "ref", "--quiet"]) == 0
    StandInEngine.interrupt_at = 0.02
    assert run([scene_file, "--out", tmp_path / "cut", "--quiet"]) == 1
    assert run([scene_file, "--out", tmp_path / "cut", "--quiet", "--resume"]) == 0
    assert_same_run(tmp_path / "ref", tmp_path / "cut")


def test_resume_can_extend_a_finished_run(tmp_path, scene_file, monkeypatch):
    install_stand_in(monkeypatch)
    assert run([scene_file, "--out", tmp_path / "ref", "--quiet", "--set", "duration=1.5"]) == 0
    assert run([scene_file, "--out", tmp_path / "ext", "--quiet"]) == 0
    assert run([scene_file, "--out", tmp_path / "ext", "--quiet", "--resume", "--set",
                "duration=1.5"]) == 0
    assert_same_run(tmp_path / "ref", tmp_path / "ext")


def test_killed_process_resumes_to_the_uninterrupted_result(tmp_path, scene_file, monkeypatch):
    """SIGKILL (no chance to clean up) between checkpoints, then --resume."""
    install_stand_in(monkeypatch)
    ref = tmp_path / "ref"
    assert run([scene_file, "--out", ref, "--quiet"]) == 0
    out = tmp_path / "killed"
    driver = tmp_path / "driver.py"
    driver.write_text(textwrap.dedent("""
        import sys
        import test_cli_run as t  # found through PYTHONPATH (the tests folder)
        t.install_stand_in()
        t.StandInEngine.sleep_per_step = 0.02
        from sdrepro import cli_run
        sys.exit(cli_run.main_run(sys.argv[1:]))
    """))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(HERE)] + ([os.environ["PYTHONPATH"]] if os.environ.get("PYTHONPATH") else [])))
    proc = subprocess.Popen([sys.executable, str(driver), str(scene_file), "--out", str(out),
                             "--quiet"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    kill_after_strain(proc, out, 0.25, timeout=60, poll=0.05)
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "summary.json").exists()
    assert run([scene_file, "--out", out, "--quiet", "--resume"]) == 0
    assert_same_run(ref, out)


# --- bad input: exit 2, the field named, nothing that looks complete -------------------------


def test_malformed_scene_exits_2_naming_the_field(tmp_path, scene_file, monkeypatch, capsys):
    install_stand_in(monkeypatch)
    bad = tmp_path / "bad.toml"
    bad.write_text(SCENE.replace("phi_a = 0.3", "phi_a = 0.95"))
    out = tmp_path / "never"
    assert run([bad, "--out", out]) == 2
    assert "particles.phi_a" in capsys.readouterr().err
    assert not out.exists()
    assert run([scene_file, "--out", out, "--set", "integrator.name=leapfrog"]) == 2
    assert "integrator.name" in capsys.readouterr().err
    assert run([scene_file, "--out", out, "--set", "integrator.dt"]) == 2
    assert "key=value" in capsys.readouterr().err
    assert run([scene_file]) == 2  # --out missing
    assert "--out" in capsys.readouterr().err
    assert not out.exists()
    assert run([scene_file, "--out", scene_file]) == 2  # a file, not a directory
    assert "--out: " in capsys.readouterr().err


def test_overlapping_initial_particles_exit_2(tmp_path, monkeypatch, capsys):
    install_stand_in(monkeypatch)
    pos = np.array([[1.0, 1.0], [2.5, 1.0], [5.0, 5.0], [7.0,
                                                         8.0]])  # first pair overlaps (r = 1.5)
    np.savetxt(tmp_path / "pos.txt", pos)
    f = tmp_path / "s.toml"
    f.write_text(SCENE.replace('n = 9', 'n = 4').replace('init = "lattice"',
                                                         'init = "file"\npath = "pos.txt"')
                 .replace("phi_a = 0.3", "phi_a = 0.15"))
    out = tmp_path / "o"
    assert run([f, "--out", out]) == 2
    err = capsys.readouterr().err
    assert "particles.init (file): particles 0 and 1 overlap" in err
    assert not out.exists()
    assert cli_run.main_validate([str(f)]) == 2


def test_resume_with_another_scene_is_refused(tmp_path, scene_file, monkeypatch, capsys):
    install_stand_in(monkeypatch)
    out = tmp_path / "o"
    assert run([scene_file, "--out", out, "--quiet"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert run([scene_file, "--out", out, "--quiet", "--resume", "--set",
                "integrator.dt=0.005"]) == 2
    err = capsys.readouterr().err
    assert "different scene" in err and "integrator.dt" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # untouched
    assert run([tmp_path / "x", "--out", tmp_path / "none", "--resume"]) == 2


def test_existing_run_is_not_overwritten_without_force(tmp_path, scene_file, monkeypatch, capsys):
    install_stand_in(monkeypatch)
    out = tmp_path / "o"
    assert run([scene_file, "--out", out, "--quiet"]) == 0
    assert run([scene_file, "--out", out, "--quiet"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert run([scene_file, "--out", out, "--quiet", "--force", "--set", "duration=0.5"]) == 0
    assert json.loads((out / "summary.json").read_text())["samples"] == 11


def test_engine_failure_exits_1_without_a_summary(tmp_path, scene_file, monkeypatch, capsys):
    install_stand_in(monkeypatch)
    StandInEngine.fail_at = 0.4
    out = tmp_path / "o"
    assert run([scene_file, "--out", out, "--quiet"]) == 1
    assert "positive definiteness" in capsys.readouterr().err
    assert not (out / "summary.json").exists()
    meta = json.loads((out / "metadata.json").read_text())
    assert not meta["complete"] and "RuntimeError" in meta["error"]


def test_a_collapsed_layer_stops_the_run_with_its_cause(tmp_path, scene_file, monkeypatch, capsys):
    # with an overlap repulsion, a sample that finds an overlap deeper than RUN_OVERLAP_TOL
    # ends the run (exit 2: a resume would replay it), names the cause, keeps the last checkpoint
    install_stand_in(monkeypatch)
    StandInEngine.collapse_at = 0.45
    assert run([scene_file, "--out", tmp_path / "free", "--quiet"]) == 0  # no repulsion: overlaps are the scene's
    repulsive = tmp_path / "repulsive.toml"
    repulsive.write_text(SCENE + "\n[effects.overlap_repulsion]\ntau1 = 1e6\ngdot1_star = 1.0\n")
    out = tmp_path / "o"
    assert run([repulsive, "--out", out, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "jammed" in err and "the deepest by 0.01 a" in err and "1 pairs overlap" in err
    assert not (out / "summary.json").exists()
    meta = json.loads((out / "metadata.json").read_text())
    assert not meta["complete"] and "LayerCollapse" in meta["error"]
    assert (out / "checkpoint.npz").is_file()


def test_a_run_stuck_at_dt_min_stops_with_its_cause(tmp_path, scene_file, monkeypatch, capsys):
    # more than FORCED_STEPS_PER_SAMPLE forced steps between two samples end the run (exit 2)
    install_stand_in(monkeypatch)
    StandInEngine.force_from = 0.45
    out = tmp_path / "o"
    assert run([scene_file, "--out", out, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "steps were forced at dt_min since the previous sample" in err and "stuck at dt_min" in err
    meta = json.loads((out / "metadata.json").read_text())
    assert not meta["complete"] and "LayerCollapse" in meta["error"]
    # a few forced steps per sample do not stop a run
    monkeypatch.setattr(driver, "FORCED_STEPS_PER_SAMPLE", 10 ** 9)
    assert run([scene_file, "--out", tmp_path / "p", "--quiet"]) == 0


def test_progress_bar_runs(tmp_path, scene_file, monkeypatch, capsys):
    install_stand_in(monkeypatch)
    assert run([scene_file, "--out", tmp_path / "o"]) == 0
    cap = capsys.readouterr()
    assert "cli" in cap.err and "eta_mean" in cap.out


def test_validate(scene_file, monkeypatch, capsys):
    install_stand_in(monkeypatch)
    assert cli_run.main_validate([str(scene_file)]) == 0
    out = capsys.readouterr().out
    assert "OK" in out and "N = 9" in out and "initial min gap" in out
    assert cli_run.main_validate([str(scene_file), "--set", "particles.n=0"]) == 2
    assert "particles.n" in capsys.readouterr().err


def test_dispatcher_routes_run_and_validate(scene_file, monkeypatch, capsys):
    from sdrepro.__main__ import main

    install_stand_in(monkeypatch)
    assert main(["validate", str(scene_file)]) == 0
    assert main(["run", str(scene_file)]) == 2


# --- end to end with the real engine ----------------------------------------------------------

REAL = """\
name = "real"
duration = 0.3
sample_every = 0.05
checkpoint_every = 0.1
observers = ["positions", "velocities", "viscosity", "gaps", "steps"]

[particles]
n = 9
phi_a = 0.5
init = "random"
seed = 3

[flow]
shear_rate = 10.0

[effects.far_field]
kind = "ewald"
t_inv = 0.1

[effects.lubrication]
form = "singular"
cutoff = 3.0

[effects.electrostatic]
tau = 47.656

[effects.overlap_repulsion]

[integrator]
name = "{integrator}"
dt = 1e-2
dt_max = 1e-2
"""


@pytest.mark.parametrize("integrator", ["ab4", "adaptive"])
def test_real_engine_interrupted_and_resumed_equals_uninterrupted(tmp_path, monkeypatch, integrator,
                                                                  capsys):
    from sdrepro import engine

    f = tmp_path / "real.toml"
    f.write_text(REAL.format(integrator=integrator))
    assert run([f, "--out", tmp_path / "ref", "--quiet"]) == 0
    summary = json.loads((tmp_path / "ref" / "summary.json").read_text())
    assert summary["complete"] and summary["samples"] == 7 and summary["overlaps"] == 0
    assert math.isfinite(summary["eta_mean"]) and summary["eta_mean"] > 1.0
    # Ctrl-C in the middle of the second segment
    original = engine.Simulation.step
    fired = []

    def step(self, *a, **k):
        if not fired and self.state.strain > 0.17:
            fired.append(self.state.strain)
            raise KeyboardInterrupt
        return original(self, *a, **k)

    monkeypatch.setattr(engine.Simulation, "step", step)
    cut = tmp_path / "cut"
    assert run([f, "--out", cut, "--quiet"]) == 1 and fired
    assert not (cut / "summary.json").exists()
    assert run([f, "--out", cut, "--quiet", "--resume"]) == 0
    assert_same_run(tmp_path / "ref", cut)


def test_real_engine_validate_and_bad_initial_state(tmp_path, capsys):
    f = tmp_path / "real.toml"
    f.write_text(REAL.format(integrator="ab4"))
    assert cli_run.main_validate([str(f)]) == 0
    assert "scene 'real': OK" in capsys.readouterr().out
    # a lattice scene with a positions file of the wrong size
    np.savetxt(tmp_path / "p.txt", np.array([[1.0, 1.0], [5.0, 5.0]]))
    g = tmp_path / "file.toml"
    g.write_text(REAL.format(integrator="ab4").replace('init = "random"\nseed = 3',
                                                       'init = "file"\npath = "p.txt"'))
    assert run([g, "--out", tmp_path / "o"]) == 2
    assert "particles." in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_resume_below_the_checkpoint_strain_is_refused(tmp_path, scene_file, monkeypatch, capsys):
    install_stand_in(monkeypatch)
    out = tmp_path / "o"
    assert run([scene_file, "--out", out, "--quiet"]) == 0
    assert run([scene_file, "--out", out, "--quiet", "--resume", "--set", "duration=0.5"]) == 2
    assert "duration: 0.5 is below the strain already run, 1" in capsys.readouterr().err


def test_sigterm_is_a_resumable_stop(tmp_path, scene_file, monkeypatch, capsys):
    install_stand_in(monkeypatch)
    assert run([scene_file, "--out", tmp_path / "ref", "--quiet"]) == 0
    original = StandInEngine.Simulation.step

    def step(self, dt):
        if 0.3 < self.state.strain < 0.32:
            os.kill(os.getpid(), signal.SIGTERM)
        return original(self, dt)

    monkeypatch.setattr(StandInEngine.Simulation, "step", step)
    before = signal.getsignal(signal.SIGTERM)
    assert run([scene_file, "--out", tmp_path / "cut", "--quiet"]) == 1
    assert signal.getsignal(signal.SIGTERM) is before
    monkeypatch.setattr(StandInEngine.Simulation, "step", original)
    assert run([scene_file, "--out", tmp_path / "cut", "--quiet", "--resume"]) == 0
    assert_same_run(tmp_path / "ref", tmp_path / "cut")


@pytest.mark.slow
def test_real_engine_sigkill_and_resume_equals_uninterrupted(tmp_path):
    """``python -m sdrepro run`` killed with SIGKILL mid-run, then --resume (real engine)."""
    f = tmp_path / "real.toml"
    f.write_text(REAL.format(integrator="ab4").replace("duration = 0.3", "duration = 3.0")
                 .replace("dt = 1e-2", "dt = 2e-3"))
    assert run([f, "--out", tmp_path / "ref", "--quiet"]) == 0
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "sdrepro", "run", str(f), "--out", str(out),
                             "--quiet"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    kill_after_strain(proc, out, 0.5, timeout=300, poll=0.02)
    assert proc.returncode == -signal.SIGKILL and not (out / "summary.json").exists()
    assert run([f, "--out", out, "--quiet", "--resume"]) == 0
    assert_same_run(tmp_path / "ref", out)


#: Claim V3 of the paper (section 3.1, figure 3): eta "about 4" for ordered sliding
#: layers at 1-10 1/s; acceptance band [3.0, 5.5] (shared/reference/paper_claims.toml).
V3_BAND = (3.0, 5.5)


@pytest.mark.slow
def test_acceptance_ordered_n25_over_20_strain_units(tmp_path):
    """Issue 5 acceptance: ``sdrepro run scenes/ordered-n25.toml --set duration=20``."""
    out = tmp_path / "ordered"
    assert run([ROOT / "scenes" / "ordered-n25.toml", "--out", out, "--quiet", "--set",
                "duration=20"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert V3_BAND[0] <= s["eta_mean"] <= V3_BAND[1], s
    assert s["overlaps"] == 0 and s["complete"]


def test_real_engine_continuation_of_a_run_covers_duration_from_its_start(tmp_path, monkeypatch):
    """init = "run": the new run starts at the source's final strain (mod the LE period)."""
    from sdrepro import engine

    src = tmp_path / "src.toml"
    src.write_text(REAL.format(integrator="ab4").replace("duration = 0.3", "duration = 0.35"))
    assert run([src, "--out", tmp_path / "src", "--quiet"]) == 0
    cont = tmp_path / "cont.toml"
    cont.write_text(REAL.format(integrator="ab4").replace(
        'init = "random"\nseed = 3', f'init = "run"\npath = "{tmp_path / "src"}"')
        .replace("duration = 0.3", "duration = 0.2"))
    assert run([cont, "--out", tmp_path / "c1", "--quiet"]) == 0
    s = json.loads((tmp_path / "c1" / "summary.json").read_text())
    assert s["start_strain"] == pytest.approx(0.35) and s["final_strain"] == pytest.approx(0.55)
    t = sio.read_timeseries_csv(tmp_path / "c1" / "timeseries.csv")["strain"]
    assert np.allclose(t, 0.35 + 0.05 * np.arange(5), atol=1e-9)
    first = outputs(tmp_path / "c1")["traj"]["positions"][0]
    assert np.array_equal(outputs(tmp_path / "src")["traj"]["positions"][-1], first)
    # interrupted and resumed continuation = uninterrupted continuation
    original = engine.Simulation.step
    fired = []

    def step(self, *a, **k):
        if not fired and self.state.strain > 0.47:
            fired.append(1)
            raise KeyboardInterrupt
        return original(self, *a, **k)

    monkeypatch.setattr(engine.Simulation, "step", step)
    assert run([cont, "--out", tmp_path / "c2", "--quiet"]) == 1 and fired
    assert run([cont, "--out", tmp_path / "c2", "--quiet", "--resume"]) == 0
    assert_same_run(tmp_path / "c1", tmp_path / "c2")


@pytest.mark.parametrize("depth,code", [(1e-6, 0), (2e-2, 2)])
def test_continuation_accepts_a_runs_tiny_overlap_only(tmp_path, depth, code, capsys):
    """init = "run" starts from an engine state, which may end with a tiny overlap (the
    overlap repulsion of eq. 6 lets gaps reach ~-1e-6 a): accepted down to
    -RUN_OVERLAP_TOL = -1e-3 a; a deeper one is refused naming the field."""
    src = tmp_path / "src.toml"
    src.write_text(REAL.format(integrator="ab4").replace("duration = 0.3", "duration = 0.1"))
    assert run([src, "--out", tmp_path / "src", "--quiet"]) == 0
    npz = tmp_path / "src" / "trajectory.npz"
    with np.load(npz) as d:
        arrays = {k: d[k].copy() for k in d.files}
    from sdrepro.analysis.trajectory import pair_separations

    pos = arrays["positions"]
    hx, hy = np.asarray(arrays["box"], dtype=float).reshape(-1)[:2]
    # move the closest pair of the last sample (minimum image) to centre distance 2 - depth
    ii, jj, dr = pair_separations(pos[-1], arrays["offsets"][-1], hx, hy)
    k = int(np.argmin(np.hypot(dr[:, 0], dr[:, 1])))
    r = float(np.hypot(*dr[k]))
    pos[-1, jj[k]] += dr[k] * ((2.0 - depth) / r - 1.0)
    np.savez(npz, **arrays)
    cont = tmp_path / "cont.toml"
    cont.write_text(REAL.format(integrator="ab4").replace(
        'init = "random"\nseed = 3', f'init = "run"\npath = "{tmp_path / "src"}"')
        .replace("duration = 0.3", "duration = 0.05"))
    rc = cli_run.main_validate([str(cont)])
    assert rc == code
    if code:
        assert "particles.init (run): particles" in capsys.readouterr().err
