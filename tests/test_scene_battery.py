"""Scenes that cannot fail late (issue 16 item 2): a battery of scenes the engine cannot run.

Each is refused with exit 2 by ``sdrepro validate`` and by ``sdrepro run``
before any step (no output directory is made, an existing run is left
untouched), with every problem of the scene in one message. A non-SPD
resistance during a run exits 2 naming its likely cause. Every effect can be
switched off with ``kind = "none"`` or ``enabled = false``.
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from sdrepro import cli_run, driver
from sdrepro.scene import (
    FarField,
    Flow,
    Integrator,
    Lubrication,
    Particles,
    Scene,
    SceneError,
    SceneErrors,
    load_scene,
)

ROOT = Path(__file__).resolve().parent.parent
SCENES = ROOT / "scenes"
ORDERED = SCENES / "ordered-n25.toml"
DISORDERED = SCENES / "paper-n25-12.toml"

#: (id, scene file, --set overrides, the fields every refusal must name)
UNRUNNABLE = [
    ("exact-without-far-field", ORDERED, ["effects.far_field.kind=none"],
     ["effects.lubrication.form"]),
    ("lubrication-form-without-far-field", ORDERED,
     ["effects.far_field.enabled=false", 'effects.lubrication.form="lubrication"'],
     ["effects.lubrication.form"]),
    ("memory-above-the-machine", ORDERED, ["particles.n=40000"], ["particles.n"]),
    ("dt_max-with-ab4", ORDERED, ["integrator.dt_max=5e-3"], ["integrator.dt_max"]),
    ("adaptive-controls-with-euler", ORDERED,
     ["integrator.name=euler", "integrator.atol=1e-8", "integrator.gap_fraction=0.2",
      "integrator.dt_min=1e-7"],
     ["integrator.atol", "integrator.gap_fraction", "integrator.dt_min"]),
    ("electrostatics-at-infinite-rate", ORDERED, ['flow.gdot_star="inf"'],
     ["effects.electrostatic"]),
    ("three-at-once", ORDERED,
     ["effects.far_field.kind=none", "integrator.dt_max=5e-3", "integrator.atol=1e-8"],
     ["effects.lubrication.form", "integrator.dt_max", "integrator.atol"]),
    ("bad-fields-at-once", ORDERED,
     ["particles.phi_a=0.95", "integrator.name=leapfrog", "flow.shear_rate=-1",
      "effects.electrostatic.tau=0"],
     ["particles.phi_a", "integrator.name", "flow.shear_rate", "effects.electrostatic.tau"]),
]


def _sets(overrides):
    out = []
    for item in overrides:
        out += ["--set", item]
    return out


@pytest.mark.parametrize("scene_file,overrides,fields", [u[1:] for u in UNRUNNABLE],
                         ids=[u[0] for u in UNRUNNABLE])
def test_validate_and_run_refuse_before_any_step(tmp_path, scene_file, overrides, fields, capsys):
    assert cli_run.main_validate([str(scene_file), *_sets(overrides)]) == 2
    err = capsys.readouterr().err
    for f in fields:
        assert f"{f}: " in err, (f, err)
    if len(fields) > 1:
        assert f"{len(fields)} problems" in err
    out = tmp_path / "never"
    assert cli_run.main_run([str(scene_file), "--out", str(out), "--quiet",
                             *_sets(overrides)]) == 2
    err_run = capsys.readouterr().err
    for f in fields:
        assert f"{f}: " in err_run
    assert not out.exists()  # no step, no file


def test_refusal_leaves_an_existing_run_untouched(tmp_path, capsys):
    """``--force`` over an old run with an unrunnable scene deletes nothing (refused first)."""
    out = tmp_path / "old"
    out.mkdir()
    for name in ("checkpoint.npz", "summary.json", "trajectory.npz"):
        (out / name).write_bytes(b"old " + name.encode())
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert cli_run.main_run([str(ORDERED), "--out", str(out), "--quiet", "--force",
                             "--set", "effects.far_field.kind=none"]) == 2
    assert "effects.lubrication.form" in capsys.readouterr().err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    # without --force the occupied directory and the scene's problem come in one message
    assert cli_run.main_run([str(ORDERED), "--out", str(out), "--quiet",
                             "--set", "effects.far_field.kind=none"]) == 2
    err = capsys.readouterr().err
    assert "2 problems" in err and "--out: " in err and "effects.lubrication.form: " in err


def test_the_api_raises_every_error_at_once(tmp_path):
    scene = load_scene(ORDERED, {"effects.far_field.kind": "none", "integrator.dt_max": 5e-3})
    with pytest.raises(SceneErrors) as info:
        driver.run_scene(scene, tmp_path / "o", progress=False)
    assert [e.path for e in info.value.errors] == ["effects.lubrication.form",
                                                    "integrator.dt_max"]
    assert 'form = "singular"' in info.value.errors[0].fix
    assert not (tmp_path / "o").exists()
    # the same refusal as a plain list (no exception) for tools
    assert [e.path for e in driver.check_runnable(scene)] == ["effects.lubrication.form",
                                                             "integrator.dt_max"]


def test_pairwise_translation_eigenvalue_limits():
    """The Rayleigh quotient behind the form check: 1 beyond the cutoff, -> 1 - 6 * 0.315 near
    contact (Stimson-Jeffery pair sums, resistance module docstring) for the first shell."""
    assert driver.pairwise_translation_eigenvalue(0.3, "exact", 3.0) == 1.0  # r1 = 3.48 > 3
    # r1 = 2 + 1e-4 (phi_a just below hexagonal close packing), cutoff just above: one shell
    phi = 2 * math.pi / (math.sqrt(3) * (2 + 1e-4) ** 2)
    lam = driver.pairwise_translation_eigenvalue(phi, "exact", 2.001)
    assert lam == pytest.approx(1 - 3 * 0.355 - 3 * 0.275, abs=0.03)
    # the paper's density with the far field off: indefinite
    assert driver.pairwise_translation_eigenvalue(0.74, "exact", 4.0) < 0


def test_memory_estimate_counts_the_dense_far_field():
    scene = load_scene(ORDERED)
    cost = driver.estimate_cost(scene)
    n = 25
    assert cost.memory_parts["far field 4 x (6N)^2"] == 4 * (6 * n) ** 2 * 8
    assert cost.steps == 500_000 and cost.steps_exact and cost.far_builds == 5000
    # refused exactly when the estimate exceeds what is available
    assert driver.check_runnable(scene, available_bytes=cost.memory_bytes) == []
    errs = driver.check_runnable(scene, available_bytes=cost.memory_bytes - 1)
    assert [e.path for e in errs] == ["particles.n"] and "more than" in errs[0].problem


def test_validate_prints_the_estimated_cost(capsys):
    assert cli_run.main_validate([str(ORDERED)]) == 0
    out = capsys.readouterr().out
    assert "estimated cost" in out and "steps 500000;" in out and "5000 far-field rebuilds" in out
    assert "memory ~" in out
    assert cli_run.main_validate([str(DISORDERED), "--set", "duration=10"]) == 0
    out = capsys.readouterr().out
    assert "steps >= 10000 (duration / dt_max)" in out  # adaptive: a lower bound


# --- a non-SPD resistance during a run ------------------------------------------------------


class _FailingEngine:
    """The real initial state; a Simulation that takes ``steps`` steps and raises ``exc``."""

    exc: BaseException | None = None
    steps = 0
    squeeze = False  # put particles 0 and 1 into overlap before failing

    @staticmethod
    def initial_state(scene, rng):
        from sdrepro import engine

        return engine.initial_state(scene, rng)

    class Simulation:
        def __init__(self, scene, state, solver="direct"):
            self.scene, self.state = scene, state

        def run(self, until_strain, observers=(), checkpoint_cb=None, progress_cb=None):
            st = self.state
            if _FailingEngine.steps:
                x = np.array(st.positions)
                if _FailingEngine.squeeze:
                    x[1] = x[0] + np.array([1.9, 0.0])
                st = dataclasses.replace(st, positions=x, step=_FailingEngine.steps,
                                         strain=st.strain + 0.01)
                self.state = st
            raise _FailingEngine.exc


def _resistance_errors():
    from sdrepro.engine import ResistanceError
    from sdrepro.hydro.resistance import NotPositiveDefiniteError

    return [ResistanceError("R_VV is not SPD (test)"),
            NotPositiveDefiniteError("Cholesky failed (test)")]


@pytest.fixture
def failing(monkeypatch):
    monkeypatch.setattr(driver, "_engine_module", lambda: _FailingEngine)
    monkeypatch.setattr(_FailingEngine, "exc", None)
    monkeypatch.setattr(_FailingEngine, "steps", 0)
    monkeypatch.setattr(_FailingEngine, "squeeze", False)
    return _FailingEngine


DILUTE_EXACT = ["particles.n=9", "particles.phi_a=0.2", "effects.far_field.kind=none",
                "effects.lubrication.cutoff=3.0", "duration=1", "checkpoint_every=0.5"]


@pytest.mark.parametrize("which", [0, 1], ids=["ResistanceError", "NotPositiveDefiniteError"])
@pytest.mark.parametrize("case,overrides,steps,squeeze,cause", [
    ("exact-without-far-field", DILUTE_EXACT, 40, False, "the pairwise-additive 'exact'"),
    ("initial-configuration", ["duration=1", "checkpoint_every=0.5"], 0, False,
     "the initial configuration"),
    ("overlap", ["duration=1", "checkpoint_every=0.5"], 40, True, "overlapping particles"),
], ids=["exact-without-far-field", "initial-configuration", "overlap"])
def test_non_spd_resistance_exits_2_naming_the_cause(tmp_path, failing, capsys, which, case,
                                                     overrides, steps, squeeze, cause):
    failing.exc = _resistance_errors()[which]
    failing.steps, failing.squeeze = steps, squeeze
    out = tmp_path / "o"
    assert cli_run.main_run([str(ORDERED), "--out", str(out), "--quiet", *_sets(overrides)]) == 2
    err = capsys.readouterr().err
    assert f"likely cause: {cause}" in err and "a resume would repeat" in err
    assert not (out / "summary.json").exists()
    meta = json.loads((out / "metadata.json").read_text())
    assert not meta["complete"] and type(failing.exc).__name__ in meta["error"]
    # the API: the same as a typed error with the exit code it maps to
    with pytest.raises(driver.SceneRunError) as info:
        driver.run_scene(load_scene(ORDERED, _overrides(overrides)), tmp_path / "api",
                         progress=False)
    assert info.value.exit_code == 2 and info.value.cause.startswith(cause)


def test_other_engine_failures_stay_resumable(tmp_path, failing, capsys):
    failing.exc = MemoryError("out of memory (test)")
    out = tmp_path / "o"
    assert cli_run.main_run([str(ORDERED), "--out", str(out), "--quiet", "--set",
                             "duration=1"]) == 1
    assert "MemoryError" in capsys.readouterr().err and (out / "checkpoint.npz").exists()
    with pytest.raises(driver.RunCrashed) as info:
        driver.run_scene(load_scene(ORDERED, {"duration": 1}), tmp_path / "api", progress=False)
    assert info.value.exit_code == 1


def test_ensure_run_reports_the_scene_cause_with_exit_code_2(tmp_path, failing):
    from sdrepro import runs

    failing.exc = _resistance_errors()[0]
    d = runs.paper_scene(10.0, "quick", duration=1.0)
    with pytest.raises(runs.RunFailed) as info:
        runs.ensure_run(d, tmp_path / "run", progress=False)
    assert info.value.exit_code == 2 and "initial configuration" in str(info.value)


def _overrides(items):
    from sdrepro.scene import parse_overrides

    return parse_overrides(items)


# --- every effect switched off the same way -------------------------------------------------

EFFECTS = ["far_field", "lubrication", "electrostatic", "overlap_repulsion"]


@pytest.mark.parametrize("effect", EFFECTS)
@pytest.mark.parametrize("switch", ["kind=none", "enabled=false"])
def test_every_effect_switches_off_the_same_way(effect, switch, capsys):
    on = load_scene(DISORDERED)
    assert getattr(on, effect) is not None
    off = load_scene(DISORDERED, _overrides([f"effects.{effect}.{switch}"]))
    assert getattr(off, effect) is None
    d = on.to_dict()
    del d["effects"][effect]
    assert off.hash() == Scene.from_dict(d).hash()  # the same scene as without the table
    # (without the far field the exact form is refused: validate it with the singular form)
    extra = ["--set", "effects.lubrication.form=singular"] if effect == "far_field" else []
    assert cli_run.main_validate([str(DISORDERED), "--set", f"effects.{effect}.{switch}",
                                  *extra]) == 0
    listed = capsys.readouterr().out.split("effects: ")[1].splitlines()[0]
    assert effect not in listed.split(", ")


def test_effect_switches_are_checked():
    with pytest.raises(SceneError, match=r"^effects\.electrostatic\.enabled: expected true or "):
        load_scene(DISORDERED, {"effects.electrostatic.enabled": "no"})
    with pytest.raises(SceneError, match=r"^effects\.overlap_repulsion\.kind: unknown value"):
        load_scene(DISORDERED, {"effects.overlap_repulsion.kind": "soft"})
    on = load_scene(DISORDERED, {"effects.electrostatic.enabled": True,
                                 "effects.overlap_repulsion.kind": "exponential"})
    assert on.hash() == load_scene(DISORDERED).hash()


def test_stresslets_follow_the_observers_in_python_as_in_toml():
    common = dict(name="s", particles=Particles(n=4, phi_a=0.3), flow=Flow(gdot_star=1.0),
                  far_field=FarField(), lubrication=Lubrication(form="singular", cutoff=2.5),
                  integrator=Integrator())
    with_eta = Scene(observers=("positions", "viscosity"), **common)
    without = Scene(observers=("positions",), **common)
    assert with_eta.stresslets is True and without.stresslets is False
    assert Scene.from_dict(with_eta.to_dict()) == with_eta
    d = with_eta.to_dict()
    del d["effects"]["stresslets"]
    assert Scene.from_dict(d).stresslets is True
    with pytest.raises(SceneError, match=r"^effects\.stresslets"):
        Scene(observers=("viscosity",), stresslets=False, **common)
