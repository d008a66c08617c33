"""Tests of sdrepro.evaluate: synthetic inputs built to satisfy (or to
break) each claim give pass (or miss) verdicts with the bands of
reference_data/claims.toml.

The synthetic data follow the paper's descriptions (sections 3.1, 3.2, 3.4):
ordered sliding layers on a square lattice with spacing R0 = (pi/0.74)^(1/2),
disordered states as uniform random positions, eta ~ 4 ordered and ~25
disordered, Delta y_D growing exponentially from 1e-10 and saturating at 1.
"""
import math

import numpy as np
import pytest

from sdrepro.evaluate import (critical_shear_rate, lowest_disordering_rate, evaluate_doublets, evaluate_fourier,
                                       evaluate_microstructure, evaluate_onset, evaluate_system_size)
from sdrepro.analysis.trajectory import Trajectory
from conftest import le_wrap  # the independent Lees-Edwards wrap of the analysis tests

R0 = math.sqrt(math.pi / 0.74)
NSIDE = 5
H = NSIDE * R0
INF = math.inf
NO_DEVIATIONS = {}


def verdicts(vs):
    return {v.claim_id: v.verdict for v in vs}


def lattice(t, theta=None, pair=(14, 19)):
    ix, iy = np.meshgrid(np.arange(NSIDE), np.arange(NSIDE), indexing="ij")
    x0, y0 = (ix.ravel() + 0.5) * R0, (iy.ravel() + 0.5) * R0
    x = x0[None, :] + y0[None, :] * t[:, None]
    y = np.broadcast_to(y0, x.shape).copy()
    if theta is not None:
        u, d = pair
        cx = 0.5 * (x[:, u] + x[:, d])
        half = 0.5 * R0 * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        x[:, u], y[:, u] = cx - half[:, 0], y0[u] - half[:, 1]
        x[:, d], y[:, d] = cx + half[:, 0], y0[u] + half[:, 1]
    return le_wrap(np.stack([x, y], axis=-1), t, H, H)


