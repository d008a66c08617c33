"""Floquet analysis of the sheared square lattice with the full SD model (sdrepro.floquet).

N = 16 (the smallest square lattice whose cell holds the 4 a lubrication cutoff)
at 100 1/s, where the lattice is unstable; dt = 4e-3 keeps each flow map short
(the convergence test compares it with 2e-3). Independent checks: the point
symmetry of the lattice (the disturbance velocity vanishes), the relabelling
predicted by the affine motion, the exact neutral Jordan pair [[1, T], [0, 1]],
the full 2N-direction matrix against the symmetry reconstruction, and a direct
20-period integration against the multiplier.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sdrepro import engine
from sdrepro import floquet as fl

N = 16
M_SIDE = 4
RATE = 100.0  # [1/s]
DT = 4e-3     # [strain]


@pytest.fixture(scope="module")
def sym():
    return fl.lattice_floquet(RATE, N, dt=DT)


def test_lattice_is_an_exact_time_periodic_solution(sym):
    scene = fl.floquet_scene(RATE, N, dt=DT)
    res = fl.base_residual(scene, strain=0.37)  # a sheared, non-square instant
    assert res["max_disturbance"] <= 1e-12 * res["velocity_scale"]
    assert sym.base_disturbance <= 1e-12 * res["velocity_scale"]
    # after T = 1, particle (i, j) at x = (i + 1/2) R0 has moved by (j + 1/2) R0, to
    # (i + j + 1) R0: site i + j shifted by +R0/2 (or site i + j + 1 by -R0/2), predicted
    # from the affine motion
    x0 = engine.lattice_positions(N, scene.box.hx)
    x1 = fl.flow_map(scene, x0, 0.0, fl.LATTICE_PERIOD)
    perm, shift, resid = fl.lattice_relabelling(scene, x0, x1, 1.0)
    i, j = np.arange(N) % M_SIDE, np.arange(N) // M_SIDE
    R0 = scene.box.hx / M_SIDE
    assert abs(abs(shift[0]) - R0 / 2) < 1e-10 and abs(shift[1]) < 1e-10
    extra = 0 if shift[0] > 0 else 1
    np.testing.assert_array_equal(perm, j * M_SIDE + (i + j + extra) % M_SIDE)
    assert resid < 1e-10


def test_a_perturbed_lattice_is_not_accepted_as_periodic():
    scene = fl.floquet_scene(RATE, N, dt=DT)
    x0 = engine.lattice_positions(N, scene.box.hx)
    x1 = x0.copy()
    x1[3] += [1e-4, 0.0]
    with pytest.raises(ValueError, match="not periodic"):
        fl.lattice_relabelling(scene, x0, x1, 0.0)


def test_neutral_pair_is_the_exact_jordan_block(sym):
    # uniform x translation: mu = 1; uniform y translation gains T along x
    np.testing.assert_allclose(sym.neutral_block, [[1.0, 1.0], [0.0, 1.0]], atol=1e-4)
    assert sym.neutral_max_abs < 1e-4
    # a Jordan pair: the multipliers are within ~sqrt(FD error) of 1, not exactly 1
    assert max(abs(m - 1) for m in sym.neutral_multipliers) < 1e-2


def test_symmetry_reconstruction_matches_the_full_2n_direction_matrix(sym):
    full = fl.lattice_floquet(RATE, N, dt=DT, method="full")
    assert full.counts["runs"] == 2 * N + 1 and sym.counts["runs"] == 3
    scale = np.max(np.abs(full.monodromy))
    assert np.max(np.abs(full.monodromy - sym.monodromy)) / scale < 1e-5
    assert full.full_block_residual < 1e-5  # block diagonal in the along-layer sectors
    for p in range(M_SIDE):
        np.testing.assert_allclose(full.sectors[p], sym.sectors[p], atol=1e-5)
    # the sector blocks reproduce the full matrix's spectrum (neutral pair aside)
    mu_full = np.sort(np.abs(np.linalg.eigvals(full.monodromy)))
    mu_sec = np.sort(np.concatenate([np.abs(sym.multipliers[p]) for p in range(M_SIDE)] +
                                    [np.abs(sym.neutral_multipliers)]))
    np.testing.assert_allclose(mu_sec, mu_full, atol=2e-3)  # sqrt-sensitive Jordan pair
    assert sym.leading_sector == 2 and sym.leading_exponent > 0.3


def test_exponent_converges_in_dt_t_inv_and_perturbation_size(sym):
    base = sym.leading_exponent
    half_dt = fl.lattice_floquet(RATE, N, dt=DT / 2).leading_exponent
    assert abs(half_dt - base) < 1e-3        # first order in dt: 4.5e-4 measured
    half_tinv = fl.lattice_floquet(RATE, N, dt=DT, t_inv=0.05).leading_exponent
    assert abs(half_tinv - base) / base < 0.05  # ~2% measured
    big_eps = fl.lattice_floquet(RATE, N, dt=DT, eps=1e-6).leading_exponent
    central = fl.lattice_floquet(RATE, N, dt=DT, central=True).leading_exponent
    assert abs(big_eps - base) < 1e-5 and abs(central - base) < 1e-5


def test_direct_integration_for_20_periods_grows_at_the_computed_multiplier(sym):
    """A perturbation along the leading real eigenvector, integrated in one 20-strain run."""
    w, v = np.linalg.eig(sym.monodromy)
    k = int(np.argmax(np.where(np.abs(w.imag) < 1e-9, w.real, -np.inf)))
    mu = float(w[k].real)
    assert mu > 1.3
    vec = np.real(v[:, k]).reshape(N, 2)
    vec /= np.linalg.norm(vec)
    scene = fl.floquet_scene(RATE, N, dt=DT)
    x0 = engine.lattice_positions(N, scene.box.hx)
    amp = 1e-9
    periods = 20
    xb = fl.flow_map(scene, x0, 0.0, periods)
    xp = fl.flow_map(scene, x0 + amp * vec, 0.0, periods)
    grown = np.linalg.norm(scene.box.minimum_image(xp - xb, periods)) / amp
    rate_direct = math.log(grown) / periods
    assert abs(rate_direct - math.log(mu)) < 0.01 * math.log(mu)


def test_ftle_on_the_lattice_along_its_leading_mode_gives_the_floquet_exponent(sym):
    """The layered-state path (projection, renormalisation) on the exact lattice base."""
    w, v = np.linalg.eig(sym.monodromy)
    k = int(np.argmax(np.where(np.abs(w.imag) < 1e-9, w.real, -np.inf)))
    scene = fl.floquet_scene(RATE, N, dt=DT)
    x0 = engine.lattice_positions(N, scene.box.hx)
    res = fl.layered_ftle(RATE, N, start=x0, periods=6, dt=DT, direction=np.real(v[:, k]))
    assert abs(res.exponent - math.log(w[k].real)) < 1e-3
    assert res.error < 1e-3 and res.base_drift < 1e-10 and res.leading_sector == 2


def test_critical_rate_interpolation():
    assert fl.critical_rate([10, 20, 40], [-0.2, -0.1, 0.1])[0] == pytest.approx(math.sqrt(20 * 40))
    assert fl.critical_rate([10, 20], [0.1, 0.2])[1] == "unstable_at_all_rates"
    assert fl.critical_rate([10, 20], [-0.1, -0.2])[1] == "stable_at_all_rates"


def test_cli_json_keys_and_bad_input(capsys):
    from sdrepro.cli_floquet import main

    assert main(["--n", "16", "--rates", "100", "--dt", str(DT), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for key in ("rates", "leading_exponent", "sectors", "neutral_max_abs", "critical_rate", "base",
                "method", "wall_s"):
        assert key in out, key
    assert out["rates"] == [100.0] and out["leading_exponent"][0] > 0.3
    assert main(["--n", "15", "--rates", "20"]) == 2
    assert "--n" in capsys.readouterr().err
    assert main(["--n", "16", "--rates", "20,x"]) == 2
    assert "--rates" in capsys.readouterr().err


def test_make_floquet_reads_measured_rates_and_judges_the_extension_claims(tmp_path):
    """The claims read the simulations' numbers from results/ and are 'not run' without them."""
    from sdrepro.evaluate_stability import floquet_verdicts
    from sdrepro.protocols import floquet as mod

    empty = mod.measured_growth(tmp_path)
    assert not empty["figure8"] and empty["sources"]["figure8"].startswith("absent")
    (tmp_path / "figure8").mkdir()
    (tmp_path / "figure8" / "growth_rates.csv").write_text(
        "shear_rate_1_per_s,fitted_rate,stderr\n20,0.2,0.01\n30,0.3,0.01\n100,0.5,0.01\n")
    (tmp_path / "figure15").mkdir()
    (tmp_path / "figure15" / "verdicts.json").write_text(json.dumps(
        {"verdicts": {"Z5_doublets_all_N": {"value": {"36": {"rate": 0.2}, "81": {"rate": 0.2},
                                                         "100": {"rate": 0.2}}}}}))
    (tmp_path / "figure3").mkdir()
    (tmp_path / "figure3" / "verdicts.json").write_text(json.dumps(
        {"verdicts": {"V4_critical_shear_rate_N25": {"value": 12.0}}}))
    measured = mod.measured_growth(tmp_path)
    assert measured["figure8"] == {20.0: 0.2, 30.0: 0.3, 100.0: 0.5}
    assert measured["figure16"] == {36: 0.2, 81: 0.2, 100: 0.2}
    crit = mod.simulated_critical_rates(tmp_path)
    assert crit["rates"] == {25: 12.0}

    def lattice(n, sig):  # synthetic summaries: exponents = ratio x measured
        pts = [{"kind": "lattice", "n": n, "rate": r, "leading_exponent": s, "leading_sector": 1,
                "sectors": {"p=0": 0.0}, "neutral_max_abs": 0.0, "error": None, "wall_s": 0.0}
               for r, s in sig.items()]
        return fl.summarise(pts, "lattice", dt=1e-3, t_inv=0.1, eps=1e-7)

    good = {("lattice", 25): lattice(25, {10.0: -0.1, 20.0: 0.2, 30.0: 0.3, 100.0: 0.5}),
            **{("lattice", n): lattice(n, {20.0: 0.2}) for n in (36, 81, 100)}}
    v = {x.claim_id: x.verdict for x in floquet_verdicts(good, measured, crit).verdicts}
    assert v["X1_floquet_vs_growth_N25"] == "pass" and v["X2_floquet_vs_growth_sizes"] == "pass"
    assert v["X3_floquet_critical_rate"] == "pass"  # crossing 12.6 1/s (log interpolation) vs 12
    bad = dict(good)
    bad[("lattice", 25)] = lattice(25, {10.0: -0.4, 20.0: -0.01, 30.0: 0.15, 100.0: 0.5})
    v = {x.claim_id: x.verdict for x in floquet_verdicts(bad, measured, crit).verdicts}
    assert v["X1_floquet_vs_growth_N25"] == "miss" and v["X3_floquet_critical_rate"] == "miss"
    v = {x.claim_id: x.verdict for x in floquet_verdicts(good, empty, {"rates": {}, "sources": {}}).verdicts}
    assert set(v.values()) == {"not run"}


