"""``sdrepro.observers``: what a run records at its sampling strains.

Expectations are computed here by hand (gaps of pairs placed at known distances,
step means from the given step counts, eq. (7) as the sum of its parts) or by brute
force (the shortest of all periodic images, written here, not taken from
:mod:`sdrepro.box`).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import FakeKin, FakeState, make_scene
from sdrepro.observers import (
    NEAR_CONTACT_GAP,
    OBSERVERS,
    GapsObserver,
    PositionsObserver,
    StepsObserver,
    VelocitiesObserver,
    ViscosityObserver,
    build_observers,
    surface_gaps,
)


def small_scene():
    """Nine spheres at phi_a = 0.3: a cell of side sqrt(9 pi / 0.3) = 9.71 a."""
    return make_scene(n=9, phi=0.3)


def test_gaps_observer_counts_by_hand():
    scene = small_scene()
    h = scene.cell_size
    # pairs: (0,1) gap 0.005 (near contact); (2,3) overlap -0.01 across x = 0/h; others far
    x = np.array([[3.0, 3.0], [5.005, 3.0], [0.995, 6.5], [h - 0.995, 6.5]])
    obs = GapsObserver()
    obs.sample(scene, FakeState(x), None)
    s = obs.series()
    assert s["min_gap"][0] == pytest.approx(-0.01, abs=1e-12)
    assert s["n_near_contact"][0] == 2 and s["n_overlap"][0] == 1
    assert NEAR_CONTACT_GAP == 0.01


def brute_force_gaps(x, hx, hy, strain):
    """Shortest surface gap of every pair i < j over the images k (hx, 0) + m (strain hy, hy), |m| <= 2.

    |k| runs far enough to undo the shift m strain hy of the sheared layers.
    """
    kmax = 2 + int(math.ceil(2 * abs(strain) * hy / hx))
    out = []
    for i in range(len(x)):
        for j in range(i + 1, len(x)):
            best = math.inf
            for m in range(-2, 3):
                for k in range(-kmax, kmax + 1):
                    dx = x[j, 0] - x[i, 0] + k * hx + m * strain * hy
                    dy = x[j, 1] - x[i, 1] + m * hy
                    best = min(best, math.hypot(dx, dy))
            out.append(best - 2.0)
    return np.array(out)


@pytest.mark.parametrize("strain", [0.0, 0.37, 0.5, 1.0, 2.81])
def test_surface_gaps_are_the_shortest_images_in_the_sheared_cell(strain):
    scene = make_scene(n=16, phi=0.1, init="random", seed=4)
    h = scene.cell_size
    rng = np.random.default_rng(7)
    x = rng.uniform(0.0, h, (16, 2))
    got = surface_gaps(x, scene.box, strain)
    want = brute_force_gaps(x, h, h, strain)
    # only pairs closer than h/2 have a unique shortest image (sdrepro.box docstring)
    near = want + 2.0 < h / 2
    assert near.sum() > 5
    np.testing.assert_allclose(got[near], want[near], rtol=0, atol=1e-12)
    assert np.all(got >= want - 1e-12)  # never shorter than the true shortest image
    assert surface_gaps(x[:1], scene.box, strain).size == 0


def test_steps_and_viscosity_observers():
    scene = small_scene()
    x = np.zeros((1, 2))
    steps = StepsObserver()
    steps.sample(scene, FakeState(x, 0.0, 0, None), None)
    steps.sample(scene, FakeState(x, 0.1, 40, 0.0025), None)
    s = steps.series()
    assert math.isnan(s["dt_mean"][0]) and s["dt_mean"][1] == pytest.approx(0.1 / 40)
    assert math.isnan(s["dt_last"][0]) and s["dt_last"][1] == 0.0025
    vis = ViscosityObserver()
    vis.sample(scene, None, FakeKin(None, None, 2.5, 0.75))
    v = vis.series()
    assert (v["eta"][0], v["eta_hydro"][0], v["eta_interparticle"][0]) == (4.25, 2.5, 0.75)
    with pytest.raises(AttributeError, match="eta_hydro"):
        vis.sample(scene, None, object())


def test_viscosity_observer_reads_the_other_part_names_and_a_given_total():
    class Short:
        eta_h, eta_p = 1.5, 0.25

    class Nested:
        rheology = Short()
        eta = 9.0  # a total the engine computed wins over 1 + parts

    vis = ViscosityObserver()
    vis.sample(None, None, Short())
    vis.sample(None, None, Nested())
    v = vis.series()
    assert v["eta"].tolist() == [2.75, 9.0]
    assert v["eta_hydro"].tolist() == [1.5, 1.5] and v["eta_interparticle"].tolist() == [0.25, 0.25]


def test_only_declared_observers_are_built():
    names = [o.name for o in build_observers(["gaps"])]
    assert names == ["strain", "gaps"]
    assert [o.name for o in build_observers(["steps", "positions"])] == ["strain", "steps", "positions"]
    assert set(OBSERVERS) == {"positions", "velocities", "viscosity", "gaps", "steps"}
    with pytest.raises(ValueError, match="unknown observer 'nope'; choose from positions"):
        build_observers(["nope"])


def test_arrays_are_copied_stacked_and_latest_is_the_last_sample():
    scene = small_scene()
    obs = build_observers(["positions", "velocities"])
    x = np.arange(6.0).reshape(3, 2)
    u = np.ones((3, 2))
    w = np.full(3, -0.5)
    strain, pos, vel = obs
    assert strain.latest("strain") is None and len(strain) == 0
    for t in (0.0, 0.1, 0.2):
        st, kin = FakeState(x, t), FakeKin(u, w)
        for o in obs:
            o.sample(scene, st, kin)
        x += 1.0  # the caller's arrays change after the sample: the buffer must not
        u *= 2.0
    assert strain.latest("strain") == 0.2 and len(pos) == 3
    np.testing.assert_array_equal(pos.stacked()["positions"],
                                  np.arange(6.0).reshape(3, 2)[None] + np.arange(3.0)[:, None, None])
    np.testing.assert_array_equal(vel.stacked()["velocities"][:, 0, 0], [1.0, 2.0, 4.0])
    assert vel.stacked()["omega"].shape == (3, 3)
    assert PositionsObserver().stacked()["positions"].shape == (0,)
    assert isinstance(vel, VelocitiesObserver)


def test_state_dict_round_trip_is_bitwise_and_truncate_keeps_a_prefix():
    scene = small_scene()
    rng = np.random.default_rng(3)
    names = ["positions", "viscosity", "steps"]
    obs = build_observers(names)
    for k in range(4):
        st = FakeState(rng.uniform(0, 9, (9, 2)), 0.1 * k + 1e-17 * k, 10 * k, 0.1 / 3)
        kin = FakeKin(None, None, float(rng.normal()), float(rng.normal()))
        for o in obs:
            o.sample(scene, st, kin)
    fresh = build_observers(names)
    for a, b in zip(obs, fresh):
        b.load_state_dict(a.state_dict())
        for key, value in a.state_dict().items():
            assert np.asarray(value).tobytes() == np.asarray(b.state_dict()[key]).tobytes(), key
    # a restored step observer continues with the same mean step as the original
    st = FakeState(np.zeros((9, 2)), 0.5, 55, 0.01)
    obs[-1].sample(scene, st, None)
    fresh[-1].sample(scene, st, None)
    assert obs[-1].latest("dt_mean") == fresh[-1].latest("dt_mean") == pytest.approx((0.5 - 0.3 - 3e-17) / 25)
    for o in obs:
        o.truncate(2)
    assert [len(o) for o in obs] == [2, 2, 2, 2]
    np.testing.assert_array_equal(obs[0].series()["strain"], fresh[0].series()["strain"][:2])
