"""Linear stability of a sliding layer (sdrepro.stability, paper section 3.3).

Layers of checks:

* independent formulas written here: the eq. (14) integrand from eq. (12),
  the electrostatic spring constants from eq. (6), the singular coefficients
  from the general-λ polynomials of Jeffrey & Onishi (1984) / Jeffrey (1992)
  at λ = 1 (as collected in the project's physics reference §2);
* invariances: uniform x translation (the neutral mode), point reflection
  about the pair midpoint, rotation covariance of the pair blocks;
* limits: isolated spheres without forces move with the imposed flow;
* the paper's claims S1-S5 (marked ``reproduction``).
"""
from __future__ import annotations

import json
import math
from fractions import Fraction

import numpy as np
import pytest

from sdrepro import stability as st
from sdrepro.hydro.pair_blocks import pair_resistance_blocks
from sdrepro.hydro.two_sphere import SCALAR_NAMES, resistance_scalars
from sdrepro.parameters import TABLE1, SuspensionParameters, paper_values

PV = paper_values()
#: Paper, section 3.3: "numerical integration of the integral in (14) yields −29.653358 R0".
PAPER_INTEGRAL_OVER_R0 = -29.653358
#: Paper, section 3.3: the critical rate "gdot ≈ 40 s^-1"; claim S3 band [32, 48] s^-1.
S3_BAND = (32.0, 48.0)
RATES = (1.0, 12.0, 40.0, 100.0)  # [1/s]


@pytest.fixture(scope="module")
def layer():
    return st.SlidingLayer()


@pytest.fixture(scope="module")
def jac(layer):
    return layer.jacobian()


class ZeroProvider:
    """No pair interaction: isolated spheres only."""

    name = "zero"
    description = "no lubrication"
    derivative_method = "analytic"

    def values(self, r):
        return np.zeros(22)

    def derivatives(self, r):
        return np.zeros(22)


def _derjaguin(h, tau):
    # Eq. (6), first term, written out independently of the package.
    return tau * math.exp(-tau * h) / (1.0 + math.exp(-tau * h))


# --------------------------------------------------------------------- S1
@pytest.mark.reproduction
def test_s1_adjacent_layer_integral_matches_paper():
    value = st.adjacent_layer_integral(PV.tau, PV.R0) / PV.R0
    assert abs(value / PAPER_INTEGRAL_OVER_R0 - 1.0) < 1e-6


def test_adjacent_layer_integral_two_methods_agree():
    a = st.adjacent_layer_integral(PV.tau, PV.R0)
    b = st.adjacent_layer_integral_check(PV.tau, PV.R0)
    assert abs(a / b - 1.0) < 1e-9


def test_adjacent_integrand_is_the_y_derivative_of_eq12():
    # g(x, y') of eq. (12), differentiated by a central difference here.
    tau, R0 = PV.tau, PV.R0

    def g(x, yp):
        rho = math.hypot(x, yp - R0)
        return _derjaguin(rho - 2.0, tau) * (yp - R0) / rho

    for x in (0.0, 0.3, 0.9):
        h = 1e-5
        numeric = (g(x, h) - g(x, -h)) / (2 * h)
        assert st._adjacent_integrand_dy(x, tau, R0) == pytest.approx(numeric, rel=1e-7)


def test_adjacent_layer_integral_rejects_bad_input():
    with pytest.raises(ValueError, match="tau"):
        st.adjacent_layer_integral(-1.0, 2.0)
    with pytest.raises(ValueError, match="R0"):
        st.adjacent_layer_integral(47.0, float("nan"))


# ------------------------------------------------------------- providers
def _lam_poly_at_1():
    """Singular coefficients (g1 of 1/ξ, g2 of ln 1/ξ) from the general-λ
    polynomials (Jeffrey & Onishi 1984 eqs. 3.19, 4.16; Jeffrey 1992), λ = 1."""
    lam = Fraction(1)
    one = 1 + lam
    return {
        "XA11": (2 * lam**2 / one**3, lam * (1 + 7 * lam + lam**2) / (5 * one**3)),
        "YA11": (0, 4 * lam * (2 + lam + 2 * lam**2) / (15 * one**3)),
        "YB11": (0, -lam * (4 + lam) / (5 * one**2)),
        "XG11": (3 * lam**2 / one**3, 3 * (lam + 12 * lam**2 - 4 * lam**3) / (10 * one**3)),
        "YG11": (0, (4 * lam - lam**2 + 7 * lam**3) / (10 * one**3)),
        "YC12": (0, lam**2 / (10 * one)),
        "YH12": (0, (lam**2 + 7 * lam**3) / (20 * one**2)),
        "XM12": (6 * lam**3 / (5 * one**3), 3 * (-4 * lam**2 + 17 * lam**3 - 4 * lam**4) / (25 * one**3)),
        "YM12": (0, 3 * (7 * lam**2 - 10 * lam**3 + 7 * lam**4) / (50 * one**3)),
    }


