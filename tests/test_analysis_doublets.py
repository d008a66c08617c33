"""Tests of sdrepro.analysis.doublets on synthetic sheared lattices.

A 5 x 5 square lattice (spacing R0, paper section 3.3) sheared in layers, in
which one in-layer pair of the top layer is replaced by a rigid pair whose
separation turns clockwise at a known rate (a doublet by the paper's
definition, section 3.2), or oscillates about the flow direction, or turns
counter-clockwise (not doublets). The top layer is chosen so that the rising
member crosses the Lees–Edwards boundary: detection must use minimum images.
"""
import math

import numpy as np
import pytest

from sdrepro.analysis.doublets import (SINGLE_PARTICLE_90_DEG_STRAIN, DoubletCriterion, delta_y_d,
                                       doublet_members, find_doublets, particles_not_in_doublets, rotation_strain, select_doublet,
                                       track_pair)
from sdrepro.analysis.trajectory import Trajectory
from conftest import le_wrap  # the independent Lees-Edwards wrap of the analysis tests

R0 = math.sqrt(math.pi / 0.74)
NSIDE = 5
H = NSIDE * R0
UP, DOWN = 2 * NSIDE + 4, 3 * NSIDE + 4     # particles (ix=2, iy=4) and (ix=3, iy=4)


def lattice_with_pair(t, theta):
    """Sheared lattice; the pair (UP, DOWN) has separation R0 (cos theta, sin theta) about its centre."""
    ix, iy = np.meshgrid(np.arange(NSIDE), np.arange(NSIDE), indexing="ij")
    x0, y0 = (ix.ravel() + 0.5) * R0, (iy.ravel() + 0.5) * R0
    x = x0[None, :] + y0[None, :] * t[:, None]
    y = np.broadcast_to(y0, x.shape).copy()
    cx = 0.5 * (x[:, UP] + x[:, DOWN])
    cy = y0[UP]
    half = 0.5 * R0 * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    x[:, UP], y[:, UP] = cx - half[:, 0], cy - half[:, 1]
    x[:, DOWN], y[:, DOWN] = cx + half[:, 0], cy + half[:, 1]
    return le_wrap(np.stack([x, y], axis=-1), t, H, H)


T = np.arange(0.0, 60.0, 0.1)
OMEGA_DEG = 90.0 / 40.0          # 90 degrees in 40 strain units


@pytest.fixture(scope="module")
def rotating():
    theta = -np.radians(OMEGA_DEG * T)
    return Trajectory.from_arrays(T, lattice_with_pair(T, theta), (H, H)), theta


def test_rotating_pair_is_the_only_doublet(rotating):
    tr, _ = rotating
    # the rising member crosses y = hy: the test exercises the Lees–Edwards images
    assert np.any(np.abs(np.diff(tr.positions[:, UP, 1])) > H / 2)
    found = find_doublets(tr)
    assert len(found) == 1
    d = found[0]
    assert d.members == (UP, DOWN)
    assert doublet_members(found) == {UP, DOWN}
    assert particles_not_in_doublets(tr.n_particles, found) == [k for k in range(25) if k not in (UP, DOWN)]
    assert d.rotation_rate == pytest.approx(-OMEGA_DEG, rel=1e-9)


def test_rotation_strain_and_delta_y(rotating):
    tr, theta = rotating
    d = select_doublet(find_doublets(tr))
    assert rotation_strain(d) == pytest.approx(40.0, abs=1e-6)
    assert math.isnan(rotation_strain(d, angle_deg=200.0))
    t, dy = delta_y_d(tr, d)
    np.testing.assert_allclose(dy, R0 * np.abs(np.sin(theta)), atol=1e-9)
    # the pair never separates, so a break distance changes nothing; a tiny one cuts at once
    assert delta_y_d(tr, d, break_distance=3.0)[1].size == T.size
    assert delta_y_d(tr, d, break_distance=1.0)[1].size == 1
    assert 40.0 > 10 * SINGLE_PARTICLE_90_DEG_STRAIN   # "far slower than single-particle rotation"


def test_rotation_strain_with_accelerating_rotation():
    # theta grows exponentially: 10 -> 100 degrees takes ln(10) / rate
    rate = 0.1
    t = np.arange(0.0, 40.0, 0.05)
    theta = -np.radians(2.0 * np.exp(rate * t))
    theta = np.maximum(theta, -np.radians(170.0))
    tr = Trajectory.from_arrays(t, lattice_with_pair(t, theta), (H, H))
    d = select_doublet(find_doublets(tr))
    assert d.members == (UP, DOWN)
    assert rotation_strain(d) == pytest.approx(math.log(10.0) / rate, abs=0.01)


@pytest.mark.parametrize("theta_fn", [
    lambda t: np.radians(20.0) * np.sin(2 * np.pi * t / 10.0),      # oscillates about the flow direction
    lambda t: np.radians(OMEGA_DEG * t),                             # counter-clockwise, upstream member low
    lambda t: np.zeros_like(t),                                      # stays aligned
], ids=["oscillating", "counterclockwise", "aligned"])
def test_non_doublet_pairs_rejected(theta_fn):
    tr = Trajectory.from_arrays(T, lattice_with_pair(T, theta_fn(T)), (H, H))
    found = find_doublets(tr)
    assert all(set(d.members) != {UP, DOWN} for d in found)


def test_oscillating_and_aligned_lattices_have_no_doublets():
    for theta in (np.radians(20.0) * np.sin(2 * np.pi * T / 10.0), np.zeros_like(T)):
        tr = Trajectory.from_arrays(T, lattice_with_pair(T, theta), (H, H))
        assert find_doublets(tr) == []


def test_counterclockwise_pair_makes_its_upstream_neighbour_a_doublet():
    # the upstream member of a counter-clockwise pair sinks below its left
    # neighbour, so (left neighbour, member) satisfies the paper's definition
    tr = Trajectory.from_arrays(T, lattice_with_pair(T, np.radians(OMEGA_DEG * T)), (H, H))
    members = {d.members for d in find_doublets(tr)}
    assert (UP - NSIDE, UP) in members


def test_window_and_tracking_identity(rotating):
    tr, _ = rotating
    # in a window starting at 20 strain the pair is already tilted 45 degrees:
    # candidates need |dy| < 1 at the window start, R0 sin 45 = 1.46 -> not a candidate
    assert find_doublets(tr, 20.0, 60.0) == []
    assert len(find_doublets(tr, 0.0, 10.0)) == 1
    # orientation: listing the pair the other way round gives the same track
    a = track_pair(tr, UP, DOWN)
    b = track_pair(tr, DOWN, UP)
    assert (a.i, a.j) == (b.i, b.j) == (UP, DOWN)
    np.testing.assert_allclose(a.separation, b.separation)


def test_bad_arguments(rotating):
    tr, _ = rotating
    with pytest.raises(ValueError, match="i, j"):
        track_pair(tr, 3, 3)
    with pytest.raises(ValueError, match="doublets"):
        select_doublet([])
    with pytest.raises(ValueError, match="DoubletCriterion"):
        DoubletCriterion(min_rotation_deg=0.0)