def test_floquet_rate_sets_come_from_the_rules_table_and_bad_sizes_are_refused():
    from sdrepro.protocols import floquet as protocol
    from sdrepro.validation import load_rules

    table = load_rules()["floquet"]
    assert protocol.lattice_rates()[25] == tuple(table["lattice_rates_n25"].value)
    assert sorted(protocol.lattice_rates()) == [25, 36, 81, 100]
    assert sorted(protocol.layered_rates()) == [25, 36]
    # every claim rate of X1 is computed for N = 25, X2's rate for every X2 size
    assert set(table["x1_rates"].value) <= set(protocol.lattice_rates()[25])
    for n in table["x2_sizes"].value:
        assert table["x2_rate"].value in protocol.lattice_rates()[n]
    with pytest.raises(ValueError, match=r"sizes \[49\] have no rate set"):
        protocol.check_request([25, 49], [25], 2)
    with pytest.raises(ValueError, match="--jobs"):
        protocol.check_request([25], [], 0)


def test_floquet_script_refuses_bad_sizes_before_any_work(tmp_path, capsys):
    import runpy
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "reproductions" / "floquet.py"
    main = runpy.run_path(str(script), run_name="repro_floquet")["main"]
    assert main(["--results", str(tmp_path), "--sizes", "25,x"]) == 2
    assert "--sizes" in capsys.readouterr().err
    assert main(["--results", str(tmp_path), "--sizes", "49"]) == 2
    assert "[49]" in capsys.readouterr().err
    assert not (tmp_path / "floquet").exists()


