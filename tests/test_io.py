"""I/O, checkpoints and the sub-average error estimator (the observers: ``test_observers.py``).

The block-average test uses an AR(1) process x_t = rho x_{t-1} + e_t (unit
Gaussian e_t, stationary start), whose mean of n samples has the exact variance

    Var(mean) = s2/n [ (1+rho)/(1-rho) - 2 rho (1 - rho^n) / (n (1-rho)^2) ],
    s2 = 1/(1 - rho^2),

(sum of the autocovariances s2 rho^|k| over the n x n sample pairs), derived
here, not taken from the code under test.
"""
from __future__ import annotations

import json
import math
import os
import stat

import numpy as np
import pytest
import scipy.signal

from sdrepro import io as sio
from conftest import FakeKin, FakeState
from sdrepro.observers import block_average, block_average_detail, build_observers
from sdrepro.scene import Scene, SceneError


def small_scene(**over) -> Scene:
    d = {"name": "io", "duration": 1.0, "sample_every": 0.1,
         "particles": {"n": 9, "phi_a": 0.3, "init": "lattice"}, "flow": {"gdot_star": 2.0},
         "effects": {"lubrication": {"form": "exact", "cutoff": 3.0}},
         "observers": ["positions", "velocities", "viscosity", "gaps", "steps"],
         "integrator": {"name": "ab4", "dt": 0.01}}
    d.update(over)
    return Scene.from_dict(d)


# --- atomic writes -----------------------------------------------------------------


def test_atomic_write_replaces_and_leaves_no_temp(tmp_path):
    f = tmp_path / "a.json"
    sio.write_json(f, {"x": 1})
    sio.write_json(f, {"x": 2, "inf": math.inf, "nan": math.nan})
    assert json.loads(f.read_text()) == {"x": 2, "inf": "inf", "nan": "nan"}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]


