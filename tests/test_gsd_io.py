"""GSD trajectories (``sdrepro.gsd_io``): read back by ``gsd.hoomd`` and freud.

* A short real run (the engine, N = 16) is read with ``gsd.hoomd.open`` and
  every frame is checked against ``trajectory.npz`` and ``timeseries.csv``.
* Pair counts: freud's AABB query on the GSD frames (HOOMD box with tilt
  ``xy = delta/h``) equals ``sdrepro.neighbors.pairs_within`` on the npz
  positions, pair by pair; on a large random configuration both are also
  checked against a brute-force search over explicit lattice images
  ``dr + n1 (hx, 0) + n2 (delta, hy)``, |n1|, |n2| <= 2, that uses neither.
  Flipping the sign of the tilt changes freud's pairs, so the check sees the
  sign convention.
* ``append`` is idempotent, appends only new frames, rebuilds a file that is
  not a prefix of the samples (resume past a partial write, another run's
  file, a torn file), and an interrupted and resumed run writes the same
  frames as an uninterrupted one.
"""
from __future__ import annotations

import json
import os
import shutil
import stat

import freud
import gsd.hoomd
import numpy as np
import pytest

from sdrepro import cli_run, gsd_io
from sdrepro import io as sio
from sdrepro.__main__ import main as sdrepro_main
from sdrepro.box import LeesEdwardsBox
from sdrepro.neighbors import pairs_within

SCENE = """\
name = "gsd"
duration = 0.3
sample_every = 0.05
checkpoint_every = 0.1
observers = ["positions", "velocities", "viscosity", "gaps", "steps"]

[particles]
n = 16
phi_a = 0.4
init = "random"
seed = 5

[flow]
shear_rate = 10.0

[effects.lubrication]
form = "singular"
cutoff = 3.0

[effects.electrostatic]
tau = 47.656

[integrator]
name = "ab4"
dt = 1e-2
"""


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("gsd")
    (d / "scene.toml").write_text(SCENE)
    assert cli_run.main_run([str(d / "scene.toml"), "--out", str(d / "run"), "--quiet"]) == 0
    return d


def _npz(run):
    with np.load(run / "trajectory.npz", allow_pickle=False) as z:
        return {k: np.array(z[k]) for k in z.files}


def _frames(path):
    with gsd.hoomd.open(str(path), "r") as f:
        return [f[k] for k in range(len(f))]


def test_every_frame_matches_trajectory_npz(run_dir):
    run = run_dir / "run"
    z = _npz(run)
    ts = sio.read_timeseries_csv(run / "timeseries.csv")
    h = float(z["box"][0])
    t, off = z["t"], z["offsets"]
    frames = _frames(run / "trajectory.gsd")
    assert len(frames) == len(t) == 7
    for k, fr in enumerate(frames):
        assert fr.configuration.step == k and fr.configuration.dimensions == 2
        box = np.asarray(fr.configuration.box, dtype=np.float64)
        assert np.array_equal(box, np.float32([h, h, 0.0, off[k] / h, 0.0, 0.0]))
        assert fr.log["sdrepro/strain"][0] == t[k]
        assert fr.log["sdrepro/lees_edwards_offset"][0] == off[k]
        for col in ("eta", "eta_hydro", "eta_interparticle", "min_gap", "n_overlap", "step"):
            assert fr.log[f"sdrepro/{col}"][0] == ts[col][k], col
        assert fr.log["sdrepro/eta"][0] == z["eta"][k]
        n = fr.particles.N
        assert n == 16 and list(fr.particles.types) == ["A"]
        assert np.all(fr.particles.diameter == 2.0)
        r = fr.log["particles/sdrepro/position"]
        assert r.dtype == np.float64 and r.shape == (n, 3) and np.all(r[:, 2] == 0.0)
        assert np.array_equal(fr.particles.position, r.astype(np.float32))
        # r + (h/2, h/2) - p is a whole lattice vector n1 (h, 0) + n2 (delta, h)
        d = r[:, :2] + 0.5 * h - z["positions"][k]
        n2 = d[:, 1] / h
        n1 = (d[:, 0] - n2 * off[k]) / h
        assert np.allclose(n2, np.round(n2), atol=1e-12)
        assert np.allclose(n1, np.round(n1), atol=1e-12)
        # inside HOOMD's box: fractional coordinates in [-1/2, 1/2)
        s2 = r[:, 1] / h
        s1 = (r[:, 0] - (off[k] / h) * r[:, 1]) / h
        assert np.all((s1 >= -0.5) & (s1 < 0.5) & (s2 >= -0.5) & (s2 < 0.5))
        v = fr.particles.velocity
        assert np.array_equal(v[:, :2], z["velocities"][k].astype(np.float32))
        assert np.all(v[:, 2] == 0.0)
        assert np.array_equal(fr.log["particles/sdrepro/omega"], z["omega"][k])
    # the schema record, in the GSD and in the other outputs
    with gsd.hoomd.open(str(run / "trajectory.gsd"), "r") as f:
        assert f.file.application.startswith("sdrepro ")
        assert f.file.schema == "hoomd" and tuple(f.file.schema_version) == (1, 4)
    rec = gsd_io.read_schema(run / "trajectory.gsd")
    assert rec["schema_version"] == sio.SCHEMA_VERSION and rec["units"]["length"].startswith("a ")
    assert int(z["schema_version"]) == sio.SCHEMA_VERSION
    assert json.loads(str(z["schema"]))["fields"]["positions"].endswith("[a]")
    for name in ("metadata.json", "summary.json"):
        doc = json.loads((run / name).read_text())
        assert doc["schema_version"] == sio.SCHEMA_VERSION and doc["units"] == sio.UNITS, name
    meta = json.loads((run / "metadata.json").read_text())
    assert set(ts) <= set(meta["fields"]["timeseries"])  # every csv column has its unit