def test_singular_provider_uses_the_jeffrey_onishi_coefficients():
    prov = st.SingularProvider()
    xi = 0.0604
    vals = dict(zip(SCALAR_NAMES, prov.values(2.0 + xi)))
    for name, (g1, g2) in _lam_poly_at_1().items():
        expected = float(g1) / xi + float(g2) * math.log(1.0 / xi)
        assert vals[name] == pytest.approx(expected, rel=1e-13), name


def test_near_field_provider_is_lubrication_form_minus_isolated_sphere():
    prov = st.NearFieldProvider()
    r = 2.06
    ref = resistance_scalars(r, form="lubrication")
    isolated = {"XA11", "YA11", "XC11", "YC11", "XM11", "YM11", "ZM11"}
    for k, name in enumerate(SCALAR_NAMES):
        expected = ref[name] - (1.0 if name in isolated else 0.0)
        assert prov.values(r)[k] == pytest.approx(expected, rel=1e-14, abs=1e-15), name


@pytest.mark.parametrize("r", [2.01, 2.0604, 2.3])
def test_near_field_analytic_derivative_matches_the_scalar_functions(r):
    prov = st.NearFieldProvider()
    numeric = st.richardson_derivative(
        lambda x: np.array([resistance_scalars(x, "lubrication")[n] for n in SCALAR_NAMES]),
        r, step=(r - 2.0) / 8.0)
    np.testing.assert_allclose(prov.derivatives(r), numeric, rtol=1e-8, atol=1e-9)


def test_richardson_derivative_on_a_known_function():
    d = st.richardson_derivative(lambda x: np.array([1.0 / (x - 2.0), math.log(x - 2.0)]),
                                 2.06, step=0.06 / 8)
    np.testing.assert_allclose(d, [-1.0 / 0.06**2, 1.0 / 0.06], rtol=1e-10)


def test_unknown_lubrication_model_is_rejected():
    with pytest.raises(ValueError, match="lubrication model"):
        st.SlidingLayer(lubrication="nonsense")


def test_bad_phi_rejected_with_field_name():
    with pytest.raises(ValueError, match="phi_a"):
        st.SlidingLayer(phi_a=0.8)


# -------------------------------------------------- pair-block derivative
def _rotation(theta):
    c, s = math.cos(theta), math.sin(theta)
    c2, s2 = math.cos(2 * theta), math.sin(2 * theta)
    Q = np.eye(6)
    Q[0:2, 0:2] = [[c, -s], [s, c]]
    Q[3:5, 3:5] = [[c2, -s2], [s2, c2]]
    return Q


def test_rotation_generator_matches_the_pair_blocks():
    """B(θ) = Q B(0) Qᵀ with Q = exp(θ K): the exact angular derivative used in the Jacobian."""
    rng = np.random.default_rng(3)
    s11, s12 = rng.normal(size=11), rng.normal(size=11)
    theta = 0.7
    Q = _rotation(theta)
    b0 = pair_resistance_blocks(s11, s12, np.array([1.0, 0.0]))
    bt = pair_resistance_blocks(s11, s12, np.array([math.cos(theta), math.sin(theta)]))
    for a, b in zip(b0, bt):
        np.testing.assert_allclose(Q @ a @ Q.T, b, atol=1e-13)
    # dQ/dθ at 0 is the generator.
    h = 1e-6
    np.testing.assert_allclose((_rotation(h) - _rotation(-h)) / (2 * h), st.ROTATION_GENERATOR,
                               atol=1e-9)


def test_pair_blocks_are_linear_in_the_scalars():
    rng = np.random.default_rng(4)
    a, b = rng.normal(size=22), rng.normal(size=22)
    d = np.array([0.6, 0.8])
    ab = st._pair_blocks(a + 2.0 * b, d)
    for x, y, z in zip(st._pair_blocks(a, d), st._pair_blocks(b, d), ab):
        np.testing.assert_allclose(x + 2.0 * y, z, atol=1e-12)


