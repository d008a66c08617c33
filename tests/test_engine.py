"""Tests of sdrepro.engine: the resistance solve, the step, hard cases and physics checks (issue 5, items 3, 8, 9).

Independent references used here:
* isolated sphere in SD units: U = u_inf, Omega_z = -1/2, S_xy = 5/9, so eq. (7) gives
  eta = 1 + (5/3) phi_a (docs/theory.md sections 1.4 and 5);
* Batchelor & Green (1972) relative velocity of two force- and torque-free spheres in a
  straining flow, (U2 - U1).d = r (d.E.d)(1 - A(r)), with A(r) tabulated in docs/theory.md
  section 7(c) from H. Wilson's Lamb's-method scalars (copied below);
* invariances: bitwise determinism, resume = uninterrupted, image invariance of U - u_inf.
"""
import math
import os
from dataclasses import replace

import numpy as np
import pytest

import sdrepro.engine as eng
from sdrepro.engine import (
    ResistanceError,
    SDState,
    Simulation,
    initial_state,
    random_positions,
    velocities,
)
from conftest import dense_hard_sphere_scene, make_scene, pair_state, run_scene
from sdrepro.scene import Integrator


#: heavy runs: thousands of Ewald/two-sphere evaluations, minutes in pure Python. A platform
#: condition, not a guard of unlanded code: ``make test-nojit`` runs the kernels as plain Python,
#: where these two runs alone would take ~450 s; ``make test`` (JIT on) always runs them.
jit_only = pytest.mark.skipif(os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"),
                              reason="jit-only: ~450 s with NUMBA_DISABLE_JIT=1 (pure-Python kernels)")


# ---------------------------------------------------------------------------
# the solve
# ---------------------------------------------------------------------------


def test_isolated_sphere_without_far_field_is_exact():
    sc = make_scene(n=1, phi=0.01)
    st = replace(initial_state(sc), positions=np.array([[3.0, 7.5]]))
    kin = velocities(sc, st)
    np.testing.assert_allclose(kin.U, [[7.5, 0.0]], rtol=1e-14)  # moves with u_inf = (y, 0)
    np.testing.assert_allclose(kin.omega, [-0.5], rtol=1e-14)  # Omega_inf_z = -1/2
    np.testing.assert_allclose(kin.stresslets, [[0.0, 10 / 9 / math.sqrt(2), 0.0]], atol=1e-15)
    assert kin.eta == pytest.approx(1 + 5 / 3 * 0.01, rel=1e-14)


@pytest.mark.parametrize("phi", [0.02, 0.005])
def test_dilute_limit_with_ewald_far_field(phi):
    """docs/theory.md section 5 dilute check: eta -> 1 + (5/3) phi_a for one sphere in a large cell."""
    sc = make_scene(n=1, phi=phi, far=True, lub=None)
    kin = velocities(sc, initial_state(sc))
    excess = (kin.eta - 1) / (5 / 3 * phi)
    # periodic images correct the single-sphere stresslet at O(phi^(3/2)) (point stresslets ~ 1/r^3)
    assert abs(excess - 1) < 4 * phi ** 1.5 + 1e-9, excess
    np.testing.assert_allclose(kin.omega, [-0.5], atol=1e-9)


def test_dilute_excess_converges():
    vals = []
    for phi in (0.04, 0.01, 0.0025):
        sc = make_scene(n=1, phi=phi, far=True, lub=None)
        vals.append(abs((velocities(sc, initial_state(sc)).eta - 1) / (5 / 3 * phi) - 1))
    assert vals[0] > vals[1] > vals[2]
    assert vals[2] < 1e-3


# Batchelor & Green A(r) from docs/theory.md section 7(c) (Wilson 2013 Lamb's-method scalars,
# Pecnut/stokesian-dynamics scalars_general_resistance.txt)
BG_A = {2.5: 0.347646, 3.0: 0.186663, 4.0: 0.076287}


