"""Tests of sdrepro.analysis.trajectory: input validation, minimum image, unwrapping.

Independent references: a brute-force search over the sheared image lattice
(minimum image) and a Lees–Edwards wrap written here from its definition
(docs/theory.md section 6: crossing y = hy moves x by -delta).
"""
import itertools
import math

import numpy as np
import pytest

from sdrepro.analysis.trajectory import (Trajectory, lees_edwards_offset, minimum_image,
                                         pair_separations, unwrap_positions)

HX, HY = 10.3, 10.3


def le_wrap(true_pos, strain, hx, hy):
    """Wrap continuous positions (T, N, 2) into the primary cell, by definition."""
    out = np.array(true_pos, dtype=float)
    n_up = np.floor(out[..., 1] / hy)
    out[..., 1] -= n_up * hy
    out[..., 0] -= n_up * (np.asarray(strain)[:, None] * hy)   # unwrapped delta
    out[..., 0] -= hx * np.floor(out[..., 0] / hx)
    return out


def test_offset_is_strain_times_hy_wrapped():
    t = np.array([0.0, 0.3, 0.5, 1.0, 2.7])
    d = lees_edwards_offset(t, HX, HY)
    assert np.all(d >= -HX / 2) and np.all(d < HX / 2)
    # equal to strain*hy up to whole multiples of hx
    k = (t * HY - d) / HX
    np.testing.assert_allclose(k, np.round(k), atol=1e-12)


def test_minimum_image_matches_brute_force_lattice_search():
    rng = np.random.default_rng(1)
    checked = 0
    for _ in range(400):
        delta = rng.uniform(-HX / 2, HX / 2)
        dr = rng.uniform(-2 * HX, 2 * HX, size=2)
        images = [dr + n1 * np.array([HX, 0.0]) + n2 * np.array([delta, HY])
                  for n1, n2 in itertools.product(range(-4, 5), repeat=2)]
        best = min(images, key=lambda v: np.hypot(*v))
        if np.hypot(*best) < min(HX, HY) / 2:
            got = minimum_image(dr, HX, HY, delta)
            np.testing.assert_allclose(got, best, atol=1e-9)
            checked += 1
    assert checked > 50


def test_unwrap_recovers_continuous_paths_across_lees_edwards_boundary():
    rng = np.random.default_rng(2)
    n, steps = 6, 400
    t = np.linspace(0.0, 20.0, steps)
    y0 = rng.uniform(0, HY, n)
    x0 = rng.uniform(0, HX, n)
    # y drifts so that particles cross the top and bottom boundaries
    vy = rng.choice([-1.0, 1.0], n) * rng.uniform(0.5, 1.0, n)
    y = y0 + vy * t[:, None] + 0.2 * np.sin(t[:, None] + np.arange(n))
    # affine motion u = y (integrated exactly for the drift part) plus a wiggle
    x = x0 + y0 * t[:, None] + 0.5 * vy * t[:, None] ** 2 + 0.1 * np.cos(2 * t[:, None])
    true = np.stack([x, y], axis=-1)
    wrapped = le_wrap(true, t, HX, HY)
    traj = Trajectory.from_arrays(t, wrapped, (HX, HY))
    assert np.any(np.abs(np.diff(wrapped[..., 1], axis=0)) > HY / 2), "test must include crossings"
    un = traj.unwrapped()
    np.testing.assert_allclose(un - un[:1], true - true[:1], atol=1e-9)


def test_unwrap_accepts_unwrapped_offsets_too():
    t = np.linspace(0, 3, 61)
    true = np.stack([2.0 + 9.0 * t, 9.0 + 0.5 * t], axis=-1)[:, None, :]
    wrapped = le_wrap(true, t, HX, HY)
    a = unwrap_positions(wrapped, t * HY, HX, HY)
    b = unwrap_positions(wrapped, lees_edwards_offset(t, HX, HY), HX, HY)
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_pair_separations_all_pairs_once():
    pos = np.array([[0.5, 0.5], [9.9, 0.5], [0.5, 9.9]])
    i, j, dr = pair_separations(pos, 0.0, HX, HY)
    assert list(zip(i, j)) == [(0, 1), (0, 2), (1, 2)]
    np.testing.assert_allclose(dr[0], [-0.9, 0.0], atol=1e-12)
    np.testing.assert_allclose(dr[1], [0.0, -0.9], atol=1e-12)


@pytest.mark.parametrize("field, kwargs, match", [
    ("t", dict(t=[0.0, 0.0, 1.0]), "t:"),
    ("positions", dict(positions=np.zeros((3, 4, 3))), "positions:"),
    ("positions", dict(positions=np.full((3, 4, 2), np.nan)), "positions:"),
    ("box", dict(box=(10.0, -1.0)), "box:"),
    ("offsets", dict(offsets=np.zeros(2)), "offsets:"),
    ("eta", dict(eta=np.zeros(4)), "eta:"),
    ("velocities", dict(velocities=np.zeros((3, 5, 2))), "velocities:"),
], ids=lambda v: v if isinstance(v, str) else "")
def test_from_arrays_rejects_bad_input_naming_the_field(field, kwargs, match):
    args = dict(t=[0.0, 0.5, 1.0], positions=np.zeros((3, 4, 2)), box=(HX, HY))
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        Trajectory.from_arrays(**args)


def test_npz_round_trip_and_missing_field(tmp_path):
    t = np.linspace(0, 1, 5)
    pos = np.random.default_rng(3).uniform(0, HX, (5, 4, 2))
    eta = 4.0 + t
    path = tmp_path / "traj.npz"
    np.savez(path, t=t, positions=pos, box=np.array([HX, HY]), eta=eta)
    tr = Trajectory.from_npz(path)
    assert tr.n_samples == 5 and tr.n_particles == 4
    np.testing.assert_array_equal(tr.eta, eta)
    np.testing.assert_allclose(tr.offsets, lees_edwards_offset(t, HX, HY))
    bad = tmp_path / "bad.npz"
    np.savez(bad, t=t, positions=pos)
    with pytest.raises(ValueError, match="box"):
        Trajectory.from_npz(bad)


def test_index_range_rejects_empty_window():
    tr = Trajectory.from_arrays([0.0, 1.0], np.zeros((2, 2, 2)), (HX, HY))
    assert list(tr.index_range(0.5, None)) == [1]
    with pytest.raises(ValueError, match="t_start"):
        tr.index_range(5.0, 6.0)
    assert math.isclose(tr.hx, HX)