def test_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    f = tmp_path / "a.txt"
    sio.atomic_write_text(f, "old")

    def boom(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        sio.atomic_write_text(f, "new")
    assert f.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


@pytest.mark.parametrize("umask", [0o022, 0o077, 0o002])
def test_atomic_writes_follow_the_umask(tmp_path, umask):
    """Files get 0666 less the umask, as open() gives (tempfile.mkstemp alone gives 0600)."""
    old = os.umask(umask)
    try:
        sio.write_json(tmp_path / "a.json", {"x": 1})
        sio.write_npz(tmp_path / "b.npz", {"x": np.arange(3)})
        sio.write_timeseries_csv(tmp_path / "c.csv", {"strain": np.arange(3.0)})
        sio.write_json(tmp_path / "a.json", {"x": 2})  # a replaced file too
    finally:
        os.umask(old)
    for name in ("a.json", "b.npz", "c.csv"):
        assert stat.S_IMODE(os.stat(tmp_path / name).st_mode) == 0o666 & ~umask, name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json", "b.npz", "c.csv"]


def test_outputs_carry_schema_version_and_units(tmp_path):
    from sdrepro.analysis.trajectory import Trajectory

    t = np.arange(3) * 0.1
    pos = np.random.default_rng(0).uniform(0, 5, (3, 4, 2))
    sio.write_trajectory(tmp_path / "t.npz", t, {"positions": pos, "eta": 1 + t}, (5.0, 5.0),
                         np.zeros(3))
    with np.load(tmp_path / "t.npz", allow_pickle=False) as z:  # no pickled objects
        assert int(z["schema_version"]) == sio.SCHEMA_VERSION
        rec = json.loads(str(z["schema"]))
    assert rec["units"] == sio.UNITS and set(rec["fields"]) >= {"t", "box", "offsets", "positions"}
    traj = Trajectory.from_npz(tmp_path / "t.npz")  # the reader is unaffected
    assert np.array_equal(traj.positions, pos) and np.array_equal(traj.t, t)
    s = sio.make_summary(t, {"strain": t}, equilibration=0.0, steps=1, wall_s=0.0, complete=True)
    assert s["schema_version"] == sio.SCHEMA_VERSION and s["schema"] == "sdrepro.summary"
    keys = {k for k in s if k not in ("schema", "schema_version", "units", "fields")}
    assert keys <= set(s["fields"]) | {"start_strain", "scene"}  # every summary key documented
    meta = sio.schema_record("metadata")
    assert meta["fields"]["timeseries"]["min_gap"].endswith("[a]")
    with pytest.raises(ValueError, match="kind"):
        sio.schema_record("nope")


def test_timeseries_csv_round_trip_is_exact(tmp_path):
    rng = np.random.default_rng(3)
    cols = {"strain": np.arange(7) * 0.1, "eta": rng.standard_normal(7) * 1e3,
            "n_overlap": np.array([0, 1, 2, 0, 0, 5, 0], dtype=float), "tiny": np.full(7, 5e-324)}
    sio.write_timeseries_csv(tmp_path / "t.csv", cols)
    back = sio.read_timeseries_csv(tmp_path / "t.csv")
    assert list(back) == list(cols)
    for k in cols:
        assert np.array_equal(back[k], cols[k])
    with pytest.raises(ValueError, match="lengths differ"):
        sio.write_timeseries_csv(tmp_path / "u.csv", {"a": [1.0], "b": [1.0, 2.0]})


# --- exact encoding of engine state -------------------------------------------------


def test_encode_decode_is_bitwise():
    from sdrepro.scene import Particles

    rng = np.random.default_rng(11)
    rng.standard_normal(5)
    tree = {
        "x": np.array([[0.1 + 0.2, -0.0], [5e-324, np.nextafter(1.0, 2.0)]]),
        "floats": (0.1, math.inf, -math.inf, 1e308),
        "nan": math.nan,
        "big": 2**100 + 1,
        "np_int": np.int64(-7),
        "nested": [None, True, "s", (np.zeros((0, 2)),)],
        "dc": Particles(n=4, phi_a=0.5, init="random", seed=3),
        "rng": rng,
    }
    arrays: dict = {}
    enc = sio.encode_tree(tree, arrays)
    text = json.dumps(enc)  # must be plain JSON
    back = sio.decode_tree(json.loads(text), arrays)
    assert np.array_equal(back["x"], tree["x"]) and back["x"].tobytes() == tree["x"].tobytes()
    assert back["floats"] == tree["floats"] and isinstance(back["floats"], tuple)
    assert math.isnan(back["nan"])
    assert back["big"] == 2**100 + 1 and back["np_int"] == -7
    assert back["nested"][:3] == [None, True, "s"] and back["nested"][3][0].shape == (0, 2)
    assert back["dc"] == tree["dc"]
    assert np.array_equal(back["rng"].standard_normal(4), rng.standard_normal(4))


def test_encode_refuses_what_it_cannot_restore():
    with pytest.raises(TypeError, match="cannot store"):
        sio.encode_tree({"f": lambda: 0}, {})
    with pytest.raises(TypeError, match="not from sdrepro"):
        sio.encode_tree(FakeState(np.zeros((1, 2))), {})


def test_checkpoint_round_trip_and_scene_check(tmp_path, monkeypatch):
    monkeypatch.setattr(sio, "TRUSTED_MODULES",
                        sio.TRUSTED_MODULES + (FakeState.__module__.split(".")[0],))
    scene = small_scene()
    obs = build_observers(scene.observers)
    x = np.random.default_rng(0).uniform(0, 5, (9, 2))
    st = FakeState(x, 0.3, 30, 0.01)
    kin = FakeKin(np.ones((9, 2)) * 0.5, -0.5 * np.ones(9), 0.25, 0.125)
    for o in obs:
        o.sample(scene, st, kin)
    path = tmp_path / "checkpoint.npz"
    sio.save_checkpoint(path, scene=scene, state=st, observers=obs, extra={"wall_s": 1.5})
    fresh = build_observers(scene.observers)
    back, extra = sio.load_checkpoint(path, scene.replace(duration=9.0),
                                      fresh)  # longer run: accepted
    assert back.positions.tobytes() == x.tobytes() and back.strain == 0.3 and back.step == 30
    assert extra == {"wall_s": 1.5}
    for a, b in zip(obs, fresh):
        sa, sb = a.state_dict(), b.state_dict()
        assert sa.keys() == sb.keys() and all(np.array_equal(sa[k], sb[k],
                                                             equal_nan=True) for k in sa)
    other = scene.replace(integrator=scene.integrator.__class__(name="ab4", dt=0.005))
    with pytest.raises(sio.CheckpointError,
                       match=r"different scene .*integrator\.dt: 0\.01 -> 0\.005"):
        sio.load_checkpoint(path, other, build_observers(other.observers))
    path.write_bytes(b"not a zip")
    with pytest.raises(sio.CheckpointError, match="cannot read the checkpoint"):
        sio.load_checkpoint(path, scene, build_observers(scene.observers))
    with pytest.raises(sio.CheckpointError, match="no checkpoint"):
        sio.load_checkpoint(tmp_path / "none.npz", scene, fresh)


# --- positions from files and runs -----------------------------------------------------


def test_load_positions_text_npz_and_run(tmp_path):
    x = np.array([[1.0, 2.0], [4.0, 5.5]])
    np.savetxt(tmp_path / "p.txt", x)
    assert np.array_equal(sio.load_positions(tmp_path / "p.txt", n=2), x)
    np.savez(tmp_path / "p.npz", positions=x)
    assert np.array_equal(sio.load_positions(tmp_path / "p.npz"), x)
    with pytest.raises(SceneError, match=r"^particles\.n: is 3 but"):
        sio.load_positions(tmp_path / "p.txt", n=3)
    with pytest.raises(SceneError, match=r"^particles\.path: no such file"):
        sio.load_positions(tmp_path / "q.txt")
    sio.write_trajectory(tmp_path / "trajectory.npz", np.array([0.0, 0.5]),
                         {"positions": np.stack([x * 0, x])},
                         (6.0, 6.0))
    assert np.array_equal(sio.load_final_positions(tmp_path, n=2), x)
    assert sio.load_final_strain(tmp_path) == 0.5
    with pytest.raises(SceneError, match=r"^particles\.path: .* holds no trajectory\.npz"):
        sio.load_final_positions(tmp_path / "p.txt")


# --- sub-average (block-average) error ------------------------------------------------------


def ar1(rng, rho, n, reps):
    e = rng.standard_normal((reps, n))
    x = scipy.signal.lfilter([1.0], [1.0, -rho], e, axis=1)
    # add the decaying memory of a stationary x_0 ~ N(0, 1/(1-rho^2))
    x += (rho ** np.arange(1, n + 1)) * rng.standard_normal((reps, 1)) / math.sqrt(1 - rho**2)
    return x


def exact_se(rho, n):
    s2 = 1.0 / (1.0 - rho**2)
    var = s2 / n * ((1 + rho) / (1 - rho) - 2 * rho * (1 - rho**n) / (n * (1 - rho) ** 2))
    return math.sqrt(var)


@pytest.mark.parametrize("rho,n", [(0.0, 4096), (0.5, 4096), (0.9, 8192), (0.97, 16384)])
def test_block_average_matches_the_ar1_standard_error(rho, n):
    rng = np.random.default_rng(int(rho * 100) + n)
    reps = 200
    x = ar1(rng, rho, n, reps)
    res = [block_average_detail(xx) for xx in x]
    se = np.array([r.std_error for r in res])
    means = np.array([r.mean for r in res])
    true = exact_se(rho, n)
    # the empirical spread of the 200 means agrees with the exact formula (checks the generator)
    assert means.std() == pytest.approx(true, rel=0.15)
    # the estimator: rms within 10 % of the exact value, and about 68 % coverage
    assert math.sqrt(np.mean(se**2)) == pytest.approx(true, rel=0.10)
    assert 0.55 <= np.mean(np.abs(means) < se) <= 0.80
    assert np.mean([r.converged for r in res]) > 0.95
    # the naive error (b = 1) underestimates by sqrt((1+rho)/(1-rho)) for correlated data
    if rho >= 0.5:
        naive = np.array([r.std_errors[0] for r in res])
        assert np.mean(naive) < 0.7 * true


def test_block_average_edge_cases():
    assert block_average(np.full(100, 3.0)) == (3.0, 0.0)
    m, se = block_average([1.0])
    assert m == 1.0 and math.isnan(se)
    short = block_average_detail(np.arange(10.0))
    assert short.block_sizes.tolist() == [1] and not short.converged
    for bad in ([], [[1.0, 2.0]], [1.0, math.nan]):
        with pytest.raises(ValueError, match="series"):
            block_average(bad)
    with pytest.raises(ValueError, match="min_blocks"):
        block_average(np.ones(10), min_blocks=1)


def test_summary_respects_equilibration():
    t = np.arange(11) * 0.1
    eta = np.where(t < 0.5, 100.0, 4.0)
    cols = {"strain": t, "eta": eta, "eta_hydro": eta - 1.0, "eta_interparticle": 0 * eta,
            "min_gap": np.linspace(0.1, -0.002, 11), "n_overlap": np.r_[np.zeros(10), 3.0],
            "n_near_contact": np.ones(11)}
    s = sio.make_summary(t, cols, equilibration=0.5, steps=110, wall_s=2.0, complete=True)
    assert s["eta_mean"] == 4.0 and s["eta_std_error"] == 0.0 and s["eta_samples"] == 6
    assert s["eta_hydro_mean"] == 3.0 and s["overlaps"] == 3
    assert s["min_gap"] == pytest.approx(-0.002)
    assert (s["steps"], s["wall_s"], s["complete"]) == (110, 2.0, True)
    s0 = sio.make_summary(t, {"strain": t}, equilibration=0.0, steps=1, wall_s=0.0, complete=False)
    assert s0["eta_mean"] is None and s0["min_gap"] is None