@pytest.mark.parametrize("r", sorted(BG_A))
def test_two_spheres_batchelor_green_approach_rate(r):
    """Two free spheres (far field none, exact two-sphere resistance): radial relative velocity."""
    sc = make_scene(n=2, phi=0.01, lub="exact", cutoff=4.5)
    st = pair_state(sc, r - 2.0, axis=(1.0, -1.0))
    kin = velocities(sc, st)
    dr = st.positions[1] - st.positions[0]
    d = dr / r
    radial = float(np.dot(kin.U[1] - kin.U[0], d))
    dEd = d[0] * d[1]
    assert radial == pytest.approx(r * dEd * (1 - BG_A[r]), rel=2e-5)


def test_velocity_is_image_invariant():
    """U - u_inf of a particle does not change when it is replaced by its Lees–Edwards image."""
    sc = make_scene(n=2, phi=0.02, elec=True, gdot_star=6.575)
    st = pair_state(sc, 0.05, axis=(1.0, 1.0))
    st = replace(st, strain=0.37)
    k0 = velocities(sc, st)
    h = sc.box.hx
    delta = sc.box.offset(0.37)
    moved = st.positions.copy()
    moved[1] += [delta, h]  # the image above
    k1 = velocities(sc, replace(st, positions=moved))
    np.testing.assert_allclose(k1.V, k0.V, rtol=1e-12, atol=1e-14)
    assert k1.U[1, 0] - k0.U[1, 0] == pytest.approx(h)


def test_not_spd_is_diagnosed(monkeypatch):
    sc = make_scene(n=2, phi=0.02)
    st = pair_state(sc, 0.1)

    def bad(*a, **k):
        return -np.eye(12), None

    monkeypatch.setattr(eng, "assemble", bad)
    with pytest.raises(ResistanceError, match="not SPD.*smallest eigenvalue.*minimum gap"):
        velocities(sc, st)


# ---------------------------------------------------------------------------
# only what the scene declares is computed
# ---------------------------------------------------------------------------


def test_nothing_undeclared_is_computed(monkeypatch):
    def boom(*a, **k):
        raise AssertionError("computed although the scene does not declare it")

    monkeypatch.setattr(eng, "far_field_resistance", boom)  # no far field declared
    monkeypatch.setattr(eng, "interparticle_forces", boom)  # no force term declared
    sc = make_scene(n=2, phi=0.02, integ="ab4", dt=0.01, duration=0.3, sample=0.1)
    sim, obs = run_scene(sc, pair_state(sc, 0.05))
    # stresslets only at the 4 sampling strains 0, 0.1, 0.2, 0.3
    assert sim.cache.n_stresslets == 4 == len(obs["viscosity"])
    # every sample solve is reused as the first stage of the next step, so the only
    # solves beyond the integrator's evaluations are the samples themselves
    assert sim.cache.n_assemblies == sim.state.n_evals + 4


def test_force_terms_follow_the_scene():
    # gdot* = inf: the electrostatic term vanishes (paper section 3, hard spheres)
    assert not eng.force_params(make_scene(n=2, phi=0.02, elec=True, gdot_star=math.inf)).active
    # overlap repulsion off: its amplitude is zero, so the kernel never evaluates it
    p = eng.force_params(make_scene(n=2, phi=0.02, elec=True, gdot_star=6.575))
    assert p.amplitudes == (pytest.approx(47.656 / 6.575), 0.0)
    p = eng.force_params(make_scene(n=2, phi=0.02, overlap=True))
    assert p.amplitudes == (0.0, 1e6)


def test_far_field_refreshed_every_t_inv(monkeypatch):
    calls = []
    real = eng.far_field_resistance

    def counting(scene, positions, strain):
        calls.append(strain)
        return real(scene, positions, strain)

    monkeypatch.setattr(eng, "far_field_resistance", counting)
    sc = make_scene(n=4, phi=0.3, far=True, lub="lubrication", cutoff=2.1, integ="ab4", dt=0.01,
                    duration=0.35, sample=0.05, elec=True, gdot_star=6.575)
    sim, _ = run_scene(sc)
    np.testing.assert_allclose(calls, [0.0, 0.1, 0.2, 0.3], atol=1e-12)
    assert sim.cache.n_far_builds == 4


# ---------------------------------------------------------------------------
# state, determinism, resume
# ---------------------------------------------------------------------------