# ------------------------------------------------------------ limits
def test_isolated_spheres_without_forces_follow_the_flow():
    layer = st.SlidingLayer(lubrication=ZeroProvider(), include_in_layer_force=False,
                            include_adjacent_layers=False)
    x = np.array([0.1, 0.2, 2.3, -0.15])
    np.testing.assert_allclose(layer.velocities(x, 10.0), [0.2, 0.0, -0.15, 0.0], atol=1e-15)
    J = layer.jacobian(x).at(10.0)
    expected = np.zeros((4, 4))
    expected[0, 1] = expected[2, 3] = 1.0
    np.testing.assert_allclose(J, expected, atol=1e-15)


def test_electrostatic_spring_constants_without_lubrication():
    """Isolated-sphere mobility 1: J_f from eq. (6) and eq. (14) directly."""
    layer = st.SlidingLayer(lubrication=ZeroProvider())
    J_f = layer.jacobian().force
    R0, tau = layer.R0, layer.tau
    h0 = R0 - 2.0
    eps = 1e-6
    fprime = (_derjaguin(h0 + eps, tau) - _derjaguin(h0 - eps, tau)) / (2 * eps)
    f0 = _derjaguin(h0, tau)
    # x1 -> x1 + δ: gap to 2 shrinks, gap to the image of 2 grows.
    assert J_f[0, 0] == pytest.approx(2.0 * fprime, rel=1e-8)
    assert J_f[0, 2] == pytest.approx(-2.0 * fprime, rel=1e-8)
    # y1 -> y1 + δ: the two neighbours push sideways (+2 f/R0); the adjacent layers restore.
    integral = st.adjacent_layer_integral(tau, R0)
    assert J_f[1, 1] == pytest.approx(2.0 * f0 / R0 + 2.0 * integral / R0, rel=1e-10)
    assert J_f[1, 3] == pytest.approx(-2.0 * f0 / R0, rel=1e-10)


# --------------------------------------------------------- invariances
def test_base_state_is_a_fixed_point(layer):
    for g in RATES:
        np.testing.assert_allclose(layer.velocities(layer.base_state, PV.gdot_star_per_gdot * g),
                                   0.0, atol=1e-13)


def test_uniform_x_translation_changes_no_velocity(layer):
    """The neutral mode: u∞ = (y, 0) and all separations are unchanged by x -> x + c."""
    x = layer.base_state + np.array([0.03, -0.02, -0.01, 0.04])
    shift = np.array([0.37, 0.0, 0.37, 0.0])
    np.testing.assert_allclose(layer.velocities(x + shift, 20.0), layer.velocities(x, 20.0),
                               atol=1e-13)


@pytest.mark.parametrize("g", RATES)
def test_translation_vector_is_a_null_vector(jac, g):
    J = jac.at(PV.gdot_star_per_gdot * g)
    np.testing.assert_allclose(J @ np.array([1.0, 0.0, 1.0, 0.0]), 0.0, atol=1e-13)


def test_point_reflection_symmetry(layer):
    """Reflection p -> (R0, 0) − p swaps particles 1 and 2 and maps the flow onto itself."""
    x = layer.base_state + np.array([0.02, 0.03, -0.015, 0.01])
    R0 = layer.R0

    def reflect(v, positions=True):
        out = -np.array([v[2], v[3], v[0], v[1]])
        if positions:
            out[0] += R0
            out[2] += R0
        return out

    u = layer.velocities(x, 15.0)
    np.testing.assert_allclose(layer.velocities(reflect(x), 15.0), reflect(u, positions=False),
                               atol=1e-13)


# ----------------------------------------------------------------- S5
@pytest.mark.reproduction
@pytest.mark.parametrize("g", RATES)
def test_s5_exact_jacobian_matches_fourth_order_fd(layer, jac, g):
    gs = PV.gdot_star_per_gdot * g
    diff = st.compare_jacobians(jac.at(gs), st.fd_jacobian(layer, gs, step=1e-4))
    assert max(diff.values()) <= 1e-8, diff


@pytest.mark.parametrize("model", ["exact_minus_isolated", "exact_minus_r2binf"])
def test_exact_readings_jacobian_matches_fd(model):
    """The exact-function readings use Richardson scalar derivatives; still ≤ 1e-8 vs FD."""
    try:
        layer = st.SlidingLayer(lubrication=model)
        jac = layer.jacobian()
    except (NotImplementedError, OSError) as exc:  # pragma: no cover - until two_sphere ships it
        pytest.xfail(f"two_sphere form='exact' unavailable: {exc}")
    gs = PV.gdot_star_per_gdot * 40.0
    diff = st.compare_jacobians(jac.at(gs), st.fd_jacobian(layer, gs, step=1e-4))
    assert max(diff.values()) <= 1e-8, diff
    assert st.sign_pattern_ok(st.modes(jac.at(PV.gdot_star_per_gdot * 100.0)).eigenvectors[:, 2])


