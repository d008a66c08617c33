"""``sdrepro.driver``: segments, the cost model, the pre-run checks, typed run errors, outputs.

Expectations are derived here: segment ends as ``k * every`` by hand, the memory of
the dense matrices as ``8 bytes x (6N)^2`` counts, the Lees-Edwards offset of the
written trajectory by the wrap rule of docs/theory.md §6 written out in this file.
The run-level behaviour (Ctrl-C, kill, resume) is tested through the CLI in
``test_cli_run.py`` and the refusals in ``test_scene_battery.py``.
"""
from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
import pytest

from conftest import make_scene
from sdrepro import box as sbox
from sdrepro import driver
from sdrepro.scene import SceneError, SceneErrors


def test_checkpoint_strains_are_multiples():
    assert driver.checkpoint_strains(0.0, 1.0, 0.25) == [0.25, 0.5, 0.75, 1.0]
    assert driver.checkpoint_strains(0.5, 1.0, 0.25) == [0.75, 1.0]
    assert driver.checkpoint_strains(0.3, 0.3, 0.1) == []
    got = driver.checkpoint_strains(0.0, 1.0, 0.1)
    assert got == [k * 0.1 for k in range(1, 10)] + [1.0]
    # a start between checkpoints goes on at the next multiple; an interval beyond the end
    # leaves only the end; a start within round-off of a multiple does not repeat it
    assert driver.checkpoint_strains(0.3, 1.0, 0.25) == [0.5, 0.75, 1.0]
    assert driver.checkpoint_strains(0.0, 0.7, 5.0) == [0.7]
    # 0.1 + 0.2 = 0.30000000000000004 counts as the multiple 0.3; 3 * 0.3 = 0.8999999999999999
    # is within round-off of the end 0.9, so the end is the only segment after 0.6
    assert driver.checkpoint_strains(0.1 + 0.2, 0.9, 0.3) == [0.6, 0.9]


def test_fixed_step_cost_counts_steps_samples_and_dense_matrices_exactly():
    scene = make_scene(n=25, phi=0.3, far=True, integ="ab4", dt=1e-3, duration=2.0, sample=0.1,
                       t_inv=0.1, lub="exact", cutoff=3.0)
    cost = driver.estimate_cost(scene)
    assert cost.steps == 2000 and cost.steps_exact and cost.far_builds == 20
    parts = cost.memory_parts
    assert parts["far field 4 x (6N)^2"] == 4 * 150 * 150 * 8
    assert parts["kinematic 3 x (3N)^2"] == 3 * 75 * 75 * 8
    # 21 samples x (positions 2 + U 2 + omega 1) doubles x 25 particles, held twice
    assert parts[driver.OBSERVER_BUFFERS] == 2 * 21 * 5 * 25 * 8
    assert cost.memory_bytes == sum(parts.values())
    assert cost.wall_s == pytest.approx(cost.steps * cost.step_s + 20 * driver.FAR_BUILD_25)
    adaptive = driver.estimate_cost(make_scene(n=25, phi=0.3, far=True, dt_max=0.05, duration=2.0))
    assert adaptive.steps == 40 and not adaptive.steps_exact  # the lower bound duration / dt_max
    assert adaptive.step_s == pytest.approx(driver.ADAPTIVE_STEP_FACTOR * cost.step_s)
    dense = driver.estimate_cost(make_scene(n=9, phi=0.3, duration=1.0, sample=0.5))
    assert dense.step_s is None and dense.wall_s is None and dense.far_builds == 0
    assert dense.memory_parts["dense R (6N)^2 + 2 x (3N)^2"] == (54 ** 2 + 2 * 27 ** 2) * 8


def test_check_runnable_names_every_ignored_option_and_the_memory():
    assert driver.check_runnable(make_scene(n=9, phi=0.3, lub="singular"), available_bytes=None) == []
    # the defaults of sdrepro.scene.Integrator except dt_max = 0.05, which ab4 would ignore
    scene = make_scene(n=9, phi=0.3, lub="singular", integ="ab4", dt=1e-3, dt_min=1e-9,
                       dt_max=0.05, gdot_star=math.inf, elec=True)
    errors = driver.check_runnable(scene, available_bytes=1)
    paths = [e.path for e in errors]
    assert paths == ["integrator.dt_max", "effects.electrostatic", "particles.n"]
    assert "more than the 9.54e-07 MiB available" in str(errors[-1])
    with pytest.raises(SceneErrors) as info:
        driver.preflight(scene, available_bytes=1)
    assert [e.path for e in info.value.errors] == paths  # the initial state is not built