def test_state_round_trip_is_bitwise():
    sc = make_scene(n=4, phi=0.3, far=True, integ="ab4", dt=0.01, duration=0.05, sample=0.05,
                    elec=True, gdot_star=6.575)
    sim, _ = run_scene(sc)
    st = sim.state
    back = SDState.from_arrays(st.to_arrays())
    assert np.array_equal(back.positions, st.positions)
    assert back.strain == st.strain and back.step == st.step
    assert len(back.history.derivs) == len(st.history.derivs) == 3
    assert all(np.array_equal(a, b) for a, b in zip(back.history.derivs, st.history.derivs))
    assert np.array_equal(back.far_positions, st.far_positions)


@pytest.mark.parametrize("integ", ["ab4", "adaptive"])
def test_resumed_equals_uninterrupted(integ):
    sc = make_scene(n=4, phi=0.3, init="random", seed=3, far=True, integ=integ, dt=0.002,
                    duration=0.3, sample=0.05, elec=True, gdot_star=6.575, checkpoint=0.1)
    full, _ = run_scene(sc)
    part, _ = run_scene(sc, until=0.15)
    resumed = Simulation(sc, SDState.from_arrays(part.state.to_arrays()))
    resumed.run(0.3)
    assert np.array_equal(resumed.state.positions, full.state.positions)
    assert resumed.state.step == full.state.step


def test_same_seed_bitwise_identical_trajectories():
    sc = make_scene(n=9, phi=0.6, init="random", seed=11, far=True, overlap=True, duration=0.2, sample=0.05)
    a, oa = run_scene(sc)
    b, ob = run_scene(sc)
    assert np.array_equal(a.state.positions, b.state.positions)
    assert np.array_equal(oa["viscosity"].series()["eta"], ob["viscosity"].series()["eta"])
    c = initial_state(make_scene(n=9, phi=0.6, init="random", seed=12, far=True))
    assert not np.array_equal(c.positions, initial_state(sc).positions)


def test_random_start_dense_is_non_overlapping():
    from sdrepro.box import LeesEdwardsBox

    n, phi = 25, 0.74
    h = math.sqrt(n * math.pi / phi)
    x = random_positions(n, LeesEdwardsBox(h, h), np.random.default_rng(5))
    i, j = np.triu_indices(n, 1)
    d = LeesEdwardsBox(h, h).minimum_image(x[j] - x[i], 0.0)
    assert np.hypot(d[:, 0], d[:, 1]).min() - 2 >= 1e-3 * (1 - 1e-9)
    assert x.min() >= 0 and x.max() < h


# ---------------------------------------------------------------------------
# hard cases (issue 5 item 8)
# ---------------------------------------------------------------------------


@pytest.mark.parametrize("form,cutoff", [("lubrication", 2.1), ("exact", 4.0)])
def test_two_spheres_at_gap_1e9_with_overlap_repulsion(form, cutoff):
    """Approaching along the compressional axis at gap 1e-9: no overlap, no NaN, R stays SPD."""
    sc = make_scene(n=2, phi=0.02, overlap=True, duration=4.0, sample=0.05, lub=form, cutoff=cutoff)
    sim, obs = run_scene(sc, pair_state(sc, 1e-9, axis=(1.0, -1.0)))
    gaps = obs["gaps"].series()["min_gap"]
    eta = obs["viscosity"].series()["eta"]
    assert np.all(np.isfinite(eta)) and np.all(np.isfinite(sim.state.positions))
    assert gaps.min() > 0  # never overlaps
    assert gaps[-1] > 0.05  # rotated onto the extensional axis and separating
    assert sim.state.n_forced == 0