def test_exact_jacobian_away_from_the_base_state(layer):
    x = layer.base_state + np.array([0.01, 0.02, -0.01, -0.005])
    J = layer.jacobian(x).at(30.0)
    Jfd = st.fd_jacobian(layer, 30.0, step=1e-4, xhat=x)
    assert np.max(np.abs(J - Jfd)) / np.max(np.abs(J)) < 1e-8


def test_fd_comparison_detects_an_error(jac):
    J = jac.at(20.0)
    wrong = J.copy()
    wrong[1, 0] *= 1.0 + 1e-6
    assert st.compare_jacobians(J, wrong)["matrix"] > 1e-8


# ----------------------------------------------------------------- S2
@pytest.mark.reproduction
def test_s2_four_real_simple_eigenvalues_one_neutral(layer, jac):
    rates = np.arange(1.0, 101.0)
    res = st.sweep(layer, rates, jac=jac)
    assert res.max_imag <= 1e-12
    assert res.neutral_max_abs < 1e-10
    assert res.min_separation > 0.0
    # the three others are stable at low shear and lose stability with the shear rate
    assert np.all(res.eigenvalues[0, 1:] < 0)
    assert np.all(np.diff(res.eigenvalues[:, 1:], axis=0) > 0)


def test_block_structure_of_the_coefficient_matrix(jac):
    m = st.modes(jac.at(40.0))
    assert m.block_leak < 1e-13
    # neutral mode is the uniform x translation
    np.testing.assert_allclose(m.eigenvectors[:, 0], np.array([1, 0, 1, 0]) / math.sqrt(2), atol=1e-12)


# ----------------------------------------------------------------- S4
@pytest.mark.reproduction
def test_s4_most_unstable_mode_shape_at_100(jac):
    m = st.modes(jac.at(PV.gdot_star_per_gdot * 100.0))
    assert m.eigenvalues[2] == max(m.eigenvalues)
    assert st.sign_pattern_ok(m.eigenvectors[:, 2])
    assert np.linalg.norm(m.eigenvectors[:, 2]) == pytest.approx(1.0, abs=1e-14)


def test_sign_pattern_rejects_other_shapes():
    assert not st.sign_pattern_ok([0.2, -0.6, -0.2, 0.6])   # +x, −y: extensional axis
    assert not st.sign_pattern_ok([0.2, 0.6, 0.2, 0.6])     # translation
    assert not st.sign_pattern_ok([0.2, 0.6, -0.21, -0.6])  # unequal amounts
    assert st.sign_pattern_ok([-0.2, -0.6, 0.2, 0.6])       # overall sign is free


# ----------------------------------------------------------------- S3
def test_critical_rate_is_a_root_of_the_least_stable_eigenvalue(jac):
    gc = st.critical_gdot_star(jac)
    assert math.isfinite(gc)
    assert abs(st.modes(jac.at(gc)).least_stable) < 1e-10
    assert st.modes(jac.at(0.99 * gc)).least_stable < 0 < st.modes(jac.at(1.01 * gc)).least_stable


@pytest.mark.reproduction
def test_s3_critical_shear_rate_in_band(jac):
    """The default, the 4 x 4 translational reading of eqs. (15)-(17), is in S3's band."""
    assert st.DEFAULT_ROTATION == "translational"
    gc = st.critical_gdot_star(jac) / PV.gdot_star_per_gdot
    assert S3_BAND[0] <= gc <= S3_BAND[1]


