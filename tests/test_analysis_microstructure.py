"""Tests of sdrepro.analysis.microstructure on synthetic configurations.

References: a perfect square lattice sheared in layers (every pair's dy is a
multiple of the spacing: between-layer fraction exactly 0, psi = 1); uniform
random positions (g(y) = 1; between-layer fraction 1 - 5 * 1.0 / hy, five
unit-wide windows inside [-hy/2, hy/2) for hy = 5 R0); clusters placed along a
chosen axis (orientation peak there). R0 = (pi / 0.74)^(1/2) (paper section 3.3).
"""
import math

import numpy as np
import pytest

from sdrepro.analysis.microstructure import (between_layer_fraction, g_of_y, l1_distance,
                                             layer_order_parameter, near_contact_angles,
                                             order_intermittency, orientation_histogram, pair_dy)
from sdrepro.analysis.trajectory import Trajectory

R0 = math.sqrt(math.pi / 0.74)
NSIDE = 5
H = NSIDE * R0


def le_wrap(true_pos, strain, hx, hy):
    out = np.array(true_pos, dtype=float)
    n_up = np.floor(out[..., 1] / hy)
    out[..., 1] -= n_up * hy
    out[..., 0] -= n_up * (np.asarray(strain)[:, None] * hy)
    out[..., 0] -= hx * np.floor(out[..., 0] / hx)
    return out


def lattice_positions(t):
    """(T, 25, 2) square lattice, layer k at y = (k + 1/2) R0 moving with u = y."""
    ix, iy = np.meshgrid(np.arange(NSIDE), np.arange(NSIDE), indexing="ij")
    x0 = (ix.ravel() + 0.5) * R0
    y0 = (iy.ravel() + 0.5) * R0
    x = x0[None, :] + y0[None, :] * t[:, None]
    y = np.broadcast_to(y0, x.shape)
    return le_wrap(np.stack([x, y], axis=-1), t, H, H)


def random_positions(n_samples, rng, n=25):
    return rng.uniform(0, H, (n_samples, n, 2))


def test_sheared_lattice_has_no_pairs_between_layers():
    t = np.linspace(0, 10, 101)
    tr = Trajectory.from_arrays(t, lattice_positions(t), (H, H))
    assert between_layer_fraction(pair_dy(tr), R0) == 0.0
    gy = g_of_y(tr, bin_width=0.1)
    between = np.array([np.min(np.abs(c - R0 * np.arange(4))) > 0.15 for c in gy.centers])
    assert np.all(gy.g[between] == 0.0)
    # peaks at y ~ R0 and 2 R0 (the paper's "y ~ 2 and y ~ 4")
    for k in (1, 2):
        assert gy.g[np.argmin(np.abs(gy.centers - k * R0))] > 5.0
    np.testing.assert_allclose(layer_order_parameter(tr, NSIDE), 1.0, atol=1e-12)


def test_uniform_random_positions_give_g_one():
    rng = np.random.default_rng(20)
    t = np.arange(400.0)
    tr = Trajectory.from_arrays(t, random_positions(t.size, rng), (H, H))
    gy = g_of_y(tr, bin_width=0.5)
    assert np.all(np.abs(gy.g - 1.0) < 0.06)
    gy_signed = g_of_y(tr, bin_width=0.5, folded=False)
    assert np.all(np.abs(gy_signed.g - 1.0) < 0.1)
    frac = between_layer_fraction(pair_dy(tr), R0)
    assert abs(frac - (1.0 - 5 * 1.0 / H)) < 0.01
    assert np.mean(layer_order_parameter(tr, NSIDE)) < 0.3


def test_l1_distance_orders_similar_and_different_structures():
    rng = np.random.default_rng(21)
    t = np.arange(200.0)
    lat = Trajectory.from_arrays(t, lattice_positions(t), (H, H))
    ra = Trajectory.from_arrays(t, random_positions(t.size, rng), (H, H))
    rb = Trajectory.from_arrays(t, random_positions(t.size, rng), (H, H))
    g_l, g_a, g_b = (g_of_y(x, bin_width=0.1) for x in (lat, ra, rb))
    assert l1_distance(g_a, g_a) == 0.0
    assert l1_distance(g_a, g_b) < 0.5 * l1_distance(g_a, g_l)
    with pytest.raises(ValueError, match="share bins"):
        l1_distance(g_a, g_of_y(rb, bin_width=0.2))


def test_order_intermittency_intervals():
    rng = np.random.default_rng(22)
    t = np.arange(0.0, 300.0, 1.0)
    pos = lattice_positions(t)
    disordered = [(100.0, 130.0), (200.0, 260.0)]
    for a, b in disordered:
        sel = (t >= a) & (t < b)
        pos[sel] = random_positions(np.count_nonzero(sel), rng)
    tr = Trajectory.from_arrays(t, pos, (H, H))
    inter = order_intermittency(tr, NSIDE)
    assert inter.alternates
    assert len(inter.ordered) == 3 and len(inter.disordered) == 2
    np.testing.assert_allclose(inter.intervals, [31.0, 61.0])   # from end of order to next order


