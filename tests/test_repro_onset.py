"""Quick reproduction cases for the onset of disorder (paper section 3.2; issue 7 item 8).

Short real-engine runs (N = 25, the paper's system):

* a lattice perturbed in y by 1e-4 a (seeded) sheared at 100 s^-1 with the
  overlap repulsion on (``scenes/paper-n25-12.toml``) for 22 strain units:
  (a) Delta y_D of an in-layer pair grows exponentially with a positive
  fitted rate over the linear stage, of the order of the stability
  analysis's eigenvalue (0.156 at 100 s^-1, figure 12: same order of
  magnitude, claim S6's reading); (b) once the perturbation has grown to O(1)
  the doublet rule of :mod:`sdrepro.analysis.doublets` (upstream member
  above, clockwise mean rotation) finds at least one doublet, and an
  oscillating, unperturbed sliding layer has none;
* the lattice sheared at 12 s^-1 (``scenes/paper-n25-12.toml``, the figure-9
  rate) for 12 strain units, sliding layers: adjacent layers pass each other
  once per strain unit (relative velocity gdot R0 over an in-layer period
  R0), so the Fourier pipeline (mean motion removed, Hann window, 10 samples
  per unit) must find f = 1 (claim F1's value) for particle 0 (the one the
  figure-9 script picks when there is no doublet) and for most particles.
  The middle layer (particles 10-14, at the mean y) is the exception: by the
  up-down symmetry of the five layers its y response at f = 1 cancels.

The runs are made once per module (fixtures). Under NUMBA_DISABLE_JIT the
engine is far too slow for these runs: skipped there, with the reason. Two
synthetic cases check the scripts' own rules (pair choice, window placement).
"""
from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from sdrepro.analysis import Trajectory
from sdrepro.analysis import doublets as doub
from sdrepro.analysis import fourier as four
from sdrepro.analysis import growth as grow
from sdrepro.analysis.trajectory import pair_separations
from sdrepro.cli_run import build_initial_state, main_run
from sdrepro.scene import load_scene

REPO = Path(__file__).resolve().parents[1]
SUPERCRITICAL = REPO / "scenes" / "paper-n25-12.toml"

#: Least stable eigenvalue of the section 3.3 layer model at 100 s^-1 with
#: the near-field lubrication (results of ``make stability``, figure 12):
#: sigma_r = 0.1563 [gdot]. S6 asks for the same order of magnitude.
SIGMA_STABILITY_100 = 0.1563

pytestmark = pytest.mark.reproduction
needs_jit = pytest.mark.skipif(
    os.environ.get("NUMBA_DISABLE_JIT") == "1",
    reason="real-engine runs of 12-22 strain units need the numba kernels")

sys.path.insert(0, str(REPO / "reproductions"))
import _onset_common as oc  # noqa: E402
import figure9_10  # noqa: E402


def _run(tmp: Path, scene: Path, sets: dict) -> Trajectory:
    args = [str(scene), "--out", str(tmp), "--quiet", "--force"]
    for k, v in sets.items():
        args += ["--set", f"{k}={v}"]
    assert main_run(args) == 0
    with np.load(tmp / "trajectory.npz") as d:
        return Trajectory.from_arrays(d["t"] - d["t"][0], d["positions"], d["box"], d["offsets"],
                                      eta=d["eta"])


@pytest.fixture(scope="module")
def perturbed_100(tmp_path_factory) -> Trajectory:
    tmp = tmp_path_factory.mktemp("p100")
    lattice = build_initial_state(load_scene(SUPERCRITICAL))
    x = np.array(lattice.positions, dtype=float)
    rng = np.random.default_rng(7)
    x[:, 1] += 1e-4 * rng.standard_normal(x.shape[0])
    np.savez(tmp / "start.npz", positions=x)
    return _run(tmp / "run", SUPERCRITICAL, {"flow.shear_rate": 100.0, "duration": 22.0,
                                             "particles.init": "file",
                                             "particles.path": tmp / "start.npz",
                                             "checkpoint_every": 22.0})


@pytest.fixture(scope="module")
def sliding_12(tmp_path_factory) -> Trajectory:
    return _run(tmp_path_factory.mktemp("s12"), SUPERCRITICAL, {"duration": 12.0,
                                                                "checkpoint_every": 12.0})


def _in_layer_tracks(traj: Trajectory):
    ii, jj, dr = pair_separations(traj.positions[0], traj.offsets[0], traj.hx, traj.hy)
    r = np.hypot(dr[:, 0], dr[:, 1])
    cand = np.flatnonzero((r < 2.5) & (np.abs(dr[:, 1]) < 1.0))
    return [doub.track_pair(traj, int(ii[c]), int(jj[c])) for c in cand]