def test_translational_reading_is_the_translational_block():
    """ω = ω∞: the velocities solve A·(U − U∞) = B_F + F_p with the A block alone.

    Built here from the public pair blocks (isolated sphere + both pairs),
    independently of ``SlidingLayer._system``: the 6 x 6 per-particle blocks
    are summed, the (U_x, U_y) rows and columns kept.
    """
    from sdrepro.hydro.pair_blocks import pair_resistance_blocks

    layer = st.SlidingLayer(rotation="translational")
    x = layer.base_state + np.array([0.01, 0.02, -0.015, -0.005])
    R = np.zeros((12, 12))
    iso = pair_resistance_blocks(st.ISOLATED_SCALARS[0::2], st.ISOLATED_SCALARS[1::2], np.array([1.0, 0]))
    R[:6, :6] += iso[0]
    R[6:, 6:] += iso[3]
    for delta in layer.pair_separations(x):
        r = np.hypot(*delta)
        v = layer.provider.values(r)
        b = pair_resistance_blocks(v[0::2], v[1::2], delta / r)
        R[:6, :6] += b[0]
        R[:6, 6:] += b[1]
        R[6:, :6] += b[2]
        R[6:, 6:] += b[3]
    u = [0, 1, 6, 7]
    e = [3, 4, 5, 9, 10, 11]
    _, _, force, _ = layer._system(x)
    gs = 20.0
    V = np.linalg.solve(R[np.ix_(u, u)], R[np.ix_(u, e)] @ np.tile(st.STRAIN_VECTOR, 2) + force / gs)
    np.testing.assert_allclose(layer.velocities(x, gs), V + np.array([x[1], 0, x[3], 0]),
                               rtol=1e-12, atol=1e-14)
    # and differs from the torque-free reading away from symmetry
    tf = st.SlidingLayer(rotation="torque_free").velocities(x, gs)
    assert np.max(np.abs(tf - layer.velocities(x, gs))) > 1e-4


@pytest.mark.reproduction
def test_both_rotation_readings_reported():
    """Both readings' critical rates (the torque-free one is the former default, 64.4 1/s)."""
    rows = st.sensitivity_table(models=["near_field"])
    by = {r["rotation"]: r for r in rows if r["rotation"]}
    assert set(by) == set(st.ROTATION_READINGS)
    assert by["translational"]["default"] and not by["torque_free"]["default"]
    assert S3_BAND[0] <= by["translational"]["critical_shear_rate"] <= S3_BAND[1]
    assert by["torque_free"]["critical_shear_rate"] > S3_BAND[1]


@pytest.mark.reproduction
def test_s3_sensitivity_table_covers_every_reading():
    rows = st.sensitivity_table()
    names = [r["model"] for r in rows]
    assert names == list(st.LUBRICATION_MODELS) * len(st.ROTATION_READINGS) + ["paper"]
    by_name = {r["model"]: r for r in rows if r["rotation"] == st.DEFAULT_ROTATION}
    assert by_name["near_field"]["default"]
    for r in rows[:-1]:
        assert r["status"] == "ok" or r["status"].startswith("unavailable"), r
    for name in ("singular", "near_field"):
        assert 1.0 < by_name[name]["critical_shear_rate"] < 1000.0


# ------------------------------------------------------------- the map
def test_scaling_identity_of_the_critical_rate():
    """gdot_c ∝ eps psi0² / (eta_s a²) at fixed tau and phi_a (section 3.3)."""
    base = st.critical_shear_rate_si(TABLE1)
    scaled = SuspensionParameters(phi_v=TABLE1.phi_v, radius=0.7 * TABLE1.radius,
                                  debye_length=0.7 * TABLE1.debye_length, eta_s=3.0 * TABLE1.eta_s,
                                  psi0=1.5 * TABLE1.psi0, dielectric=2.0 * TABLE1.dielectric)
    other = st.critical_shear_rate_si(scaled)
    assert other["tau"] == pytest.approx(base["tau"], rel=1e-14)
    expected = 2.0 * 1.5**2 / (3.0 * 0.7**2)
    assert other["critical_shear_rate"] / base["critical_shear_rate"] == pytest.approx(expected, rel=1e-9)


def test_stability_map_small_grid():
    smap = st.stability_map([20.0, 47.656], [0.70, 0.74])
    assert smap.critical_gdot_star.shape == (2, 2)
    assert set(smap.status.ravel()) <= set(st.CRITICAL_STATUS)
    assert smap.critical_gdot_star[1, 1] == pytest.approx(st.critical_gdot_star(
        st.SlidingLayer().jacobian()), rel=1e-9)


def test_stability_map_rejects_bad_grid():
    with pytest.raises(ValueError, match="phis"):
        st.stability_map([20.0], [0.9])