def compressive_clusters(axis_deg, rng, n_pairs=4):
    """Pairs at gap 0.005 along axis_deg +- 8 deg, on a 2 x 2 grid far from each other."""
    pos = []
    for k in range(n_pairs):
        c = np.array([(k % 2 + 0.5) * H / 2, (k // 2 + 0.5) * H / 2])
        th = np.radians(axis_deg + rng.uniform(-8, 8))
        half = 1.0025 * np.array([math.cos(th), math.sin(th)])
        pos += [c - half, c + half]
    return np.array(pos)


@pytest.mark.parametrize("axis, expect", [(135.0, True), (45.0, False)], ids=["compressive", "extensional"])
def test_orientation_peak_at_compressive_axis(axis, expect):
    rng = np.random.default_rng(23)
    t = np.arange(10.0)
    pos = np.stack([compressive_clusters(axis, rng) for _ in t])
    tr = Trajectory.from_arrays(t, pos, (H, H))
    ori = orientation_histogram(near_contact_angles(tr))
    assert ori.n_pairs == 4 * t.size
    assert ori.peaks_near(135.0) is expect
    assert abs(((ori.axial_mean_deg - axis + 90) % 180) - 90) < 5.0


def test_near_contact_pair_across_sheared_boundary():
    # particle 1 sits just below particle 0's image above the top boundary:
    # the image of 1 at (x - delta, y - hy) touches 0 along 135 degrees.
    delta = 3.0
    x0 = np.array([5.0, 0.2])
    d = 2.004 * np.array([math.cos(math.radians(135)), math.sin(math.radians(135))])
    x1 = x0 + d + np.array([delta, H])
    pos = np.array([x0, x1])[None]
    tr = Trajectory.from_arrays([0.0], pos, (H, H), offsets=[delta])
    ang = near_contact_angles(tr)
    np.testing.assert_allclose(ang, [135.0], atol=1e-9)


def test_bad_arguments():
    with pytest.raises(ValueError, match="layer_spacing"):
        between_layer_fraction([0.1], 0.8)
    tr = Trajectory.from_arrays([0.0], np.zeros((1, 2, 2)) + 1.0, (H, H))
    with pytest.raises(ValueError, match="y_max"):
        g_of_y(tr, y_max=H)
    with pytest.raises(ValueError, match="n_layers"):
        layer_order_parameter(tr, 0)


def test_chunked_histogram_and_fraction_match_unchunked(monkeypatch):
    import sdrepro.analysis.microstructure as micro

    rng = np.random.default_rng(24)
    t = np.arange(30.0)
    tr = Trajectory.from_arrays(t, rng.uniform(0, H, (t.size, 25, 2)), (H, H))
    dy = pair_dy(tr)
    assert dy.size == t.size * 25 * 24 // 2
    whole = (g_of_y(tr, bin_width=0.3).g, g_of_y(tr, bin_width=0.3, folded=False).g,
             micro.layer_fraction(tr, R0))
    monkeypatch.setattr(micro, "_CHUNK_VALUES", 1000)       # 3 samples (900 pairs) per chunk
    np.testing.assert_allclose(g_of_y(tr, bin_width=0.3).g, whole[0], rtol=1e-12)
    np.testing.assert_allclose(g_of_y(tr, bin_width=0.3, folded=False).g, whole[1], rtol=1e-12)
    assert micro.layer_fraction(tr, R0) == whole[2] == between_layer_fraction(dy, R0)


@pytest.mark.parametrize("sigma", [0.1, 0.3])
def test_jittered_lattice_matches_gaussian_layer_statistics(sigma):
    # a sheared lattice with independent Gaussian jitter N(0, sigma^2) in y per particle and
    # sample: exact references (not the perfect lattice's 0 and 1, which hold by symmetry):
    # psi -> |E exp(i k y)| = exp(-k^2 sigma^2 / 2), k = 2 pi / R0 (Gaussian characteristic
    # function); a pair's dy - k R0 is N(0, 2 sigma^2), so the between-layer fraction is
    # P(|N(0, 2 sigma^2)| > 1/2) = erfc(1 / (4 sigma)) (the next window is > 5 sd away)
    rng = np.random.default_rng(25)
    t = np.arange(0.0, 200.0, 1.0)
    pos = lattice_positions(t).copy()
    pos[..., 1] = (pos[..., 1] + sigma * rng.standard_normal(pos.shape[:2])) % H
    tr = Trajectory.from_arrays(t, pos, (H, H))
    k = 2 * math.pi / R0
    assert float(np.mean(layer_order_parameter(tr, NSIDE))) == pytest.approx(
        math.exp(-0.5 * (k * sigma) ** 2), abs=0.03)
    frac = between_layer_fraction(pair_dy(tr), R0)
    assert frac == pytest.approx(math.erfc(1.0 / (4.0 * sigma)), abs=0.01)
    # a wrong layer spacing does not see these layers
    assert between_layer_fraction(pair_dy(tr), 1.2 * R0) > frac + 0.2