def _margin_cutoff(dist, candidates, margin=1e-3):
    """The first candidate cutoff no pair distance comes within ``margin`` of (float32 safety)."""
    for c in candidates:
        if dist.size == 0 or np.min(np.abs(dist - c)) > margin:
            return c
    raise AssertionError("no cutoff with a margin")  # pragma: no cover


def _freud_pairs(box6, points, r_max):
    box = freud.box.Box.from_box(np.asarray(box6, dtype=np.float64), dimensions=2)
    nl = freud.locality.AABBQuery(box, points).query(
        points, dict(r_max=r_max, exclude_ii=True)).toNeighborList()
    return {(min(i, j), max(i, j)) for i, j in zip(nl.query_point_indices, nl.point_indices)}


def _package_pairs(positions, box, strain, r_max):
    i, j, _ = pairs_within(positions, box, strain, r_max)
    return set(zip(i.tolist(), j.tolist()))


def test_freud_pair_counts_equal_the_package_pair_search(run_dir):
    run = run_dir / "run"
    z = _npz(run)
    h = float(z["box"][0])
    box = LeesEdwardsBox(h, h)
    frames = _frames(run / "trajectory.gsd")
    crossing = flipped_differs = 0
    for k, fr in enumerate(frames):
        strain = float(z["t"][k])
        _, _, dr = pairs_within(z["positions"][k], box, strain, 0.5 * h)
        c = _margin_cutoff(np.hypot(dr[:, 0], dr[:, 1]), [3.5, 3.4, 3.3, 3.2, 3.1, 3.0])
        ours = _package_pairs(z["positions"][k], box, strain, c)
        theirs = _freud_pairs(fr.configuration.box, fr.particles.position, c)
        assert theirs == ours and len(ours) > 0, k
        y = z["positions"][k][:, 1]
        crossing += sum(abs(y[j] - y[i]) > 0.5 * h for i, j in ours)
        flip = np.array(fr.configuration.box, dtype=np.float64)
        flip[3] = -flip[3]
        flipped_differs += _freud_pairs(flip, fr.particles.position, c) != ours
    assert crossing > 0  # pairs across the sheared boundary were compared
    assert flipped_differs > 0  # the comparison sees the sign of the tilt


def _brute_force_pairs(x, hx, hy, delta, r_max):
    """Pairs closer than r_max over explicit lattice images (|n1|, |n2| <= 2)."""
    i, j = np.triu_indices(len(x), 1)
    dr = x[j] - x[i]
    best = np.full(len(i), np.inf)
    for n1 in range(-2, 3):
        for n2 in range(-2, 3):
            shift = np.array([n1 * hx + n2 * delta, n2 * hy])
            best = np.minimum(best, np.hypot(*(dr + shift).T))
    keep = best < r_max
    return set(zip(i[keep].tolist(), j[keep].tolist())), best