def clusters(rng, box, axis_deg=135.0):
    """4 near-contact pairs along axis_deg +- 8 deg in the lower-left quarter of a
    (box x box) cell, 17 well-separated fillers (gaps >= 0.5) in its upper half."""
    pos = []
    for k in range(4):
        c = np.array([(k % 2 + 0.5) * box / 4, (k // 2 + 0.5) * box / 4])
        th = np.radians(axis_deg + rng.uniform(-8, 8))
        half = 1.0025 * np.array([math.cos(th), math.sin(th)])
        pos += [c - half, c + half]
    slots = [(1.0 + 2.5 * i, box / 2 + 1.5 + 2.5 * j) for j in range(3) for i in range(8)]
    pos += [np.array(s) for s in slots[:17]]
    return np.array(pos)


@pytest.fixture(scope="module")
def micro_runs():
    rng = np.random.default_rng(50)
    t = np.arange(0.0, 200.0, 1.0)
    runs = {10.0: Trajectory.from_arrays(t, lattice(t), (H, H)),
            INF: Trajectory.from_arrays(t, rng.uniform(0, H, (t.size, 25, 2)), (H, H))}
    p12 = lattice(t)
    for a, b in ((50.0, 80.0), (120.0, 150.0)):
        sel = (t >= a) & (t < b)
        p12[sel] = rng.uniform(0, H, (np.count_nonzero(sel), 25, 2))
    runs[12.0] = Trajectory.from_arrays(t, p12, (H, H))
    # 15 s^-1: random, except clusters along the compressive axis around the
    # eta maximum; a cell twice as large leaves room for well-separated fillers
    p15 = rng.uniform(0, 2 * H, (t.size, 25, 2))
    eta15 = 20.0 + rng.normal(0, 1.0, t.size)
    eta15[89] = 150.0
    for k in (88, 89, 90):
        p15[k] = clusters(rng, 2 * H)
    runs[15.0] = Trajectory.from_arrays(t, p15, (2 * H, 2 * H), eta=eta15)
    return runs


def test_microstructure_claims_pass_on_layered_vs_random(micro_runs):
    got = verdicts(evaluate_microstructure(micro_runs, layer_spacing=R0, n_layers=NSIDE,
                                           deviations=NO_DEVIATIONS))
    assert got == {"G1_layers_at_10": "pass", "G2_disordered_at_15": "pass",
                   "G3_intermittent_at_12": "pass", "G4_clusters": "pass"}


def test_microstructure_claims_miss_when_10_is_disordered(micro_runs):
    runs = dict(micro_runs)
    runs[10.0] = runs[INF]
    got = verdicts(evaluate_microstructure(runs, layer_spacing=R0, n_layers=NSIDE, deviations=NO_DEVIATIONS))
    assert got["G1_layers_at_10"] == "miss"
    assert got["G2_disordered_at_15"] == "miss"      # L1(15, inf) no longer below L1(15, 10)
    assert got["G3_intermittent_at_12"] == "miss"


def test_g4_misses_clusters_along_extensional_axis(micro_runs):
    rng = np.random.default_rng(57)
    tr = micro_runs[15.0]
    pos = tr.positions.copy()
    for k in (88, 89, 90):
        pos[k] = clusters(rng, 2 * H, axis_deg=45.0)
    runs = {15.0: Trajectory.from_arrays(tr.t, pos, (2 * H, 2 * H), eta=tr.eta)}
    got = verdicts(evaluate_microstructure(runs, layer_spacing=R0, n_layers=NSIDE, deviations=NO_DEVIATIONS))
    assert got == {"G4_clusters": "miss"}


def eta_run(t, intervals, rng, peak=120.0):
    eta = 4.0 + 0.3 * np.sin(2 * np.pi * t) + rng.normal(0, 0.1, t.size)
    for a, b in intervals:
        sel = (t >= a) & (t < b)
        eta[sel] = 25.0 * np.exp(rng.normal(0, 0.3, np.count_nonzero(sel)))
        eta[np.flatnonzero(sel)[len(np.flatnonzero(sel)) // 2]] = peak
    return eta


@pytest.fixture(scope="module")
def onset_inputs():
    rng = np.random.default_rng(51)
    t = np.arange(0.0, 500.0, 0.1)
    runs = {12.0: (t, eta_run(t, [(330.0, 360.0), (420.0, 500.0)], rng)),
            15.0: (t, eta_run(t, [(200.0, 500.0)], rng)),
            20.0: (t, eta_run(t, [(120.0, 500.0)], rng)),
            100.0: (t, eta_run(t, [(50.0, 500.0)], rng))}
    t7 = np.arange(0.0, 600.0, 0.1)
    o7 = {"ordered_start": (t7, eta_run(t7, [], rng)), "random_start": (t7, eta_run(t7, [(0.0, 150.0)], rng))}
    tt = np.arange(270.0, 350.0, 0.1)
    theta = -np.radians(np.clip(tt - 280.0, 0.0, None) * 90.0 / 50.0)
    tr12 = Trajectory.from_arrays(tt, lattice(tt, theta), (H, H))
    return runs, o7, tr12


def test_onset_claims_pass(onset_inputs):
    runs, o7, tr12 = onset_inputs
    vs = evaluate_onset(runs, o7_runs=o7, trajectory_12=tr12, deviations=NO_DEVIATIONS)
    got = verdicts(vs)
    assert set(got) == {"O1_ordered_eta", "O2_disordered_eta_peak", "O3_onset_12", "O4_onset_100",
                        "O5_onset_monotone", "O6_reorder_12", "O7_order_is_preferred_at_10",
                        "O8_doublet_rotation"}
    assert all(v == "pass" for v in got.values()), got
    by_id = {v.claim_id: v for v in vs}
    assert by_id["O3_onset_12"].value == pytest.approx(330.0, abs=0.3)
    assert by_id["O8_doublet_rotation"].value == pytest.approx(50.0, abs=0.1)


def test_onset_claims_miss_when_not_monotone_and_never_reordering(onset_inputs):
    runs, o7, _ = onset_inputs
    rng = np.random.default_rng(52)
    t = runs[12.0][0]
    bad = dict(runs)
    bad[12.0] = (t, eta_run(t, [(100.0, 500.0)], rng))        # earlier than at 15 and 20, no return
    bad_o7 = dict(o7)
    bad_o7["ordered_start"] = (o7["ordered_start"][0], eta_run(o7["ordered_start"][0], [(500.0, 600.0)], rng))
    got = verdicts(evaluate_onset(bad, o7_runs=bad_o7, deviations=NO_DEVIATIONS))
    assert got["O3_onset_12"] == "miss"
    assert got["O5_onset_monotone"] == "miss"
    assert got["O6_reorder_12"] == "miss"
    assert got["O7_order_is_preferred_at_10"] == "miss"


def growth_series(sigma, rng, t_max=None, noise=0.1, dt=0.1):
    t_break = math.log(1e10) / sigma
    t = np.arange(0.0, t_max if t_max is not None else 1.5 * t_break, dt)
    return t, np.minimum(1e-10 * np.exp(sigma * t), 1.0) * np.exp(rng.normal(0, noise, t.size))


RATES = {12.0: 0.05, 15.0: 0.08, 20.0: 0.12, 30.0: 0.2, 100.0: 0.4}


def test_doublet_claims_pass():
    rng = np.random.default_rng(53)
    dy = {g: growth_series(s, rng) for g, s in RATES.items()}
    check = {30.0: (dy[30.0], growth_series(0.2, rng, t_max=75.0)),
             100.0: (dy[100.0], growth_series(0.4, rng, t_max=40.0))}
    vs = evaluate_doublets(dy, dt_check=check, deviations=NO_DEVIATIONS)
    got = verdicts(vs)
    assert got == {"D1_exponential_growth": "pass", "D2_rate_increasing": "pass",
                   "D3_saturation": "pass", "D4_dt_independence": "pass"}
    d1 = {v.claim_id: v for v in vs}["D1_exponential_growth"].value
    for g, s in RATES.items():
        assert abs(d1[g]["rate"] - s) < 3 * d1[g]["stderr"]


def test_doublet_claims_miss():
    rng = np.random.default_rng(54)
    dy = {g: growth_series(s, rng) for g, s in zip(RATES, (0.4, 0.2, 0.12, 0.08, 0.05))}   # decreasing
    dy[20.0] = (dy[20.0][0], np.clip(dy[20.0][1], None, 1e-2))                                # saturates at 0.01
    check = {100.0: (dy[100.0], growth_series(0.06, rng, t_max=40.0))}                       # dt changes the rate
    got = verdicts(evaluate_doublets(dy, dt_check=check, deviations=NO_DEVIATIONS))
    assert got["D2_rate_increasing"] == "miss"
    assert got["D3_saturation"] == "miss"
    assert got["D4_dt_independence"] == "miss"


def test_fourier_claims():
    rng = np.random.default_rng(55)
    t = np.arange(0.0, 400.0, 0.05)
    flat = 0.1 * np.sin(2 * np.pi * t) + 0.02 * np.sin(4 * np.pi * t)
    grow = sum(3e-3 * np.exp(0.03 * (t - 220.0)) * np.sin(2 * np.pi * f * t + k)
               for k, f in enumerate((0.2, 0.8, 1.2, 1.8)))
    y = flat + grow + rng.normal(0, 1e-4, t.size)
    got = verdicts(evaluate_fourier(t, y, deviations=NO_DEVIATIONS))
    assert got == {"F1_dominant_frequency": "pass", "F2_growing_peaks": "pass", "F3_harmonics_flat": "pass"}
    got = verdicts(evaluate_fourier(t, flat + rng.normal(0, 1e-4, t.size), deviations=NO_DEVIATIONS))
    assert got["F1_dominant_frequency"] == "pass"
    assert got["F2_growing_peaks"] == "miss" and got["F3_harmonics_flat"] == "miss"


def test_system_size_claims():
    rng = np.random.default_rng(56)
    assert critical_shear_rate({10.0: False, 15.0: False, 20.0: True, 30.0: True}) == 20.0
    assert critical_shear_rate({10.0: False}) == INF
    # the transition, not disorder below every ordered run (the 0.1 s^-1 random start)
    seq = {0.1: True, 0.2: False, 1.0: False, 10.0: False, 12.0: True, 15.0: True}
    assert critical_shear_rate(seq) == 12.0 and lowest_disordering_rate(seq) == 0.1
    assert critical_shear_rate({0.1: True, 1.0: True}) == INF  # never ordered: no transition
    assert critical_shear_rate({5.0: False, 10.0: True, 12.0: False, 15.0: True}) == 10.0
    # a never-ordered random start (not "disordered", not ordered either) is no transition's
    # lower side
    never = {0.1: False, 0.2: True, 0.5: False, 10.0: False, 12.0: True}
    kept = {0.1: False, 0.2: False, 0.5: True, 10.0: True, 12.0: False}
    assert critical_shear_rate(never) == 0.2 and critical_shear_rate(never, kept) == 12.0
    history = {(36, 1.0): True, (36, 5.0): False, (100, 1.0): True, (100, 5.0): False}
    dy = {n: growth_series(0.12, rng) for n in (25, 36, 81, 100)}
    vs = evaluate_system_size(eta_before_thickening={25: 4.1, 36: 3.9, 81: 4.2, 100: 4.0},
                              eta_high_n36={20.0: 19.0, 50.0: 21.0},
                              disorders_n36={10.0: False, 15.0: False, 20.0: True},
                              history=history, delta_y=dy, deviations=NO_DEVIATIONS)
    assert all(v.verdict == "pass" for v in vs), verdicts(vs)
    assert len(vs) == 5
    bad_history = dict(history)
    bad_history[(100, 5.0)] = True
    vs = evaluate_system_size(eta_before_thickening={25: 4.1, 36: 7.0}, history=bad_history,
                              delta_y={25: (np.arange(100.0), np.ones(100) * 0.01 * np.exp(rng.normal(0, 0.1, 100)))},
                              deviations=NO_DEVIATIONS)
    assert verdicts(vs) == {"Z1_eta_ordered_all_N": "miss", "Z4_metastability": "miss", "Z5_doublets_all_N": "miss"}
    # Z1's reason names each N's rate and whether a disordering rate above it was run
    (z1,) = evaluate_system_size(eta_before_thickening={25: 4.1, 100: 4.0},
                                 rate_before_thickening={25: (10.0, True), 100: (10.0, False)},
                                 deviations=NO_DEVIATIONS)
    assert "N = 25: 10 1/s (disorders above)" in z1.reason
    assert "N = 100: 10 1/s (highest rate run)" in z1.reason


def test_round_off_noise_is_neither_growth_nor_saturation():
    # Delta y_D that never grows: round-off noise around 1e-13, 10 samples per strain.
    from sdrepro.evaluate import evaluate_doublets
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 60.0, 0.1)
    noise = 1e-13 * np.exp(rng.normal(0.0, 1.0, t.size))
    verdicts = {v.claim_id: v for v in evaluate_doublets({20.0: (t, noise), 30.0: (t, noise)},
                                                           min_points=51)}
    assert verdicts["D1_exponential_growth"].verdict != "pass"
    assert verdicts["D3_saturation"].verdict != "pass"


# ---------------------------------------------------------------------------
# noise alone misses (issue 14 item 1): each evaluator fed inputs with no physics in
# them -- round-off-level Delta y_D, eta(t) white noise around one constant, uniform
# random positions, white cross-stream noise -- over many seeds; every claim that
# asserts a structure (growth, saturation, a transition, layers, clusters, a spectral
# peak) misses, or is "not run" where that is the honest outcome, for every seed.
# Claims that state a level (V1-V3, V6, V7, O1, Z2: "eta-bar ~ 4 / ~ 20") are met by
# noise around that level by construction and are not tested here.
# ---------------------------------------------------------------------------
from sdrepro.analysis.timeseries import time_average
from sdrepro.evaluate import (evaluate_doublets_all_n, evaluate_growth, evaluate_size_study,
                              evaluate_viscosity)
from sdrepro.validation import load_rules

NOISE_SEEDS = range(40)
PAPER_RATES = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 12.0, 15.0, 20.0, 30.0, 50.0, 100.0, 200.0)


def roundoff_noise(rng, t, level=1e-13, sigma=1.0):
    """Delta y_D of a pair that never grows: log-normal noise around ``level`` [a]."""
    return level * np.exp(rng.normal(0.0, sigma, t.size))


def noise_rows(rng, rates, level=4.0):
    """Rows of a rate-independent eta(t): white noise around ``level``, eta-bar and its
    error by the same time_average the protocol uses; no run orders or disorders."""
    t = np.arange(0.0, 30.0, 0.1)
    rows = {}
    for g in rates:
        ta = time_average(t, level + rng.normal(0.0, 0.5, t.size), t_e=0.0)
        rows[g] = {"eta_mean": ta.mean, "eta_err": ta.std_error, "disordered": False,
                   "ordered": True}
    return rows


@pytest.mark.parametrize("rates", [PAPER_RATES + (INF,), (0.1, 0.5, 1.0, 5.0, 10.0, 12.0, 15.0,
                                                           20.0, 100.0, INF)],
                         ids=["paper-rates", "quick-rates"])
def test_viscosity_noise_shows_no_thinning_thickening_or_transition(rates):
    for seed in NOISE_SEEDS:
        got = verdicts(evaluate_viscosity(noise_rows(np.random.default_rng(seed), rates),
                                          deviations=NO_DEVIATIONS)[0])
        for cid in ("V4_critical_shear_rate_N25", "V5_thickening_ratio", "V8_shear_thinning"):
            assert got[cid] == "miss", (seed, cid)


def test_v8_without_its_error_guard_would_pass_on_noise():
    # the guard is what makes the noise test above miss: 'strictly decreasing' alone holds
    # for 1 / 3! of noise seeds over the 3 quick rates in [0.1, 1]
    hits = 0
    for seed in range(60):
        rows = noise_rows(np.random.default_rng(seed), (0.1, 0.5, 1.0))
        vals = [rows[g]["eta_mean"] for g in (0.1, 0.5, 1.0)]
        hits += vals[0] > vals[1] > vals[2]
        assert verdicts(evaluate_viscosity(rows, deviations=NO_DEVIATIONS)[0])[
            "V8_shear_thinning"] == "miss"
    assert hits >= 3


def test_microstructure_noise_random_positions_have_no_layers_or_clusters():
    t = np.arange(0.0, 40.0, 1.0)
    for seed in NOISE_SEEDS:
        rng = np.random.default_rng(seed)
        runs = {g: Trajectory.from_arrays(t, rng.uniform(0, H, (t.size, 25, 2)), (H, H),
                                          eta=4.0 + rng.normal(0, 1, t.size) if g == 15.0 else None)
                for g in (10.0, 12.0, 15.0, INF)}
        got = verdicts(evaluate_microstructure(runs, layer_spacing=R0, n_layers=NSIDE,
                                               deviations=NO_DEVIATIONS))
        assert got == {"G1_layers_at_10": "miss", "G2_disordered_at_15": "miss",
                       "G3_intermittent_at_12": "miss", "G4_clusters": "miss"}, (seed, got)


def test_onset_noise_eta_white_noise_has_no_onset_and_no_doublet():
    t = np.arange(0.0, 300.0, 0.1)
    for seed in range(12):
        rng = np.random.default_rng(seed)
        runs = {g: (t, 4.0 + rng.normal(0, 0.5, t.size)) for g in (12.0, 15.0, 20.0, 100.0)}
        # O7: the random start's eta is white noise around a disordered level
        o7 = {"ordered_start": (t, 4.0 + rng.normal(0, 0.5, t.size)),
              "random_start": (t, 25.0 + rng.normal(0, 3.0, t.size))}
        got = verdicts(evaluate_onset(runs, o7_runs=o7, deviations=NO_DEVIATIONS))
        for cid in ("O2_disordered_eta_peak", "O3_onset_12", "O4_onset_100", "O5_onset_monotone", "O6_reorder_12",
                    "O7_order_is_preferred_at_10"):
            assert got[cid] == "miss", (seed, cid)
    # O8: a real onset at 12 s^-1 but random positions (no pair stays together to rotate)
    rng = np.random.default_rng(60)
    t = np.arange(0.0, 400.0, 0.1)
    runs = {12.0: (t, eta_run(t, [(330.0, 360.0)], rng))}
    tt = np.arange(270.0, 350.0, 0.1)
    tr = Trajectory.from_arrays(tt, rng.uniform(0, H, (tt.size, 25, 2)), (H, H))
    got = verdicts(evaluate_onset(runs, trajectory_12=tr, deviations=NO_DEVIATIONS))
    assert got["O3_onset_12"] == "pass" and got["O8_doublet_rotation"] == "miss"


def test_growth_noise_roundoff_delta_y_is_no_growth():
    t = np.arange(0.0, 60.0, 0.1)
    rates = (12.0, 15.0, 20.0, 30.0, 100.0)
    sigma_r = {g: 0.01 * g for g in rates}          # a stability prediction that would fit
    for seed in range(20):
        rng = np.random.default_rng(seed)
        dy = {g: (t, roundoff_noise(rng, t)) for g in rates}
        ref = {g: dy[g] for g in (30.0, 100.0)}
        check = {g: (ref[g], (t, ref[g][1] * np.exp(rng.normal(0, 0.01, t.size)))) for g in ref}
        got = verdicts(evaluate_growth(dy, dt_check=check, sigma_stability=sigma_r,
                                       deviations=NO_DEVIATIONS))
        assert got == {"D1_exponential_growth": "miss", "D2_rate_increasing": "miss",
                       "D3_saturation": "miss", "D4_dt_independence": "miss",
                       "S6_growth_vs_simulation": "miss"}, (seed, got)


def test_d3_d4_noise_at_order_one_is_neither_saturation_nor_a_rate():
    # a pair already apart (flat O(1) Delta y_D, log-normal noise) never grew: D3 and D4 miss
    # for every seed (with the 5-sample windows of the former rules.toml [onset.d3_d4_min_points]
    # before 2026-12-17, D3 passed on such input for 23 of 100 seeds and D4 for 24 of 100; see the
    # entry's source)
    t = np.arange(0.0, 60.0, 0.1)
    for seed in NOISE_SEEDS:
        rng = np.random.default_rng(seed)
        y = roundoff_noise(rng, t, level=0.5, sigma=0.3)
        chk = {30.0: ((t, y), (t, y * np.exp(rng.normal(0, 0.01, t.size))))}
        got = verdicts(evaluate_doublets({30.0: (t, y)}, dt_check=chk, deviations=NO_DEVIATIONS))
        assert got["D3_saturation"] == got["D4_dt_independence"] == "miss", seed


def test_d3_needs_a_plateau_not_the_end_of_the_track():
    # exponential growth up to the end of the series, no plateau: not "growth that stops"
    t = np.arange(0.0, 60.0, 0.1)
    for seed in NOISE_SEEDS:
        rng = np.random.default_rng(seed)
        y = np.exp(0.5 * (t - t[-1])) * np.exp(rng.normal(0, 0.3, t.size))
        got = verdicts(evaluate_doublets({30.0: (t, y)}, deviations=NO_DEVIATIONS))
        assert got["D1_exponential_growth"] == "pass" and got["D3_saturation"] == "miss", seed


def test_doublet_evaluators_take_their_defaults_from_the_rules():
    import inspect

    ev = load_rules()["evaluators"]
    assert "d3_d4_min_points" not in load_rules()["onset"]   # D3/D4 use min_fit_points
    for fn in (evaluate_doublets, evaluate_growth, evaluate_system_size, evaluate_doublets_all_n):
        sig = inspect.signature(fn).parameters
        assert sig["min_points"].default is None and sig["r2_min"].default is None, fn
    # the defaults are the rules' values: same verdicts and values as passing them explicitly
    rng = np.random.default_rng(61)
    t = np.arange(0.0, 60.0, 0.1)
    dy = {g: (t, roundoff_noise(rng, t)) for g in (20.0, 30.0, 100.0)}
    dy[100.0] = growth_series(0.4, rng)
    a = evaluate_doublets(dy, deviations=NO_DEVIATIONS)
    b = evaluate_doublets(dy, r2_min=ev["fit_r2_min"].value, min_points=ev["min_fit_points"].value,
                          deviations=NO_DEVIATIONS)
    assert [(v.claim_id, v.verdict, str(v.value)) for v in a] == \
           [(v.claim_id, v.verdict, str(v.value)) for v in b]


def test_fourier_noise_white_cross_stream_motion_has_no_peaks():
    t = np.arange(0.0, 400.0, 0.05)
    for seed in NOISE_SEEDS:
        rng = np.random.default_rng(seed)
        got = verdicts(evaluate_fourier(t, rng.normal(0, 1e-3, t.size), deviations=NO_DEVIATIONS))
        assert got == {"F1_dominant_frequency": "miss", "F2_growing_peaks": "miss",
                       "F3_harmonics_flat": "miss"}, (seed, got)


def test_system_size_noise_never_ordered_runs_and_roundoff_delta_y():
    # runs of random starts that never order (psi noise): no N kept its layers, so Z1 is
    # "not run"; no order-to-disorder transition (Z3), no history effect (Z4); Z5 on
    # round-off Delta y_D
    t = np.arange(0.0, 60.0, 0.1)
    for seed in range(20):
        rng = np.random.default_rng(seed)
        rows = {n: {g: {**r, "ordered": False, "disordered": False}
                    for g, r in noise_rows(rng, (1.0, 5.0, 10.0, 12.0, 15.0, 20.0), 20.0).items()}
                for n in (25, 36, 81, 100)}
        hist = {(n, s): {"eta_mean": 20.0, "disordered": False, "ordered": False}
                for n in (36, 100) for s in (1.0, 5.0)}
        got = verdicts(evaluate_size_study(rows, hist, deviations=NO_DEVIATIONS))
        assert got["Z1_eta_ordered_all_N"] == "not run"
        assert got["Z3_critical_N36"] == got["Z4_metastability"] == "miss", (seed, got)
        (z5,) = evaluate_doublets_all_n({n: (t, roundoff_noise(rng, t)) for n in (25, 36, 81, 100)},
                                        deviations=NO_DEVIATIONS)
        assert z5.verdict == "miss", seed


def test_g4_f1_guards_are_what_make_noise_miss():
    # without the Rayleigh anisotropy test (G4) and the pronounced-maximum floor (F1) the
    # rules alone pass on some noise seeds: an isotropic histogram's peak and axial mean fall
    # within 22.5 deg of the axis with probability 1/4 each; white noise's largest spectral
    # maximum lands in F1's band [0.95, 1.05] for about 1 seed in 20
    from sdrepro.analysis import fourier as four
    from sdrepro.analysis import microstructure as micro
    from sdrepro.validation import load_claims

    t = np.arange(0.0, 40.0, 1.0)
    g4 = 0
    for seed in NOISE_SEEDS:
        rng = np.random.default_rng(seed)
        tr = Trajectory.from_arrays(t, rng.uniform(0, H, (t.size, 25, 2)), (H, H))
        ori = micro.orientation_histogram(micro.near_contact_angles(tr, [19, 20, 21]))
        g4 += ori.peaks_near(tolerance_deg=22.5)
    assert g4 > 0
    band = load_claims()["F1_dominant_frequency"].band
    tf = np.arange(0.0, 400.0, 0.05)
    f1 = 0
    for seed in range(100):
        sp = four.window_spectra(tf, np.random.default_rng(seed).normal(0, 1e-3, tf.size),
                                 four.fourier_windows())
        f1 += band[0] <= four.dominant_frequency(sp.f, sp.amplitude[0], f_max=2.0) <= band[1]
    assert f1 > 0


def test_g4_sample_is_the_window_around_the_eta_maximum(micro_runs):
    """g4_orientation: the eta maximum's index and the near-contact pairs of the samples
    within the half window of it (figure 5 plots this sample, G4 judges it)."""
    from sdrepro.analysis import microstructure as micro
    from sdrepro.evaluate import g4_orientation

    tr = micro_runs[15.0]
    k, half, ori = g4_orientation(tr, 1.0)                 # samples every strain unit
    assert k == 89 and half == 1.0
    alone = micro.orientation_histogram(micro.near_contact_angles(tr, tr.index_range(88.0, 90.0)))
    assert ori.n_pairs == alone.n_pairs and np.array_equal(ori.counts, alone.counts)
    *_, wide = g4_orientation(tr, 5.0)
    assert wide.n_pairs > ori.n_pairs                       # more random samples join in
    rule = load_rules()["evaluators"]["g4_half_window"].value
    assert g4_orientation(tr)[1] == rule and g4_orientation(tr)[2].n_pairs == g4_orientation(tr, rule)[2].n_pairs
