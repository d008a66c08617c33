"""Scenes: shipped files, TOML/dict round trip, overrides, and every kind of bad input.

Paper values used here are copied from Dratler, Schowalter & Hoffman (1997):
section 2 ("tau = 47.656 and gdot* = 0.6575 gdot"; "tau1 = 1e6 and gdot1* = 1";
"phi_a = 0.74"), section 3 opening paragraph (ordered runs: dt = 1e-3,
T_inv = 0.1, T_s = 500; 4th-order Adams-Bashforth, section 2).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sdrepro.scene import (
    FarField,
    Flow,
    Integrator,
    Lubrication,
    Particles,
    Scene,
    SceneError,
    check_no_overlap,
    load_scene,
    parse_overrides,
)

SCENES = Path(__file__).resolve().parent.parent / "scenes"

PAPER_TAU = 47.656          # section 2
PAPER_GDOT_STAR_PER_GDOT = 0.6575  # section 2, [s]
PAPER_PHI_A = 0.74          # section 2
PAPER_TAU1, PAPER_GDOT1 = 1.0e6, 1.0  # section 2


def minimal(**over) -> dict:
    """A small valid scene dict; keyword arguments replace top-level entries."""
    d = {
        "name": "t",
        "duration": 1.0,
        "sample_every": 0.1,
        "particles": {"n": 25, "phi_a": 0.74, "init": "lattice"},
        "flow": {"shear_rate": 10.0},
        "effects": {"lubrication": {"form": "exact"}},
        "integrator": {"name": "ab4", "dt": 1e-3},
    }
    d.update(over)
    return d


def nested(d: dict, dotted: str, value) -> dict:
    """Copy of ``d`` with a dotted key set (tables created as needed)."""
    import copy

    d = copy.deepcopy(d)
    parts = dotted.split(".")
    cur = d
    for p in parts[:-1]:
        cur = cur.setdefault(p, {})
    cur[parts[-1]] = value
    return d


# --- shipped scenes ----------------------------------------------------------


@pytest.mark.parametrize("name", ["ordered-n25", "hard-sphere-n25", "paper-n25-12"])
def test_shipped_scene_loads_and_round_trips(name):
    scene = load_scene(SCENES / f"{name}.toml")
    assert scene.name == name
    assert Scene.from_dict(scene.to_dict()) == scene
    assert scene.particles.n == 25 and scene.particles.phi_a == PAPER_PHI_A


def test_ordered_scene_has_the_papers_ordered_settings():
    s = load_scene(SCENES / "ordered-n25.toml")
    assert s.particles.init == "lattice"
    assert s.flow.shear_rate == 10.0
    assert s.flow.gdot_star == pytest.approx(PAPER_GDOT_STAR_PER_GDOT * 10.0, rel=1e-14)
    assert s.far_field == FarField(kind="ewald", t_inv=0.1)
    assert s.lubrication.form == "exact"
    assert s.electrostatic.tau == PAPER_TAU
    assert s.electrostatic.gdot_star == s.flow.gdot_star
    assert s.overlap_repulsion is None
    assert (s.integrator.name, s.integrator.dt) == ("ab4", 1e-3)
    assert s.duration == 500.0
    assert s.stresslets and "viscosity" in s.observers


def test_hard_sphere_scene():
    s = load_scene(SCENES / "hard-sphere-n25.toml")
    assert s.flow.gdot_star == math.inf and s.flow.hard_spheres
    assert s.particles.init == "random" and isinstance(s.particles.seed, int)
    assert (s.overlap_repulsion.tau1, s.overlap_repulsion.gdot1_star) == (PAPER_TAU1, PAPER_GDOT1)
    assert s.integrator.name == "adaptive"
    assert s.electrostatic is None  # zero at gdot* = inf, so not declared


def test_paper_12_scene():
    s = load_scene(SCENES / "paper-n25-12.toml")
    assert s.particles.init == "lattice" and s.flow.shear_rate == 12.0
    assert s.flow.gdot_star == pytest.approx(PAPER_GDOT_STAR_PER_GDOT * 12.0, rel=1e-14)
    assert s.overlap_repulsion is not None and s.electrostatic is not None


# --- flow, effects, derived quantities ---------------------------------------------


def test_gdot_star_given_directly_and_infinite():
    assert Scene.from_dict(minimal(flow={"gdot_star": 3.0})).flow.gdot_star == 3.0
    for text in ("inf", "Inf", "infinity"):
        assert Scene.from_dict(minimal(flow={"gdot_star": text})).flow.gdot_star == math.inf


def test_shear_rate_and_consistent_gdot_star_both_accepted_inconsistent_refused():
    ok = Scene.from_dict(minimal(flow={"shear_rate": 2.0,
                                       "gdot_star": PAPER_GDOT_STAR_PER_GDOT * 2.0}))
    assert ok.flow.gdot_star == pytest.approx(1.315)
    with pytest.raises(SceneError, match=r"^flow: .*give only one"):
        Scene.from_dict(minimal(flow={"shear_rate": 2.0, "gdot_star": 5.0}))


def test_absent_or_none_effects_are_none():
    d = minimal(effects={"far_field": {"kind": "none"}, "lubrication": {"form": "exact"}})
    s = Scene.from_dict(d)
    assert s.far_field is None and s.electrostatic is None and s.overlap_repulsion is None
    d = minimal(effects={"far_field": {"kind": "ewald"}, "lubrication": {"form": "none"}})
    s = Scene.from_dict(d)
    assert s.lubrication is None and s.far_field.t_inv == 0.1


def test_box_is_the_square_cell_of_n_spheres():
    s = Scene.from_dict(minimal())
    h = math.sqrt(25 * math.pi / 0.74)  # h = (N pi / phi_a)^(1/2)
    assert s.cell_size == pytest.approx(h, rel=1e-15)
    box = s.box
    assert (box.hx, box.hy) == pytest.approx((h, h), rel=1e-15)


def test_python_api_equals_toml():
    s = Scene(name="t", particles=Particles(n=25, phi_a=0.74, init="lattice"),
              flow=Flow(shear_rate=10.0),
              lubrication=Lubrication(form="exact"), integrator=Integrator(name="ab4", dt=1e-3),
              duration=1.0, sample_every=0.1)
    assert s == Scene.from_dict(minimal())


#: Scene hashes of the shipped scenes at main 5bce78e, before the scene had the fields
#: effects.far_field.xi_cell_factor and effects.lubrication.min_gap: stored runs are keyed
#: by them, so a new field's default must leave them as they were.
SHIPPED_HASHES_BEFORE_THE_KNOB_FIELDS = {
    "hard-sphere-n25": "b42a0142cdd3a3b720e41a0e54529ecdaeeba2c7e73adff0d28c5b689a3d46d0",
    "ordered-n25": "878b1a96c0f017c0242c0928dfbebb62cd52637b477cfbb55f282d128e990909",
    "paper-n25-12": "b8f3a52b4f9ff6278e34bd7298d34679d2340c5f99773b9a3e0188411054eab6",
}


@pytest.mark.parametrize("name", sorted(SHIPPED_HASHES_BEFORE_THE_KNOB_FIELDS))
def test_splitting_and_gap_floor_defaults_leave_stored_hashes_unchanged(name):
    """The defaults of xi_cell_factor and min_gap are left out of the canonical scene, so the
    shipped scenes hash as before the fields existed; the default given explicitly is the
    same scene (same hash); another value is in the canonical scene and changes the hash."""
    path = SCENES / f"{name}.toml"
    s = load_scene(path)
    assert s.hash() == SHIPPED_HASHES_BEFORE_THE_KNOB_FIELDS[name]
    eff = s.to_dict()["effects"]
    assert "xi_cell_factor" not in eff["far_field"] and "min_gap" not in eff["lubrication"]
    explicit = load_scene(path, {"effects.far_field.xi_cell_factor": 3.0,
                                 "effects.lubrication.min_gap": 1e-12})
    assert explicit == s and explicit.hash() == s.hash()
    assert explicit.far_field.xi_cell_factor is None and explicit.lubrication.min_gap is None
    assert s.lubrication.gap_floor == 1e-12 and s.far_field.splitting(10.0, 10.0) is None
    for key, value in (("effects.far_field.xi_cell_factor", 1.5), ("effects.lubrication.min_gap", 1e-9)):
        other = load_scene(path, {key: value})
        assert other.hash() != s.hash()
        table, field = key.split(".")[1:]
        assert other.to_dict()["effects"][table][field] == value
        assert Scene.from_dict(other.to_dict()) == other  # round trip keeps the value
    assert load_scene(path, {"effects.lubrication.min_gap": 1e-9}).lubrication.gap_floor == 1e-9
    ff = load_scene(path, {"effects.far_field.xi_cell_factor": 1.5}).far_field
    assert ff.splitting(4.0, 9.0) == 1.5 / 6.0  # lambda = factor / sqrt(h_x h_y) [1/a]


def test_hash_ignores_duration_name_and_equilibration_only():
    base = Scene.from_dict(minimal())
    assert base.replace(duration=5.0, name="other", equilibration=0.5).hash() == base.hash()
    assert base.replace(integrator=Integrator(name="ab4", dt=5e-4)).hash() != base.hash()
    assert base.replace(sample_every=0.2).hash() != base.hash()


def test_relative_particle_path_is_resolved_against_the_scene_file(tmp_path):
    (tmp_path / "sub").mkdir()
    f = tmp_path / "sub" / "s.toml"
    f.write_text('name = "f"\n[particles]\nn = 4\nphi_a = 0.3\ninit = "file"\npath = "pos.txt"\n'
                 '[flow]\ngdot_star = 1.0\n[effects.lubrication]\nform = "exact"\ncutoff = 3.0\n')
    s = load_scene(f)
    assert Path(s.particles.path) == (tmp_path / "sub" / "pos.txt").resolve()


# --- overrides ---------------------------------------------------------------------


def test_parse_overrides_types():
    got = parse_overrides(["duration=20", "integrator.dt=5e-4", "integrator.name=adaptive",
                           'name="x y"', "effects.stresslets=false", "observers=['gaps']"])
    assert got == {"duration": 20, "integrator.dt": 5e-4, "integrator.name": "adaptive",
                   "name": "x y",
                   "effects.stresslets": False, "observers": ["gaps"]}
    assert isinstance(got["duration"], int)


def test_overrides_apply_and_are_type_checked():
    path = SCENES / "ordered-n25.toml"
    s = load_scene(path, parse_overrides(["duration=20", "integrator.dt=5e-4"]))
    assert s.duration == 20.0 and s.integrator.dt == 5e-4
    with pytest.raises(SceneError, match=r"^integrator\.dt: expected a number"):
        load_scene(path, {"integrator.dt": "fast"})
    with pytest.raises(SceneError,
                       match=r"^integrator\.dtt: unknown key; did you mean 'integrator\.dt'"):
        load_scene(path, {"integrator.dtt": 1e-3})


def test_flow_override_replaces_the_other_way_of_giving_the_rate():
    s = load_scene(SCENES / "ordered-n25.toml", {"flow.gdot_star": "inf"})
    assert s.flow.gdot_star == math.inf and s.flow.shear_rate is None
    s = load_scene(SCENES / "hard-sphere-n25.toml", {"flow.shear_rate": 12.0})
    assert s.flow.shear_rate == 12.0


def test_override_can_switch_an_effect_off_and_on():
    s = load_scene(SCENES / "ordered-n25.toml", {"effects.far_field.kind": "none",
                                                  "effects.far_field.t_inv": 0.1})
    assert s.far_field is None
    s = load_scene(SCENES / "ordered-n25.toml", {"effects.overlap_repulsion.tau1": 1e5})
    assert s.overlap_repulsion.tau1 == 1e5 and s.overlap_repulsion.gdot1_star == 1.0


# --- bad input: every error names its field -------------------------------------------

BAD = [
    # (dotted key or None, value, expected message start)
    ("particles.phi", 0.7, r"particles\.phi: unknown key; did you mean 'particles\.phi_a'"),
    ("duratoin", 2.0, r"duratoin: unknown key; did you mean 'duration'"),
    ("effects.electrostatic.tau1", 5.0,
     r"effects\.electrostatic\.tau1: unknown key; did you mean 'effects\.overlap_repulsion\.tau1'"),
    ("effects.viscous_heating", {}, r"effects\.viscous_heating: unknown key"),
    ("particles.n", 25.0, r"particles\.n: expected an integer"),
    ("particles.n", "25", r"particles\.n: expected an integer"),
    ("particles.n", True, r"particles\.n: expected an integer"),
    ("particles.n", 0, r"particles\.n: must be a positive integer"),
    ("particles.n", -4, r"particles\.n: must be a positive integer"),
    ("particles.n", 24, r"particles\.n: init = \"lattice\" needs a perfect square"),
    ("particles.phi_a", 0.0, r"particles\.phi_a: must be in \(0, 0\.9069\]"),
    ("particles.phi_a", 0.95, r"particles\.phi_a: must be in \(0, 0\.9069\]"),
    ("particles.phi_a", -0.1, r"particles\.phi_a: must be in"),
    ("particles.phi_a", "0.7", r"particles\.phi_a: expected a number"),
    ("particles.init", "hexagonal", r"particles\.init: unknown value 'hexagonal'"),
    ("flow.shear_rate", -1.0, r"flow\.shear_rate: must be > 0"),
    ("flow.shear_rate", 0.0, r"flow\.shear_rate: must be > 0"),
    ("flow.shear_rate", float("nan"), r"flow\.shear_rate: expected a finite number"),
    ("integrator.dt", 0.0, r"integrator\.dt: must be > 0"),
    ("integrator.dt", -1e-3, r"integrator\.dt: must be > 0"),
    ("integrator.dt", 0.5, r"integrator\.dt: dt = 0\.5 exceeds sample_every"),
    ("integrator.name", "ab5", r"integrator\.name: unknown value 'ab5'; did you mean 'ab4'"),
    ("integrator.name", "rk45", r"integrator\.name: unknown value"),
    ("effects.lubrication.form", "exakt",
     r"effects\.lubrication\.form: unknown value 'exakt'; did you mean 'exact'"),
    ("effects.lubrication.cutoff", 1.5,
     r"effects\.lubrication\.cutoff: must exceed the contact distance"),
    ("effects.lubrication.cutoff", 6.0,
     r"effects\.lubrication\.cutoff: 6\.0 exceeds half the cell"),
    ("effects.far_field.kind", "pme", r"effects\.far_field\.kind: unknown value 'pme'"),
    ("effects.far_field.t_inv", 0.0, r"effects\.far_field\.t_inv: must be > 0"),
    ("effects.far_field.xi_cell_factor", 0.1,
     r"effects\.far_field\.xi_cell_factor: 0\.1 is below 0\.25: the real-space cutoff"),
    ("effects.far_field.xi_cell_factor", 7.0,  # h = 10.3 a at N = 25, phi_a = 0.74
     r"effects\.far_field\.xi_cell_factor: 7\.0 gives lambda = 0\.6795/a in this cell "
     r"\(h = 10\.3 a\), above XI_MAX = 0\.6/a.*; use xi_cell_factor <= 6\.181 here"),
    ("effects.far_field.xi_cell_factor", "3", r"effects\.far_field\.xi_cell_factor: expected a number"),
    ("effects.far_field.xi_cell_factor", float("inf"),
     r"effects\.far_field\.xi_cell_factor: expected a finite number"),
    ("effects.far_field.xi", 3.0,
     r"effects\.far_field\.xi: unknown key; allowed here: .*xi_cell_factor"),
    ("effects.lubrication.min_gap", 0.0,
     r"effects\.lubrication\.min_gap: 0\.0 is outside \[1e-12, cutoff - 2 = 2\)"),
    ("effects.lubrication.min_gap", 1e-13,
     r"effects\.lubrication\.min_gap: 1e-13 is outside \[1e-12, cutoff - 2 = 2\)"),
    ("effects.lubrication.min_gap", 2.0,
     r"effects\.lubrication\.min_gap: 2\.0 is outside \[1e-12, cutoff - 2 = 2\)"),
    ("effects.lubrication.min_gap", True, r"effects\.lubrication\.min_gap: expected a number"),
    ("effects.lubrication.min_gap", float("nan"),
     r"effects\.lubrication\.min_gap: expected a finite number"),
    ("effects.electrostatic.tau", 0.0, r"effects\.electrostatic\.tau: must be > 0"),
    ("effects.electrostatic.tau", -47.6, r"effects\.electrostatic\.tau: must be > 0"),
    ("effects.overlap_repulsion.tau1", -1.0, r"effects\.overlap_repulsion\.tau1: must be > 0"),
    ("effects.overlap_repulsion.gdot1_star", 0.0,
     r"effects\.overlap_repulsion\.gdot1_star: must be > 0"),
    ("effects.stresslets", "yes", r"effects\.stresslets: expected true or false"),
    ("effects.stresslets", True,
     r"effects\.stresslets: stresslets are on but no \"viscosity\" observer"),
    ("observers", ["positions", "stress"], r"observers\[1\]: unknown value 'stress'"),
    ("observers", "positions", r"observers: expected a list"),
    ("observers", ["viscosity"], None),  # valid: stresslets follow the observer by default
    ("duration", 0.0, r"duration: must be > 0"),
    ("sample_every", 2.0, r"sample_every: 2\.0 exceeds duration"),
    ("equilibration", -1.0, r"equilibration: must be >= 0"),
    ("name", "", r"name: is empty"),
]


@pytest.mark.parametrize("key,value,message", BAD, ids=[f"{k}={v!r}" for k, v, _ in BAD])
def test_bad_field_is_named_with_a_fix(key, value, message):
    d = nested(minimal(), key, value)
    if message is None:
        assert Scene.from_dict(d).stresslets
        return
    with pytest.raises(SceneError, match="^" + message) as info:
        Scene.from_dict(d)
    assert isinstance(info.value, ValueError)
    assert "; " in str(info.value)  # problem; fix


def test_missing_pieces_are_named():
    d = minimal()
    del d["flow"]
    with pytest.raises(SceneError, match=r"^flow: table is missing"):
        Scene.from_dict(d)
    with pytest.raises(SceneError, match=r"^flow: neither shear_rate nor gdot_star"):
        Scene.from_dict(minimal(flow={}))
    with pytest.raises(SceneError, match=r"^particles\.seed: init = \"random\" needs a seed"):
        Scene.from_dict(minimal(particles={"n": 25, "init": "random"}))
    with pytest.raises(SceneError, match=r"^particles\.path: init = 'file' needs a path"):
        Scene.from_dict(minimal(particles={"n": 25, "init": "file"}))
    with pytest.raises(SceneError, match=r"^effects: neither far_field nor lubrication"):
        Scene.from_dict(minimal(effects={}))
    with pytest.raises(SceneError, match=r"^effects\.stresslets: the \"viscosity\" observer needs"):
        Scene.from_dict(minimal(observers=["viscosity"], effects={"lubrication": {},
                                                                  "stresslets": False}))


def test_electrostatic_gdot_star_must_match_the_flow():
    d = nested(minimal(), "effects.electrostatic", {"tau": 47.656, "gdot_star": 1.0})
    with pytest.raises(SceneError, match=r"^effects\.electrostatic\.gdot_star: 1\.0 differs"):
        Scene.from_dict(d)


def test_adaptive_step_bounds():
    d = nested(minimal(), "integrator", {"name": "adaptive", "dt": 1e-3, "dt_min": 1e-2,
                                         "dt_max": 1e-1})
    with pytest.raises(SceneError, match=r"^integrator\.dt: initial dt"):
        Scene.from_dict(d)


def test_file_errors(tmp_path):
    with pytest.raises(SceneError, match="no such scene file"):
        load_scene(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(SceneError, match="not valid TOML"):
        load_scene(bad)


# --- initial overlaps ------------------------------------------------------------------


def test_check_no_overlap_direct_and_across_the_periodic_boundary():
    s = Scene.from_dict(minimal())
    h = s.cell_size
    # three particles: gaps 0.5 (direct), and 1.0 - 2 < 0 across x = 0 / x = h
    ok = np.array([[3.0, 3.0], [5.5, 3.0]])
    assert check_no_overlap(ok, s.box) == pytest.approx(0.5, abs=1e-14)
    wrap = np.array([[0.5, 5.0], [h - 0.5, 5.0]])
    with pytest.raises(SceneError,
                       match=r"^particles\.init: particles 0 and 1 overlap \(gap -1 a\)"):
        check_no_overlap(wrap, s.box)
    # across y = h with a Lees-Edwards offset: at strain 0.5 the image above is shifted by h/2
    top = np.array([[1.0, h - 0.5], [1.0 + 0.5 * h, 0.5]])
    assert check_no_overlap(top, s.box, 0.0) > 0
    with pytest.raises(SceneError, match="overlap"):
        check_no_overlap(top, s.box, 0.5)


def test_rosenbrock_is_a_scene_integrator():
    from sdrepro.scene import load_scene
    s = load_scene(Path(__file__).resolve().parents[1] / "scenes" / "ordered-n25.toml",
                   {"integrator.name": "rosenbrock"})
    assert s.integrator.name == "rosenbrock"
    with pytest.raises(SceneError, match="integrator.dt"):
        load_scene(Path(__file__).resolve().parents[1] / "scenes" / "ordered-n25.toml",
                   {"integrator.name": "rosenbrock", "integrator.dt": 1.0})


def test_every_problem_is_reported_at_once():
    """Unknown keys, bad values in several tables and cross-checks: one SceneErrors lists all."""
    import pickle

    from sdrepro.scene import SceneErrors

    d = minimal()
    d["particles"] = dict(d["particles"], n=0, phi_a=2.0, colour="red")
    d["integrator"] = {"name": "leapfrog", "dt": -1.0, "gap_fraction": 2.0}
    d["effects"] = dict(d.get("effects", {}), electrostatic={"tau": -1.0, "kind": "coulomb"})
    with pytest.raises(SceneErrors) as info:
        Scene.from_dict(d)
    paths = [e.path for e in info.value.errors]
    assert paths == ["particles.colour", "particles.n", "particles.phi_a",
                     "effects.electrostatic.kind", "effects.electrostatic.tau",
                     "integrator.name", "integrator.dt", "integrator.gap_fraction"], paths
    assert str(info.value).startswith("8 problems:\n  particles.colour: unknown key")
    again = pickle.loads(pickle.dumps(info.value))
    assert [e.path for e in again.errors] == paths
    # cross-checks of a well-formed scene, also all at once
    d = minimal(sample_every=5.0, duration=1.0, observers=["viscosity"])
    d["effects"] = {"stresslets": False, "lubrication": {"form": "exact"}}
    with pytest.raises(SceneErrors) as info:
        Scene.from_dict(d)
    assert [e.path for e in info.value.errors] == ["sample_every", "effects.stresslets"]


# --- the stepping solver (integrator.solver) ------------------------------------


def test_solver_defaults_to_direct_and_is_left_out_of_the_dict():
    s = Scene.from_dict(minimal(effects={"far_field": {"kind": "ewald"},
                                         "lubrication": {"form": "exact"}}))
    assert s.integrator.solver == "direct"
    assert "solver" not in s.to_dict()["integrator"]  # stored runs' hashes are unchanged
    p = Scene.from_dict(nested(s.to_dict(), "integrator.solver", "pcg"))
    assert p.integrator.solver == "pcg" and p.to_dict()["integrator"]["solver"] == "pcg"
    assert Scene.from_dict(p.to_dict()) == p


def test_solver_rejects_unknown_names_and_scenes_it_does_not_serve():
    with pytest.raises(SceneError, match=r"integrator\.solver"):
        Scene.from_dict(nested(minimal(), "integrator.solver", "gmres"))
    # no far field: there is no solve for pcg to replace
    with pytest.raises(SceneError, match=r"integrator\.solver.*Ewald far field"):
        Scene.from_dict(nested(minimal(), "integrator.solver", "pcg"))
    singular = minimal(effects={"far_field": {"kind": "ewald"}, "lubrication": {"form": "singular"}})
    with pytest.raises(SceneError, match=r"integrator\.solver"):
        Scene.from_dict(nested(singular, "integrator.solver", "pcg"))