@pytest.mark.parametrize("strain", [0.17, -0.31, 0.83, 2.4])
def test_freud_and_package_agree_with_brute_force_on_a_large_sheared_cell(tmp_path, strain):
    """N = 400 (the package's cell-list path), uniform random centres, strains whose offsets
    are far from 0 and h/2."""
    rng = np.random.default_rng(11)
    h = 30.0
    box = LeesEdwardsBox(h, h)
    x = rng.uniform(0.0, h, (400, 2))
    delta = box.offset(strain)
    _, dist = _brute_force_pairs(x, h, h, delta, 4.0)
    c = _margin_cutoff(dist, [4.0, 3.9, 3.8, 3.7])
    brute, _ = _brute_force_pairs(x, h, h, delta, c)
    t = np.array([strain])
    gsd_io.append(tmp_path / "a.gsd", t, {"positions": x[None]}, {}, (h, h))
    (fr,) = _frames(tmp_path / "a.gsd")
    assert _package_pairs(x, box, strain, c) == brute
    assert _freud_pairs(fr.configuration.box, fr.particles.position, c) == brute
    assert len(brute) > 1000


def _synthetic(T, n=5, seed=0):
    rng = np.random.default_rng(seed)
    h = 8.0
    t = np.arange(T) * 0.05
    arrays = {"positions": rng.uniform(0, h, (T, n, 2)), "velocities": rng.normal(size=(T, n, 2)),
              "omega": rng.normal(size=(T, n))}
    cols = {"strain": t, "eta": 2.0 + rng.normal(size=T), "min_gap": rng.uniform(0, 1, T)}
    return t, arrays, cols, (h, h)


def _cut(T, data):
    t, arrays, cols, box = data
    return t[:T], {k: v[:T] for k, v in arrays.items()}, {k: v[:T] for k, v in cols.items()}, box


def _logs(path):
    return [(fr.log["sdrepro/strain"][0], fr.log["particles/sdrepro/position"].tobytes())
            for fr in _frames(path)]


def test_append_is_idempotent_and_appends_only_new_frames(tmp_path):
    f = tmp_path / "a.gsd"
    data = _synthetic(8)
    assert gsd_io.append(f, *_cut(3, data)) == 3
    before = f.read_bytes()
    assert gsd_io.append(f, *_cut(3, data)) == 0
    assert f.read_bytes() == before  # untouched
    assert gsd_io.append(f, *_cut(6, data)) == 3
    assert gsd_io.append(f, *_cut(8, data)) == 2
    ref = tmp_path / "ref.gsd"
    assert gsd_io.append(ref, *data) == 8
    assert _logs(f) == _logs(ref)


def test_append_rebuilds_a_file_that_is_not_a_prefix(tmp_path):
    f = tmp_path / "a.gsd"
    data = _synthetic(8)
    ref = tmp_path / "ref.gsd"
    gsd_io.append(ref, *data)
    # resumed from a checkpoint with 4 samples after a partial write of 6
    gsd_io.append(f, *_cut(6, data))
    assert gsd_io.append(f, *_cut(4, data)) == 4 and len(_frames(f)) == 4
    assert gsd_io.append(f, *data) == 4 and _logs(f) == _logs(ref)
    # another run's file at the same strains
    other = tmp_path / "other.gsd"
    gsd_io.append(other, *_cut(5, _synthetic(8, seed=1)))
    assert gsd_io.append(other, *data) == 8 and _logs(other) == _logs(ref)
    # a file torn by a kill: its tail cut off
    torn = tmp_path / "torn.gsd"
    gsd_io.append(torn, *_cut(5, data))
    raw = torn.read_bytes()
    torn.write_bytes(raw[: len(raw) // 2])
    assert gsd_io.append(torn, *data) == 8 and _logs(torn) == _logs(ref)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gsd", "other.gsd", "ref.gsd",
                                                          "torn.gsd"]  # no temp files left
    # no positions: nothing written
    t, arrays, cols, box = data
    assert gsd_io.append(tmp_path / "none.gsd", t, {}, cols, box) == 0
    assert not (tmp_path / "none.gsd").exists()
    with pytest.raises(ValueError, match="columns: 'eta'"):
        gsd_io.append(tmp_path / "bad.gsd", t, arrays, {"eta": cols["eta"][:3]}, box)


@pytest.mark.parametrize("umask", [0o022, 0o027, 0o002])
def test_gsd_file_follows_the_umask(tmp_path, umask):
    old = os.umask(umask)
    try:
        gsd_io.append(tmp_path / "a.gsd", *_cut(2, _synthetic(2)))
        gsd_io.append(tmp_path / "a.gsd", *_synthetic(4))  # rebuilt: mode from the umask too
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(tmp_path / "a.gsd").st_mode) == 0o666 & ~umask