def test_adaptive_matches_ab4_at_paper_dt_near_contact():
    """Near contact with the overlap repulsion: adaptive vs AB4 at the paper's dt = 7.8125e-6 (section 3)."""
    strain = 0.05
    base = dict(n=2, phi=0.02, overlap=True, duration=strain, sample=strain, stresslets=False)
    sc_ab4 = make_scene(integ="ab4", dt=7.8125e-6, **base)
    sc_ad = make_scene(integ="adaptive", dt=1e-5, atol=1e-9, **base)
    st = pair_state(sc_ab4, 1e-4, axis=(1.0, -1.0))
    a, oa = run_scene(sc_ab4, st)
    b, ob = run_scene(sc_ad, replace(st, dt_next=1e-5))
    assert a.state.strain == pytest.approx(strain) and b.state.strain == pytest.approx(strain)
    ga = np.hypot(*(a.state.positions[1] - a.state.positions[0])) - 2
    gb = np.hypot(*(b.state.positions[1] - b.state.positions[0])) - 2
    assert gb == pytest.approx(ga, rel=1e-3)
    np.testing.assert_allclose(b.state.positions, a.state.positions, atol=1e-7)
    assert b.state.n_evals < a.state.n_evals / 10


def test_strong_electrostatics_stable_at_0p1_per_second():
    """gdot = 0.1 1/s: gdot* = 0.06575, tau/gdot* = 725 (stiff), random start as the paper's 0.1 1/s run.

    The adaptive scheme keeps the explicit steps inside their stability region (AB4 at
    dt = 1e-3 is not: near contact the relaxation rate tau F 4h of a lubricated pair
    reaches ~500, beyond AB4's stability limit ~0.3/dt).
    """
    sc = make_scene(n=9, phi=0.74, init="random", seed=2, far=True, lub="exact", cutoff=3.0, elec=True,
                    gdot_star=0.6575 * 0.1, integ="adaptive", dt=1e-4, dt_max=1e-2, duration=2.0,
                    sample=0.02)
    sim, obs = run_scene(sc)
    g = obs["gaps"].series()["min_gap"]
    eta = obs["viscosity"].series()["eta"]
    assert np.all(np.isfinite(eta)) and g.min() > 0
    assert sim.state.n_forced == 0 and sim.state.strain == pytest.approx(2.0)


def _check_dense_run(sc):
    sim, obs = run_scene(sc)
    g = obs["gaps"].series()
    assert g["min_gap"].min() > -1e-6 and g["n_overlap"].max() == 0
    assert np.all(np.isfinite(obs["viscosity"].series()["eta"]))
    assert sim.state.n_forced == 0
    assert sim.state.strain == pytest.approx(sc.duration)


@jit_only
def test_random_dense_hard_spheres_no_overlap_small():
    """phi_a = 0.74, gdot* = inf, overlap repulsion, Ewald + exact lubrication, 5 strain units.

    N = 9 (cell 6.2 a, so the lubrication cutoff is 3 a, below half the cell);
    the N = 25 run is the slow variant below.
    """
    _check_dense_run(dense_hard_sphere_scene(9, 3.0, 5.0))


@pytest.mark.slow
@jit_only
def test_random_dense_hard_spheres_no_overlap_n25():
    _check_dense_run(dense_hard_sphere_scene(25, 4.0, 5.0))


# ---------------------------------------------------------------------------
# physics checks (issue 5 item 9)
# ---------------------------------------------------------------------------

V3_BAND = (3.0, 5.5)  # claim V3 acceptance band, reference_data/paper_claims (copied, not read)


#: rms displacement [a] in y of the perturbed lattice start of the layering tests (seeded)
LAYER_PERTURBATION, LAYER_SEED = 0.02, 5


def _ordered(duration, perturb=0.0):
    """ordered-n25 run from its lattice, each particle moved in y by ``perturb`` x N(0, 1)
    [a]. Returns (scene, eta, positions (T, N, 2), least surface gap [a])."""
    from pathlib import Path

    from sdrepro.scene import load_scene

    path = Path(__file__).resolve().parents[1] / "scenes" / "ordered-n25.toml"
    sc = load_scene(path, {"duration": duration, "equilibration": 0.0})
    state = initial_state(sc)
    if perturb:
        x = np.array(state.positions, dtype=float)
        x[:, 1] += perturb * np.random.default_rng(LAYER_SEED).standard_normal(x.shape[0])
        state = replace(state, positions=x)
    sim, obs = run_scene(sc, state)
    return (sc, obs["viscosity"].series()["eta"], obs["positions"].stacked()["positions"],
            float(np.min(obs["gaps"].series()["min_gap"])))