def test_gib_and_the_exit_codes_of_run_errors():
    assert driver.gib(2**30) == "1 GiB" and driver.gib(1.5 * 2**30) == "1.5 GiB"
    assert driver.gib(3 * 2**20) == "3 MiB" and driver.gib(2**30 - 2**20) == "1.02e+03 MiB"
    assert driver.RunInterrupted("x", out="o", strain=1).exit_code == driver.EXIT_FAILED == 1
    assert driver.RunCrashed("x", out="o", strain=1).exit_code == 1
    err = driver.SceneRunError("x", out="o", strain=0.25, cause="c", fix="f")
    assert (err.exit_code, err.cause, err.fix, err.strain) == (driver.EXIT_BAD_INPUT, "c", "f", 0.25)


def exact_offset(strain, h):
    """delta = strain h reduced into [-h/2, h/2) in exact rational arithmetic of the two floats
    (docs/theory.md §6), written here."""
    s = Fraction(float(strain)) * Fraction(h)
    return float(s - math.floor(s / Fraction(h) + Fraction(1, 2)) * Fraction(h))


def distance_mod_h(a, b, h):
    d = np.asarray(a) - np.asarray(b)
    return np.abs(d - h * np.round(d / h))


def test_lees_edwards_offset_is_the_exact_wrap_to_round_off():
    """The offsets the driver writes are sdrepro.box.lees_edwards_offset (the one definition).

    Against the exact reduction of ``strain * h``: within 2e-12 a (a few ulp of ``strain * h``
    at strain <= 500; equal up to a whole h at the wrap point +-h/2), exactly 0 at whole
    strains (the same product is removed) and +-h/2 at half strains. The driver's former rule ``(t h + h/2) % h - h/2``
    is not bitwise the same (measured: about 0.9e-15 instead of 0 at whole strains,
    differences up to 1.6e-12 a elsewhere, comparable errors against the exact value)."""
    rng = np.random.default_rng(11)
    for n, phi in ((25, 0.74), (36, 0.74), (2, 0.02)):
        h = math.sqrt(n * math.pi / phi)
        t = np.concatenate([np.arange(0.0, 200.0, 0.5), np.arange(201) * 0.1,
                            rng.uniform(0.0, 500.0, 200), [1e-17, 0.25, 0.75, 499.5, 500.0]])
        got = sbox.lees_edwards_offset(t, h, h)
        want = np.array([exact_offset(x, h) for x in t])
        assert distance_mod_h(got, want, h).max() < 2e-12, n
        assert np.all(np.abs(got) <= h / 2 + 2e-12)
        whole, half = (t % 1.0) == 0, (t % 1.0) == 0.5
        # whole strains: strain * h and the removed whole cells are the same product
        assert np.all(got[whole] == 0.0)
        assert np.abs(np.abs(got[half]) - h / 2).max() < 2e-12


def test_run_scene_writes_offsets_and_refuses_to_overwrite(tmp_path):
    scene = make_scene(n=2, phi=0.02, lub="singular", duration=1.0, sample=0.25, checkpoint=0.5,
                       init="random", seed=1)
    summary = driver.run_scene(scene, tmp_path / "r", progress=False)
    assert summary["complete"] and summary["samples"] == 5
    with np.load(tmp_path / "r" / "trajectory.npz") as z:
        t, offsets, box = z["t"], z["offsets"], z["box"]
    h = scene.cell_size
    assert t.tolist() == [0.0, 0.25, 0.5, 0.75, 1.0] and box.tolist() == [h, h]
    assert offsets.tobytes() == sbox.lees_edwards_offset(t, h, h).tobytes()
    assert offsets[[0, 4]].tolist() == [0.0, 0.0]
    np.testing.assert_allclose(offsets, [exact_offset(x, h) for x in t], rtol=0, atol=1e-14)
    with pytest.raises(SceneError, match=r"^--out: .* already holds a run"):
        driver.run_scene(scene, tmp_path / "r", progress=False)
    (tmp_path / "file").write_text("")
    with pytest.raises(SceneError, match="is not a directory"):
        driver.run_scene(scene, tmp_path / "file", progress=False)


def test_run_scene_steps_with_the_scene_s_solver(tmp_path, monkeypatch):
    """``integrator.solver = "pcg"`` reaches the engine: its CG solves run (counted), and the
    trajectory agrees with the direct solve's to the CG tolerance (not bitwise)."""
    from sdrepro import engine, runs
    from sdrepro.scene import Scene

    calls = {"n": 0}
    solve = engine.PCGSolver.solve

    def counted(self, *a, **k):
        calls["n"] += 1
        return solve(self, *a, **k)

    monkeypatch.setattr(engine.PCGSolver, "solve", counted)
    d = runs.paper_scene(20.0, "standard", n=25, init="random", seed=3, disordered=True, duration=0.02)
    final = {}
    for solver in ("direct", "pcg"):
        d["integrator"]["solver"] = solver
        before = calls["n"]
        driver.run_scene(Scene.from_dict(d), tmp_path / solver, progress=False)
        with np.load(tmp_path / solver / "trajectory.npz") as z:
            final[solver] = z["positions"][-1]
        assert (calls["n"] > before) == (solver == "pcg")
    np.testing.assert_allclose(final["pcg"], final["direct"], rtol=0, atol=1e-8)