def test_interrupted_and_resumed_run_writes_the_same_frames(run_dir, monkeypatch):
    from sdrepro import engine

    original = engine.Simulation.step
    fired = []

    def step(self, *a, **k):
        if not fired and self.state.strain > 0.17:
            fired.append(self.state.strain)
            raise KeyboardInterrupt
        return original(self, *a, **k)

    monkeypatch.setattr(engine.Simulation, "step", step)
    cut = run_dir / "cut"
    scene = str(run_dir / "scene.toml")
    assert cli_run.main_run([scene, "--out", str(cut), "--quiet"]) == 1 and fired
    assert len(_frames(cut / "trajectory.gsd")) == 4  # the partial write past the checkpoint
    assert cli_run.main_run([scene, "--out", str(cut), "--quiet", "--resume"]) == 0
    a, b = _frames(run_dir / "run" / "trajectory.gsd"), _frames(cut / "trajectory.gsd")
    assert len(a) == len(b) == 7
    for fa, fb in zip(a, b):
        assert np.array_equal(fa.particles.position, fb.particles.position)
        assert np.array_equal(fa.configuration.box, fb.configuration.box)
        assert sorted(fa.log) == sorted(fb.log)
        for key in fa.log:
            assert np.array_equal(fa.log[key], fb.log[key], equal_nan=True), key


def test_export_converts_an_existing_run(run_dir, tmp_path, capsys):
    src = run_dir / "run"
    old = tmp_path / "old"
    shutil.copytree(src, old)
    (old / "trajectory.gsd").unlink()  # a run made before the GSD writer
    assert sdrepro_main(["export", str(old), "--gsd"]) == 0
    assert "7 frames" in capsys.readouterr().out
    a, b = _frames(src / "trajectory.gsd"), _frames(old / "trajectory.gsd")
    for fa, fb in zip(a, b):
        assert np.array_equal(fa.particles.position, fb.particles.position)
        for key in fa.log:
            assert np.array_equal(fa.log[key], fb.log[key], equal_nan=True), key
    other = tmp_path / "x.gsd"
    assert sdrepro_main(["export", str(old), "--gsd", "--out", str(other)]) == 0
    assert len(_frames(other)) == 7
    # bad input: exit 2, naming the argument
    assert sdrepro_main(["export", str(old)]) == 2
    assert "add --gsd" in capsys.readouterr().err
    assert sdrepro_main(["export", str(tmp_path / "nope"), "--gsd"]) == 2
    assert "RUN:" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert sdrepro_main(["export", str(empty), "--gsd"]) == 2
    assert "holds no trajectory.npz" in capsys.readouterr().err


def test_float32_positions_stay_inside_the_box_at_its_edges():
    """Centres a hair below an upper edge round onto it in float32; they are moved one ulp in."""
    h, delta = 10.0, 3.7
    eps = 1e-9
    p = np.array([[h - eps, 5.0], [4.0, h - eps], [h - eps, h - eps], [0.0, 0.0]])
    gsd_frame = gsd_io.make_frame(0, (h, h), delta, p)
    r32 = gsd_frame.particles.position.astype(np.float64)
    xy = delta / h
    s2 = r32[:, 1] / h
    s1 = (r32[:, 0] - xy * r32[:, 1]) / h
    assert np.all((s1 >= -0.5) & (s1 < 0.5) & (s2 >= -0.5) & (s2 < 0.5))
    exact = gsd_frame.log["particles/sdrepro/position"]
    assert np.max(np.abs(r32 - exact)) < 1e-5  # within float32 resolution at |r| ~ h/2