@needs_jit
def test_delta_y_grows_exponentially_at_100(perturbed_100):
    tracks = _in_layer_tracks(perturbed_100)
    assert len(tracks) == 25            # 5 layers of 5: each particle has 2 in-layer neighbours
    best = max(tracks, key=lambda tr: tr.delta_y[np.searchsorted(tr.t, 8.0)])
    # linear stage: from the perturbation (1e-4) until Delta y first exceeds 0.1
    stop = float(best.t[np.flatnonzero(best.delta_y > 0.1)[0]])
    assert stop > 5.0
    fit = grow.fit_exponential(best.t, best.delta_y, 0.0, stop)
    assert fit.rate > 0.0
    assert fit.r2 >= 0.8                # the layer-passing oscillation rides on the growth
    assert fit.decades >= 1.5
    assert SIGMA_STABILITY_100 / 10 <= fit.rate <= 10 * SIGMA_STABILITY_100


@needs_jit
def test_doublets_form_after_growth_at_100(perturbed_100):
    found = doub.find_doublets(perturbed_100, 8.0, 22.0)
    assert found, "no doublet in 8 <= t <= 22 after the perturbation has grown"
    best = doub.select_doublet(found)
    assert best.net_rotation_deg >= 10.0
    assert np.mean(best.separation[:, 1]) < 0.0     # upstream member above
    assert best.rotation_rate < 0.0                  # clockwise on average


@needs_jit
def test_sliding_layers_have_no_doublets_and_pass_once_per_strain(sliding_12):
    assert doub.find_doublets(sliding_12, 2.0, 12.0) == []
    dominant = []
    for p in range(sliding_12.n_particles):
        t, y = four.cross_stream_trajectory(sliding_12, p)
        assert np.ptp(y[t >= 2.0]) < 0.5    # the layers stay ordered
        f, amp = four.amplitude_spectrum(t, y, 2.0, 10.0)
        dominant.append(four.dominant_frequency(f, amp, f_max=2.0))
    near_one = [math.isclose(v, 1.0, abs_tol=0.05) for v in dominant]
    assert near_one[0], dominant
    assert sum(near_one) >= 15, dominant


def _synthetic(pairs_dy):
    """Two layers of 4 particles (spacing 2.2, layers 5 apart) in an 8.8 x 10 cell;
    ``pairs_dy(t)`` moves particle 1 in y, so the pair (0, 1) opens."""
    t = np.arange(0.0, 20.0, 0.1)
    base = np.array([[1.1 + 2.2 * k, 2.5 + 5.0 * m] for m in range(2) for k in range(4)])
    pos = np.repeat(base[None], t.size, axis=0)
    pos[:, 1, 1] += pairs_dy(t)
    return Trajectory.from_arrays(t, pos, (8.8, 10.0), offsets=np.zeros(t.size))


def test_choose_doublet_without_onset_takes_the_pair_that_opened():
    traj = _synthetic(lambda t: -1e-6 * np.exp(0.5 * t))
    track, how, found = oc.choose_doublet(traj, None)
    assert how == "pre-onset pair" and found == []
    assert set(track.members) == {0, 1}
    fit = grow.growth_window(track.t, track.delta_y)
    assert math.isclose(fit.rate, 0.5, rel_tol=1e-6)


def test_fourier_windows_follow_the_onset_or_the_run_end():
    w, _ = figure9_10.windows_for(500.0, 330.0)
    assert w == [(220.0 + 10 * i, 270.0 + 10 * i) for i in range(5)]       # eq. (9)
    w, _ = figure9_10.windows_for(500.0, 400.0)
    assert w[0] == (290.0, 340.0)                                         # shifted by 70
    w, note = figure9_10.windows_for(100.0, None)
    assert w[-1][1] == 100.0 and w[0] == (10.0, 60.0) and "no usable onset" in note


def _fake_run(length: float):
    t = np.arange(0.0, length + 1e-9, 1.0)
    traj = Trajectory.from_arrays(t, np.zeros((t.size, 2, 2)), (10.0, 10.0), np.zeros(t.size),
                                  None, np.full(t.size, 4.0))
    return oc.RunData("fake", Path("/nonexistent"), traj, 0.0, 0.0, False)


@pytest.mark.parametrize("onset_at,expected", [
    (None, [500.0, 600.0, 700.0, 800.0, 900.0, 1000.0]),  # never: extended to the cap
    (520.0, [500.0, 600.0]),                               # not seen by 500: +100; seen, 600 >= 580
    (330.0, [500.0]),                                      # onset well inside: no extension
    (470.0, [500.0, 530.0]),                               # onset near the end: to onset + 60
])
def test_supercritical_extends_until_onset_is_observed(monkeypatch, tmp_path, onset_at, expected):
    """Section 3.2 "run sufficiently long ... that the onset could be observed":
    the extension rule of ``_onset_common.supercritical`` asks the run store
    for these lengths (base 500 at 12 s^-1, cap 2 x 500)."""
    asked = []

    def fake_ensure(runs, name, scene, quiet=True):
        asked.append(scene["duration"])
        return _fake_run(scene["duration"])

    def fake_onset(run, eta0):
        return onset_at if onset_at is not None and run.traj.t[-1] >= onset_at else None

    monkeypatch.setattr(oc, "ensure", fake_ensure)
    monkeypatch.setattr(oc, "onset_of", fake_onset)
    monkeypatch.setattr(oc.store, "stored_duration", lambda d: None)
    start = _fake_run(10.0)
    start = oc.RunData("start", tmp_path, start.traj, 0.0, 0.0, True)
    oc.supercritical(tmp_path, "standard", 12.0, start)
    assert asked == expected
    asked.clear()
    oc.supercritical(tmp_path, "quick", 12.0, start)  # quick: never extended
    assert asked == [oc.DURATIONS["quick"][12.0]]