def layer_offset(pos, hy, n_layers=5):
    """Distance [a] of each particle from the nearest layer centre y = (k + 1/2) hy / n_layers."""
    r0 = hy / n_layers
    u = (np.asarray(pos)[..., 1] % hy) / r0 - 0.5
    return np.abs(u - np.round(u)) * r0


def layered(pos, hy, n_layers=5, max_offset=0.25):
    """Every particle of every sample within ``max_offset`` [a] of a layer centre: a quarter
    of the sliding layers' between-layer criterion ([evaluators.g1_peak_half_width] 0.5 a)
    from the start's 0.035 a."""
    return bool(np.max(layer_offset(pos, hy, n_layers)) < max_offset)


@pytest.fixture(scope="module")
def ordered_quick():
    # eta of the sliding square lattice is periodic in strain with period h_x/h_y = 1
    # (the Lees–Edwards offset); 2 strain units are 2 whole periods, sampled every 0.1
    return _ordered(2.0)


@pytest.mark.reproduction
def test_ordered_n25_viscosity_in_v3_band_and_periodic(ordered_quick):
    # the perfect lattice stays in its rows by symmetry (|dy| ~ 1e-14 whatever the forces),
    # so layering is tested from a perturbed start below, not here
    sc, eta, _, _ = ordered_quick
    mean = float(np.mean(eta[:-1]))  # 20 samples = 2 whole periods
    assert V3_BAND[0] <= mean <= V3_BAND[1], mean
    # periodic: the second period repeats the first
    np.testing.assert_allclose(eta[10:20], eta[0:10], rtol=1e-3)


def test_layered_check_fails_on_disordered_and_between_layer_states():
    # the check of the perturbed-lattice tests can fail: random positions, or one particle
    # moved half-way between two layers, are not layered; the perturbed start is
    h = 5 * math.sqrt(math.pi / 0.74)
    ix, iy = np.meshgrid(np.arange(5), np.arange(5), indexing="ij")
    lat = np.stack([(ix.ravel() + 0.5) * h / 5, (iy.ravel() + 0.5) * h / 5], axis=-1)
    start = lat.copy()
    start[:, 1] += LAYER_PERTURBATION * np.random.default_rng(LAYER_SEED).standard_normal(25)
    assert layered(start[None], h)
    assert not layered(np.random.default_rng(1).uniform(0, h, (3, 25, 2)), h)
    half = start.copy()
    half[7, 1] += 0.5 * h / 5
    assert not layered(np.stack([start, half]), h)


@pytest.mark.reproduction
def test_ordered_n25_perturbed_lattice_keeps_its_layers():
    # layers of a lattice perturbed in y (rms 0.02 a, max 0.035 a) at 10 1/s: the
    # perturbation stays O(0.03 a) over 1 strain unit (measured: rms 0.031 a, max 0.055 a;
    # section 3.1: ordered sliding layers at gdot <= 10 1/s); no overlap
    sc, eta, pos, gap = _ordered(1.0, perturb=LAYER_PERTURBATION)
    assert gap > 0
    off = layer_offset(pos, sc.box.hy)
    assert 0.03 < float(np.max(off[0])) < 0.04                  # the perturbation is there
    assert layered(pos, sc.box.hy), float(np.max(off))
    assert V3_BAND[0] <= float(np.mean(eta)) <= V3_BAND[1]


@pytest.mark.reproduction
@pytest.mark.slow  # ~15 s with OPENBLAS_NUM_THREADS=1, ~60 s with BLAS threads on 2 busy cores
def test_ordered_n25_20_strain_units():
    sc, eta, pos, gap = _ordered(20.0, perturb=LAYER_PERTURBATION)
    assert gap > 0 and layered(pos, sc.box.hy), float(np.max(layer_offset(pos, sc.box.hy)))
    assert V3_BAND[0] <= float(np.mean(eta)) <= V3_BAND[1]


