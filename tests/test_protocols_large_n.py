"""The large-N growth protocol (issue 17 item 5; :mod:`sdrepro.protocols.large_n`).

Its spec names every bad field before any run; a tiny real run (N = 16, a few strain units)
goes through every stage: the lattice start, its perturbed copy, supercritical segments
each stored complete (the second resumes the first), and the pair analysis; the script
writes its files. The N = 400 run itself is ``make large-n`` (an hour and more).
"""
from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sdrepro import io as sdio
from sdrepro.analysis.trajectory import Trajectory
from sdrepro.protocols import onset as po
from sdrepro.protocols.large_n import LargeNSpec, analyse, layer_breakup, run_large_n

REPO = Path(__file__).resolve().parents[1]

needs_jit = pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT") == "1",
                               reason="real engine runs: far too slow without numba")


@pytest.mark.parametrize("kw, field", [
    (dict(n=15), "n"), (dict(n=1), "n"), (dict(rate=0.0), "rate"), (dict(segment=-1.0), "segment"),
    (dict(perturbation=float("nan")), "perturbation"), (dict(start_length=2.5), "start_length"),
    (dict(history=0), "history"), (dict(after_onset=-1.0), "after_onset"), (dict(fidelity="best"), "fidelity"),
])
def test_bad_spec_names_the_field(kw, field):
    with pytest.raises(ValueError, match=f"^{field}:"):
        LargeNSpec(**kw)


@needs_jit
def test_tiny_run_goes_through_every_stage(tmp_path):
    spec = LargeNSpec(n=16, start_length=2.0, segment=1.5, max_strain=3.0, fidelity="quick",
                      results=tmp_path, quiet=True)
    res = run_large_n(spec)
    assert [s["length"] for s in res.segments] == [1.5, 3.0]  # no onset: every segment
    assert res.strain == pytest.approx(3.0) and res.onset is None
    assert [s["strain_reached"] for s in res.segments] == pytest.approx([1.5, 3.0])
    runs = spec.folder / "runs"
    files = list((runs / "starts").rglob("*.npz"))
    assert len(files) == 1 and files[0].parent.name == "p1e-06"
    # the perturbed start is the start run's final state displaced by ~N(0, 1e-6 a)
    d = np.load(files[0])["positions"] - sdio.load_final_positions(runs / "n16_gdot_10_lattice_2", 16)
    assert 0.5e-6 < d.std() < 2e-6
    assert len(res.t) == len(res.delta_y) > 10 and res.pair[0] != res.pair[1]
    assert not any(seg["reused"] for seg in res.segments)
    again = run_large_n(spec)  # everything stored: one reused run of the stored length
    assert [(seg["length"], seg["reused"]) for seg in again.segments] == [(3.0, True)]
    np.testing.assert_array_equal(again.delta_y, res.delta_y)
    longer = run_large_n(dataclasses.replace(spec, max_strain=4.5))  # extends, from 3.0 on
    assert [(seg["length"], seg["reused"]) for seg in longer.segments] == [(3.0, True), (4.5, False)]
    assert longer.strain == pytest.approx(4.5)
    np.testing.assert_array_equal(longer.delta_y[:len(res.delta_y)], res.delta_y)
    json.dumps(res.to_json(), default=str)
    # layers intact, no onset: the pre-onset pair, no reference time
    assert res.breakup is None and res.pair_reference is None and res.how == "pre-onset pair"
    # the analysis of the stored run read back from its directory (tools/large_n_analyse.py)
    run_dir = runs / "n16_gdot_20_from_n16_gdot_10_lattice_2_p1e-06_h01"
    again_a = analyse(po.load_run(run_dir), res.eta0, 16)
    assert again_a["pair"] == longer.pair and again_a["pair_reference"] is None
    np.testing.assert_array_equal(again_a["delta_y"], longer.delta_y)


@needs_jit
def test_script_writes_its_files(tmp_path):
    """The script runs N and, by the same protocol, the reference N = 25, at ``--rate``, and
    writes both under the tag of N and the rate."""
    proc = subprocess.run([sys.executable, str(REPO / "reproductions" / "large_n.py"), "--n", "16",
                           "--rate", "25", "--max-strain", "1.5", "--segment", "1.5", "--results", str(tmp_path),
                           "--quiet", "--no-plot"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=600, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = tmp_path / "large_n"
    rec = json.loads((out / "large_n_n16_gdot_25.json").read_text())
    assert rec["spec"]["n"] == 16 and rec["spec"]["rate"] == 25.0 and rec["strain"] == pytest.approx(1.5)
    assert rec["reference"]["spec"]["n"] == 25 and rec["reference"]["strain"] == pytest.approx(1.5)
    assert rec["figure8_n25"] is None  # no figure 8 results under this root
    for f in ("growth_n16_gdot_25.csv", "eta_n16_gdot_25.csv", "growth_n25_gdot_25.csv"):
        assert (out / f).is_file()
    assert "N = 16, 25 1/s" in proc.stdout and "N = 25, 25 1/s" in proc.stdout


def _layers_then_gas(t_break: float, t_end: float, n: int, dt: float = 0.1, seed: int = 0):
    """A synthetic trajectory: sqrt(N) exact layers (psi = 1) until ``t_break``, then uniform
    random positions (psi ~ N^-1/2), eta 4 then 6 + noise."""
    rng = np.random.default_rng(seed)
    m = int(np.sqrt(n))
    h = 2.0 * m  # cell side [a]
    t = np.round(np.arange(0.0, t_end + dt / 2, dt), 10)
    grid = np.array([((i + 0.5) * h / m, (j + 0.5) * h / m) for j in range(m) for i in range(m)])
    pos = np.empty((len(t), n, 2))
    eta = np.empty(len(t))
    for k, tk in enumerate(t):
        if tk < t_break:
            pos[k] = grid + np.column_stack([rng.uniform(-0.3, 0.3, n), np.zeros(n)])  # x only: psi = 1
            eta[k] = 4.0
        else:
            pos[k] = rng.uniform(0.0, h, (n, 2))
            eta[k] = 6.0 + rng.normal(0.0, 0.1)
    return Trajectory.from_arrays(t, pos, (h, h), eta=eta)


def test_layer_breakup_finds_the_break_and_the_eta_after_it():
    """On a trajectory built with exact layers until strain 10 and a random gas after (psi
    known by construction), the breakup starts at the first gas sample and eta-bar after it is
    the gas's eta (6, noise 0.1), not the layers' 4."""
    traj = _layers_then_gas(10.0, 30.0, n=400)
    res = layer_breakup(traj, 400)
    assert res is not None
    assert res["start"] == pytest.approx(10.0)
    assert res["end"] == pytest.approx(30.0)
    assert res["psi_min"] < 0.2
    assert res["eta_mean"] == pytest.approx(6.0, abs=0.05)
    assert 0 < res["eta_err"] < 0.1
    # eta 6 stays below 2 eta_0 = 8: no onset, so the pair is chosen at the breakup
    a = analyse(po.RunData("synthetic", Path("."), traj, 0.0, 0.0, True), 4.0, 400)
    assert a["onset"] is None and a["pair_reference"] == "breakup" and a["breakup"]["start"] == pytest.approx(10.0)


def test_layer_breakup_none_for_layers_and_for_a_short_break():
    """Layers throughout, or a gas for less than min_disordered_strain (5) at the end: no breakup."""
    assert layer_breakup(_layers_then_gas(99.0, 20.0, n=400), 400) is None
    assert layer_breakup(_layers_then_gas(17.0, 20.0, n=400), 400) is None