def test_figure15_starts_from_the_highest_ordered_rate(monkeypatch, tmp_path):
    """Section 3.4: the supercritical runs start "at the highest shear rate for which the
    sliding layer microstructure was maintained": the rate just below the sequential
    protocol's order-to-disorder transition (the paper's 10 / 15 s^-1 when unknown)."""
    import figure3
    import figure15_16 as f15

    outcome = {0.1: True, 0.2: False, 0.5: False, 1.0: False, 2.0: False, 5.0: False,
               10.0: False, 12.0: True, 15.0: True}

    def seq(n, g, fid):
        d = tmp_path / f"{n}_{g:g}"
        d.mkdir(exist_ok=True)
        if g in outcome:
            (d / "summary.json").write_text("{}")
        else:
            (d / "summary.json").unlink(missing_ok=True)
        return d

    monkeypatch.setattr(oc, "sequential_run", seq)
    monkeypatch.setattr(oc.store, "load_run", lambda d: d)
    def analyse(d, n=25):  # True: disordered, False: kept its layers, "never": never ordered
        o = outcome[float(d.name.split("_")[1])]
        return {"disordered": o is True, "ordered": o is False}

    monkeypatch.setattr("sdrepro.protocols.sequential.analyse_run", analyse)
    assert f15.highest_ordered_rate(36, "standard") == 10.0
    outcome[12.0] = False
    assert f15.highest_ordered_rate(36, "standard") == 12.0
    outcome.update({12.0: False, 15.0: False})
    assert f15.highest_ordered_rate(36, "standard") == 15.0  # no transition: highest ordered
    del outcome[12.0], outcome[15.0]  # protocol stopped at 10 (figure14 --max-rate 10)
    assert f15.highest_ordered_rate(36, "standard") == 10.0
    outcome.clear()  # no stored runs: the paper's rate
    assert f15.highest_ordered_rate(36, "standard") == f15.START_RATE[36]
    outcome.update({0.1: True, 0.2: True})  # only disordered runs stored: the paper's rate
    assert f15.highest_ordered_rate(36, "standard") == f15.START_RATE[36]
    # N = 81's protocol: a random start that never orders (neither disordered nor ordered),
    # a disordered 0.2 1/s run, then layers from 0.5 to 10 1/s: not a transition at 0.2
    outcome.clear()
    outcome.update({0.1: "never", 0.2: True, 0.5: False, 1.0: False, 2.0: False, 5.0: False,
                    10.0: False})
    assert f15.highest_ordered_rate(81, "standard") == 10.0
    assert f15.highest_ordered_rate(36, "quick") == f15.START_RATE[36]


def test_onset_scripts_turn_an_interrupted_run_into_exit_1(capsys):
    """An interrupted run (RunFailed, checkpoint kept) ends the script with exit code 1 and
    the resume hint instead of a traceback."""
    def interrupted():
        raise oc.store.RunFailed(Path("/tmp/run"), 1, "/tmp/run: sdrepro run exited with code 1")

    assert oc.run_main(interrupted) == 1
    assert "rerun the same command to resume" in capsys.readouterr().err
    assert oc.run_main(lambda: 0) == 0


@pytest.mark.parametrize("fig", ["figure6", "figure7", "figure8", "figure9", "figure15"])
def test_onset_scripts_keep_each_fidelity_in_its_own_folders(fig):
    """Standard writes results/<figure> and results/onset_runs (what the make targets use);
    quick and paper get their own folders, so a quick look never replaces standard verdicts
    or runs; --out / --runs override both (``base_parser`` + ``output_dirs``, which every
    onset script uses)."""
    p = oc.base_parser("test", fig)
    assert oc.output_dirs(p.parse_args([])) == (REPO / "results" / fig, oc.DEFAULT_RUNS)
    out_q, runs_q = oc.output_dirs(p.parse_args(["--fidelity", "quick"]))
    assert out_q == REPO / "results" / f"{fig}-quick" and runs_q == REPO / "results" / "onset_runs-quick"
    given = p.parse_args(["--fidelity", "paper", "--out", "/tmp/o", "--runs", "/tmp/r"])
    assert oc.output_dirs(given) == (Path("/tmp/o"), Path("/tmp/r"))