def test_floquet_csv_and_document_from_a_run(tmp_path):
    """csv_text / document of a FloquetRun from synthetic points (no engine)."""
    from sdrepro.evaluate_stability import floquet_verdicts
    from sdrepro.protocols import floquet as protocol

    pts = [{"kind": "lattice", "n": 25, "rate": r, "leading_exponent": s, "leading_sector": 1,
            "sectors": {"p=0": -0.5}, "neutral_max_abs": 1e-9, "error": None, "wall_s": 1.0}
           for r, s in ((10.0, -0.2), (20.0, 0.1))]
    summaries = {("lattice", 25): fl.summarise(pts, "lattice", dt=1e-3, t_inv=0.1, eps=1e-7)}
    measured = protocol.measured_growth(tmp_path)
    crit = protocol.simulated_critical_rates(tmp_path)
    run = protocol.FloquetRun(out=tmp_path, summaries=summaries,
                              points={("lattice", 25, p["rate"]): p for p in pts}, computed=0, jobs=1,
                              measured=measured, sim_crit=crit, model={"translational": {}, "torque_free": {}},
                              wall_s=0.0)
    rows = protocol.csv_text(run).splitlines()
    assert rows[0].startswith("base,n,shear_rate_1_per_s,leading_exponent")
    assert rows[1:] == ["lattice,25,10.0,-0.2,1,,-0.5,1e-09,1.0", "lattice,25,20.0,0.1,1,,-0.5,1e-09,1.0"]
    doc = protocol.document(run, floquet_verdicts(summaries, measured, crit))
    assert doc["S6_beside"]["per_rate"]["20"]["lattice_n25"] == 0.1
    assert doc["S6_beside"]["per_rate"]["12"]["lattice_n25"] is None
    assert set(doc["verdicts"]) == {"X1_floquet_vs_growth_N25", "X2_floquet_vs_growth_sizes",
                                    "X3_floquet_critical_rate"}
    assert all(v["verdict"] == "not run" for v in doc["verdicts"].values())
    # zero crossing between 10 and 20 1/s (log-rate interpolation of sdrepro.floquet.critical_rate)
    assert 10.0 < summaries[("lattice", 25)]["critical_rate"]["rate"] < 20.0