@pytest.mark.reproduction
def test_hard_sphere_random_start_is_more_viscous(ordered_quick):
    from pathlib import Path

    from sdrepro.scene import load_scene

    path = Path(__file__).resolve().parents[1] / "scenes" / "hard-sphere-n25.toml"
    sc = load_scene(path, {"duration": 1.0, "equilibration": 0.0, "sample_every": 0.1})
    sim, obs = run_scene(sc)
    eta_hs = float(np.mean(obs["viscosity"].series()["eta"][1:]))
    eta_ordered = float(np.mean(ordered_quick[1][:-1]))
    assert eta_hs > 1.5 * eta_ordered, (eta_hs, eta_ordered)


@pytest.mark.parametrize("form,cutoff", [("lubrication", 2.1), ("exact", 2.3), ("singular", 2.3)])
def test_sparse_solve_equals_dense(form, cutoff):
    """The sparse no-far-field solve uses the matrix build_resistance(far_field='none') builds."""
    from sdrepro.engine import assemble, solve_kinematics, solve_kinematics_sparse

    sc = make_scene(n=36, phi=0.3, init="random", seed=4, lub=form, cutoff=cutoff, overlap=True)
    st = initial_state(sc)
    f = np.random.default_rng(1).normal(size=(36, 2))
    R, _ = assemble(sc, st.positions, 0.0, None)
    v1, s1 = solve_kinematics(R, f, True)
    v2, s2, (i, j, dr) = solve_kinematics_sparse(sc, st.positions, 0.0, f, sc.box, True)
    assert len(i) > 10  # the configuration really has lubricated pairs
    np.testing.assert_allclose(v2, v1, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(s2, s1, rtol=1e-10, atol=1e-12)


def test_sparse_solve_detects_indefinite_matrix():
    """A negative pivot (Sylvester's law of inertia) is reported, not silently solved."""
    from sdrepro.engine import solve_kinematics_sparse

    sc = make_scene(n=36, phi=0.3, init="random", seed=4, lub="lubrication", cutoff=2.1)
    st = initial_state(sc)
    tables = eng.sparse_tables(sc, st.positions, 0.0, sc.box)
    i, j, dr, t11, t12 = tables
    bad = (i, j, dr, t11 - 50.0, t12)  # drives the diagonal negative
    with pytest.raises(ResistanceError, match="non-positive pivots"):
        solve_kinematics_sparse(sc, st.positions, 0.0, np.zeros((36, 2)), sc.box, tables=bad)


@pytest.mark.parametrize("integ,order,dts", [("ab4", 4, (0.08, 0.04, 0.02)), ("adaptive", 3, (0.08, 0.04, 0.02))])
def test_order_of_accuracy_two_spheres_passing_in_shear(integ, order, dts):
    """Two spheres (exact two-sphere hydrodynamics, electrostatics) passing each other in shear.

    Reference: scipy's DOP853 at rtol = atol = 1e-12 on the same velocity field (independent
    integrator). The adaptive scheme is pinned to a fixed step (dt_min = dt_max = dt) so
    its Bogacki–Shampine order shows.
    """
    from scipy.integrate import solve_ivp

    # cutoff 6 a keeps the pair inside the lubrication cutoff throughout (r <= 5.2 a):
    # crossing the cutoff makes the velocity field discontinuous, hence first order
    T = 4.0
    base = make_scene(n=2, phi=0.01, lub="exact", cutoff=6.0, elec=True, gdot_star=6.575,
                      integ=integ, dt=dts[0], duration=T, sample=T, stresslets=False, dt_max=dts[0])
    h = base.box.hx
    x0 = np.array([[h / 2 - 2.5, h / 2 + 0.6], [h / 2 + 2.5, h / 2 - 0.6]])
    st0 = replace(initial_state(base), positions=x0)
    cache = eng.EngineCache()

    def f(t, y):
        return velocities(base, replace(st0, positions=y.reshape(2, 2), strain=t), cache).U.ravel()

    ref = solve_ivp(f, (0, T), x0.ravel(), method="DOP853", rtol=1e-12, atol=1e-12).y[:, -1].reshape(2, 2)
    assert ref[0, 0] > x0[0, 0] + 1.0  # they really pass (upper one moves right)
    errs = []
    for dt in dts:
        sc = make_scene(n=2, phi=0.01, lub="exact", cutoff=6.0, elec=True, gdot_star=6.575, integ=integ,
                        dt=dt, duration=T, sample=T, stresslets=False, dt_max=dt)
        sc = sc.replace(integrator=Integrator(name=integ, dt=dt, dt_min=dt, dt_max=dt, atol=1.0))
        sim, _ = run_scene(sc, replace(st0, dt_next=dt))
        d = sim.state.positions - ref
        d = sc.box.minimum_image(d, T)  # positions are wrapped; compare modulo the lattice
        errs.append(float(np.abs(d).max()))
    measured = math.log2(errs[-2] / errs[-1])
    assert measured == pytest.approx(order, abs=0.4), errs


# ---------------------------------------------------------------------------
# the scene's gap floor (effects.lubrication.min_gap) without far field
# ---------------------------------------------------------------------------

#: a dyadic gap floor [a]: a pair at gap FLOOR is at r = 2 + FLOOR exactly
FLOOR = 2.0 ** -13


@pytest.mark.parametrize("gap", [-1e-3, 0.0, 1e-6])
def test_gap_floor_is_the_pair_moved_out_to_the_floor(gap):
    """Two force-free spheres without far field (R = the two-sphere resistance alone): an
    overlapping, touching or close pair under min_gap = FLOOR moves exactly like the same pair
    at gap FLOOR under the default floor (the resistance depends on the pair's line and its
    evaluated distance only), with one floored pair per evaluation; the default floor (1e-12)
    floors only the overlap and contact."""
    from sdrepro.scene import Lubrication

    sc = make_scene(n=2, phi=0.02, lub="exact", cutoff=2.1)
    floored = sc.replace(lubrication=Lubrication(form="exact", cutoff=2.1, min_gap=FLOOR))
    cache, ref_cache = eng.EngineCache(), eng.EngineCache()
    kin = velocities(floored, pair_state(floored, gap), cache)
    ref = velocities(sc, pair_state(sc, FLOOR), ref_cache)
    assert cache.n_floored == 1 and ref_cache.n_floored == 0
    np.testing.assert_allclose(kin.V, ref.V, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref.V)))
    np.testing.assert_allclose(kin.stresslets, ref.stresslets, rtol=1e-12, atol=1e-13)
    default = eng.EngineCache()
    velocities(sc, pair_state(sc, gap), default)
    assert default.n_floored == (1 if gap <= 0.0 else 0)