# ------------------------------------------------------------ CLI + script
def test_cli_json_has_the_issue_keys(capsys):
    from sdrepro.cli_stability import main

    assert main(["--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    for key in ("integral_over_R0", "critical_shear_rate", "critical_gdot_star", "shear_rates",
                "eigenvalues", "neutral_mode_max_abs", "most_unstable_eigenvector_at_100",
                "lubrication_model", "sensitivity"):
        assert key in data, key
    assert len(data["eigenvalues"]) == len(data["shear_rates"])
    assert all(len(row) == 4 for row in data["eigenvalues"])


def test_cli_map_writes_files_and_rejects_bad_input(tmp_path, capsys):
    from sdrepro.cli_stability import main

    assert main(["map", "--n-tau", "2", "--n-phi", "2", "--out", str(tmp_path), "--no-plot",
                 "--psi0", "0.05"]) == 0
    data = json.loads((tmp_path / "stability_map.json").read_text())
    assert data["suspension"]["psi0"] == 0.05
    assert (tmp_path / "stability_map.csv").read_text().count("\n") == 5
    assert main(["map", "--phi-max", "0.9", "--out", str(tmp_path)]) == 2
    assert main(["map", "--psi0", "-1", "--out", str(tmp_path)]) == 2
    assert "psi0" in capsys.readouterr().err


@pytest.mark.reproduction
def test_reproduction_script_verdicts(tmp_path):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "reproductions" / "stability.py"
    spec = importlib.util.spec_from_file_location("repro_stability", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    rc = module.main(["--out", str(tmp_path), "--no-plot"])
    verdicts = json.loads((tmp_path / "verdicts.json").read_text())["verdicts"]
    for cid in ("S1_adjacent_layer_integral", "S2_modes", "S4_unstable_mode_shape", "S5_jacobian_check"):
        assert verdicts[cid]["verdict"] == "pass", (cid, verdicts[cid])
    assert verdicts["S3_critical_shear_rate"]["verdict"] == "pass"
    misses = [c for c, v in verdicts.items() if v["verdict"] == "miss"]
    assert rc == (1 if misses else 0)
    assert not (tmp_path / "figure12.csv").exists()  # --no-plot: no figures, no figure tables
    # the evaluator fails S2 on a complex pair and S4 on another mode shape
    from sdrepro.evaluate_stability import stability_verdicts

    summary = json.loads((tmp_path / "summary.json").read_text())
    summary["max_imag"] = 1e-6
    summary["most_unstable_eigenvector_at_100"] = [0.5, 0.5, 0.5, 0.5]
    bad = {v.claim_id: v.verdict for v in stability_verdicts(summary).verdicts}
    assert bad["S2_modes"] == "miss" and bad["S4_unstable_mode_shape"] == "miss"
    assert bad["S1_adjacent_layer_integral"] == "pass"


def test_figure12_and_13_tables_from_a_summary(tmp_path):
    """Figure tables and plots of sdrepro.analysis.stability_plots on a small sweep."""
    from sdrepro.analysis import stability_plots as plots

    pv = paper_values()
    rates = np.array([1.0, 40.0, 100.0])
    readings = {}
    for rot in st.ROTATION_READINGS:
        layer = st.SlidingLayer(rotation=rot)
        res = st.sweep(layer, rates, pv.gdot_star_per_gdot)
        m = st.modes(layer.jacobian().at(pv.gdot_star_per_gdot * 100.0))
        readings[rot] = {"eigenvalues": res.eigenvalues.tolist(), "critical_shear_rate": res.critical_shear_rate,
                         "most_unstable_eigenvector_at_100": m.eigenvectors[:, 2].tolist(),
                         "most_unstable_eigenvalue_at_100": float(m.eigenvalues[2])}
    layer = st.SlidingLayer()
    summary = {"shear_rates": rates.tolist(), "gdot_star": (pv.gdot_star_per_gdot * rates).tolist(),
               "readings": readings, "parameters": {"R0": layer.R0}, "mode_labels": list(st.MODE_LABELS),
               "rotation_reading": {"name": "translational"}, "lubrication_model": {"name": "near_field"}}
    f12 = plots.figure12_csv(summary).splitlines()
    assert len(f12) == 1 + rates.size and len(f12[0].split(",")) == 2 + 4 * len(readings)
    assert float(f12[2].split(",")[0]) == 40.0
    pts = plots.figure13_points(summary)
    assert len(pts) == len(readings) * 4 * 2  # copies -1..2, two particles
    for rot, copy, p, xb, xp in pts:
        v = np.array(readings[rot]["most_unstable_eigenvector_at_100"]).reshape(2, 2)[p - 1]
        np.testing.assert_allclose(xp - xb, plots.FIGURE13_AMPLITUDE * v, atol=1e-15)
        assert xb[0] == pytest.approx((2 * copy + p - 1) * layer.R0) and xb[1] == 0.0
    assert len(plots.figure13_csv(summary).splitlines()) == 1 + len(pts)
    plots.plot_figure12(summary, tmp_path / "f12.png")
    plots.plot_figure13(summary, tmp_path / "f13.png")
    assert (tmp_path / "f12.png").stat().st_size > 10_000 and (tmp_path / "f13.png").stat().st_size > 10_000


def test_stability_and_floquet_scripts_are_thin():
    """Issue 13 item 2: each under 150 lines, no sys.path, no other script imported, no
    numerics of its own (numpy is the package's business)."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "reproductions"
    scripts = {p.stem for p in root.glob("*.py")} | {"reproductions"}
    for name in ("stability", "floquet"):
        text = (root / f"{name}.py").read_text()
        assert len(text.splitlines()) < 150, (name, len(text.splitlines()))
        assert "sys.path" not in text, name
        imported = set()
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                imported.add((node.module or "").split(".")[0] if not node.level else "<relative>")
        assert not imported & (scripts | {"<relative>"}), (name, imported & scripts)
        assert not imported & {"numpy", "scipy"}, (name, imported)


# ------------------------------------------------ cross-implementation
def _four_particle_velocities(layer, xhat, gdot_star, lubrication):
    """The same layer as 4 particles in a periodic cell hx = 4 R0, assembled by
    ``sdrepro.hydro.resistance`` (Lees–Edwards box, pair search, pair-list lift)."""
    from sdrepro.box import LeesEdwardsBox
    from sdrepro.hydro.resistance import assemble_resistance

    R0 = layer.R0
    p = np.array([[xhat[0], xhat[1]], [xhat[2], xhat[3]],
                  [xhat[0] + 2 * R0, xhat[1]], [xhat[2] + 2 * R0, xhat[3]]])
    R = assemble_resistance(p, LeesEdwardsBox(4 * R0, 20.0), 0.0, far_field="none",
                            lubrication=lubrication, cutoff=3.0)
    # torque-free: (U, Omega) unknowns; translational reading: U only (Omega = Omega_inf)
    per = 3 if layer.rotation == "torque_free" else 2
    kin = np.concatenate([np.arange(6 * k, 6 * k + per) for k in range(4)])
    strain = np.concatenate([np.arange(6 * k + 3, 6 * k + 6) for k in range(4)])
    torque_free = st.SlidingLayer(tau=layer.tau, phi_a=layer.phi_a, rotation="torque_free")
    _, _, force2, _ = torque_free._system(xhat)  # unit-strength (F, T) of particles 1, 2
    force2 = np.concatenate([force2[0:per], force2[3:3 + per]])
    force = np.concatenate([force2, force2]) / gdot_star
    V = np.linalg.solve(R[np.ix_(kin, kin)], R[np.ix_(kin, strain)] @ np.tile(st.STRAIN_VECTOR, 4) + force)
    return np.array([xhat[1] + V[0], V[1], xhat[3] + V[per], V[per + 1]]), V


@pytest.mark.parametrize("rotation", sorted(st.ROTATION_READINGS))
def test_velocities_match_the_periodic_resistance_assembly(rotation):
    layer = st.SlidingLayer(rotation=rotation)
    x = layer.base_state + np.array([0.012, -0.008, -0.01, 0.015])
    mine = layer.velocities(x, 30.0)
    theirs, V = _four_particle_velocities(layer, x, 30.0, "lubrication")
    np.testing.assert_allclose(mine, theirs, rtol=1e-11, atol=1e-13)
    # periodicity of eq. (10): particles 3, 4 move like 1, 2
    half = len(V) // 2
    np.testing.assert_allclose(V[half:], V[:half], atol=1e-12)


def test_numerical_scalar_derivative_path_gives_the_same_jacobian(jac):
    """FunctionProvider (Richardson derivatives) on the near-field forms == analytic path."""
    from sdrepro.hydro.two_sphere import scalar_table

    prov = st.FunctionProvider("near_field_numeric", "test", lambda r: scalar_table(np.array([r]), "lubrication")[0],
                               lambda r: st.ISOLATED_SCALARS)
    other = st.SlidingLayer(lubrication=prov).jacobian()
    np.testing.assert_allclose(other.hydro, jac.hydro, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(other.force, jac.force, rtol=1e-8, atol=1e-8)


class _CutoffNearField:
    """Near-field pair part, switched off beyond r = 3 (isolates one pair of the layer)."""

    name = "near_field_cut"
    description = "test"
    derivative_method = "analytic"

    def __init__(self):
        self._inner = st.NearFieldProvider()

    def values(self, r):
        return self._inner.values(r) if r < 3.0 else np.zeros(22)

    def derivatives(self, r):
        return self._inner.derivatives(r) if r < 3.0 else np.zeros(22)


@pytest.mark.parametrize("gap", [0.01, 0.05])
def test_single_pair_on_the_compressional_axis_follows_batchelor_green(gap):
    """Force- and torque-free pair, d at −45°: (U2 − U1)·d = r (d·E∞·d)(1 − A(r)) with
    A = (4/(3r)) (X^G_11 − X^G_12)/(X^A_11 − X^A_12) (Batchelor & Green 1972; physics
    reference §7c) — checks the strain coupling G̃ of the model, sign and size."""
    layer = st.SlidingLayer(phi_a=0.3, lubrication=_CutoffNearField(), include_in_layer_force=False,
                            include_adjacent_layers=False)
    r = 2.0 + gap
    d = np.array([1.0, -1.0]) / math.sqrt(2.0)
    x = np.array([0.0, 0.0, r * d[0], r * d[1]])
    u = layer.velocities(x, 1.0)
    s = resistance_scalars(r, "lubrication")
    A = 4.0 / (3.0 * r) * (s["XG11"] - s["XG12"]) / (s["XA11"] - s["XA12"])
    approach = (u[2:4] - u[0:2]) @ d
    assert approach == pytest.approx(r * (d[0] * d[1]) * (1.0 - A), rel=1e-12)
    assert approach < 0.0  # the pair closes along the compressional axis


def test_critical_rate_closed_form_from_the_pair_block(jac):
    """Mirror x -> −x reverses the shear (Stokes reversibility): the hydrodynamic pair block
    is off-diagonal and the force block diagonal, [[f/g, c1], [c2, k/g]] with g = gdot*;
    its determinant vanishes, and a mode crosses zero, at g = sqrt(f k / (c1 c2))."""
    T = st.SYMMETRY_BASIS.T
    H = (T @ jac.hydro @ T.T)[2:4, 2:4]
    F = (T @ jac.force @ T.T)[2:4, 2:4]
    assert abs(H[0, 0]) < 1e-13 and abs(H[1, 1]) < 1e-13
    assert abs(F[0, 1]) < 1e-12 and abs(F[1, 0]) < 1e-12
    closed = math.sqrt(F[0, 0] * F[1, 1] / (H[0, 1] * H[1, 0]))
    assert st.critical_gdot_star(jac) == pytest.approx(closed, rel=1e-10)


def test_pair_block_summary_matches_the_root(jac):
    pb = st.pair_block(jac)
    assert pb["symmetry_residual"] < 1e-12
    assert pb["c1_dux_dy"] > 0 and pb["c2_duy_dx"] > 0 and pb["f_x_force"] < 0 and pb["k_y_force"] < 0
    assert pb["critical_gdot_star_closed_form"] == pytest.approx(st.critical_gdot_star(jac), rel=1e-10)


def test_without_in_layer_repulsion_the_layer_is_always_unstable():
    layer = st.SlidingLayer(include_in_layer_force=False)
    gc, status = st.critical_gdot_star(layer.jacobian(), return_status=True)
    assert math.isnan(gc) and status == "unstable_below_range"


class _CutoffExact(_CutoffNearField):
    """Exact two-sphere pair part (minus the isolated sphere), switched off beyond r = 3."""

    def __init__(self):
        self._inner = st.lubrication_provider("exact_minus_isolated")


#: Batchelor & Green (1972) A(r) for equal spheres from Lamb's-method scalar tables
#: (Wilson 2013, via Townsend's tables), as tabulated in the project's physics reference §7c.
BATCHELOR_GREEN_A = {2.05: 0.841839, 2.5: 0.347646}


@pytest.mark.parametrize("r", sorted(BATCHELOR_GREEN_A))
def test_single_pair_with_exact_functions_matches_the_tabulated_batchelor_green_a(r):
    try:
        layer = st.SlidingLayer(phi_a=0.3, lubrication=_CutoffExact(), include_in_layer_force=False,
                                include_adjacent_layers=False)
        d = np.array([1.0, -1.0]) / math.sqrt(2.0)
        u = layer.velocities(np.array([0.0, 0.0, r * d[0], r * d[1]]), 1.0)
    except (NotImplementedError, OSError) as exc:  # pragma: no cover - until two_sphere ships it
        pytest.xfail(f"two_sphere form='exact' unavailable: {exc}")
    approach = (u[2:4] - u[0:2]) @ d
    A = 1.0 - approach / (r * d[0] * d[1])
    assert A == pytest.approx(BATCHELOR_GREEN_A[r], abs=2e-6)