def test_sparse_path_floors_like_the_dense_path(monkeypatch):
    """N >= SPARSE_MIN_N without far field takes the sparse solve: with one pair inside the
    floor it gives the dense solve's velocities and counts the same floored pair."""
    from sdrepro.scene import Lubrication

    sc = make_scene(n=64, phi=0.1, init="random", seed=3, lub="exact", cutoff=2.3, overlap=True)
    sc = sc.replace(lubrication=Lubrication(form="exact", cutoff=2.3, min_gap=FLOOR))
    st = initial_state(sc)
    from sdrepro.observers import surface_gaps

    for angle in np.linspace(0.0, 2 * np.pi, 16, endpoint=False):  # a free spot next to particle 0
        x = st.positions.copy()
        x[1] = x[0] + (2.0 + 1e-5) * np.array([np.cos(angle), np.sin(angle)])
        x = sc.box.wrap(x, 0.0)
        gaps = np.sort(surface_gaps(x, sc.box, 0.0))
        if gaps[1] > 2 * FLOOR:
            break
    assert gaps[0] == pytest.approx(1e-5, rel=1e-6) and gaps[1] > 2 * FLOOR  # one pair inside the floor
    st = replace(st, positions=x)
    sparse, dense = eng.EngineCache(), eng.EngineCache()
    assert len(x) >= eng.SPARSE_MIN_N
    v_sparse = velocities(sc, st, sparse, stresslets=False).V
    with monkeypatch.context() as m:
        m.setattr(eng, "SPARSE_MIN_N", 10**9)
        v_dense = velocities(sc, st, dense, stresslets=False).V
    assert sparse.n_floored == dense.n_floored == 1
    np.testing.assert_allclose(v_sparse, v_dense, rtol=1e-9, atol=1e-10 * np.max(np.abs(v_dense)))
