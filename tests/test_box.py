"""Tests for sdrepro.box (Lees–Edwards geometry, docs/theory.md §6).

Independent reference: brute-force search over the lattice images
``Δ + n1·(hx, 0) + n2·(δ, hy)``, |n1|, |n2| ≤ 7, written here.
"""

import math

import numpy as np
import pytest

from sdrepro.box import LeesEdwardsBox


def brute_images(dr, hx, hy, delta, nmax=7):
    n1, n2 = np.meshgrid(np.arange(-nmax, nmax + 1), np.arange(-nmax, nmax + 1))
    shifts = np.stack([n1.ravel() * hx + n2.ravel() * delta, n2.ravel() * hy], axis=1)
    return dr[None, :] + shifts


def is_lattice_vector(v, hx, hy, delta, tol=1e-9):
    n2 = v[1] / hy
    n1 = (v[0] - round(n2) * delta) / hx
    return abs(n2 - round(n2)) < tol and abs(n1 - round(n1)) < tol


BOXES = [(10.0, 10.0), (7.5, 12.0), (12.0, 6.5)]


@pytest.mark.parametrize("hx, hy", BOXES, ids=lambda v: str(v))
def test_offset_range_and_periodicity(hx, hy):
    box = LeesEdwardsBox(hx, hy)
    for strain in np.linspace(-3.0, 3.0, 61):
        d = box.offset(strain)
        assert -hx / 2 <= d < hx / 2
        assert is_lattice_vector(np.array([strain * hy - d, 0.0]), hx, hy, 0.0)


@pytest.mark.parametrize("hx, hy", BOXES, ids=lambda v: str(v))
def test_minimum_image_is_shortest_when_short(hx, hy):
    rng = np.random.default_rng(7)
    box = LeesEdwardsBox(hx, hy)
    limit = 0.5 * min(hx, hy)
    n_short = 0
    for _ in range(300):
        strain = rng.uniform(-2, 2)
        delta = box.offset(strain)
        dr = rng.uniform(-2.5, 2.5, 2) * np.array([hx, hy])
        got = box.minimum_image(dr, strain)
        assert is_lattice_vector(got - dr, hx, hy, delta)
        assert abs(got[0]) <= hx / 2 + 1e-12 and abs(got[1]) <= hy / 2 + 1e-12
        imgs = brute_images(dr, hx, hy, delta)
        best = imgs[np.argmin(np.hypot(imgs[:, 0], imgs[:, 1]))]
        if np.hypot(*best) < limit:
            n_short += 1
            np.testing.assert_allclose(got, best, atol=1e-10)
    assert n_short > 10  # the comparison above actually ran


def test_minimum_image_offset_and_offset_plus_hx_agree():
    box = LeesEdwardsBox(9.0, 11.0)
    rng = np.random.default_rng(3)
    dr = rng.uniform(-20, 20, (50, 2))
    strain = 0.37
    a = box.minimum_image(dr, strain)
    for shift in (+1, -1, +2):
        b = box.minimum_image(dr, strain + shift * box.hx / box.hy)
        np.testing.assert_allclose(a, b, atol=1e-9)


def test_minimum_image_vectorised_shapes():
    box = LeesEdwardsBox(10.0, 10.0)
    dr = np.arange(24, dtype=float).reshape(3, 4, 2)
    out = box.minimum_image(dr, 0.1)
    assert out.shape == dr.shape
    for idx in np.ndindex(3, 4):
        np.testing.assert_allclose(out[idx], box.minimum_image(dr[idx], 0.1))


def test_sheared_boundary_image():
    """Across the top boundary the image is displaced by +δ in x."""
    box = LeesEdwardsBox(10.0, 10.0)
    strain = 0.25  # delta = 2.5
    # particle j just above the top edge at x=1 is the image of one at x=1-delta, y small
    dr = np.array([1.0 - 2.5 - 0.0, 0.5 - 9.5])  # x_j - x_i with x_j=(1-δ, 0.5), x_i=(0, 9.5)
    got = box.minimum_image(dr, strain)
    np.testing.assert_allclose(got, [1.0, 1.0], atol=1e-12)


@pytest.mark.parametrize("strain", [0.0, 0.3, -1.7, 12.25])
def test_wrap_into_cell_keeps_relative_images(strain):
    box = LeesEdwardsBox(8.0, 9.0)
    rng = np.random.default_rng(11)
    pos = rng.uniform(-30, 30, (40, 2))
    w = box.wrap(pos, strain)
    assert np.all((w[:, 0] >= 0) & (w[:, 0] < box.hx))
    assert np.all((w[:, 1] >= 0) & (w[:, 1] < box.hy))
    delta = box.offset(strain)
    for k in range(len(pos)):
        assert is_lattice_vector(w[k] - pos[k], box.hx, box.hy, delta)
    d0 = box.minimum_image(pos[None, :, :] - pos[:, None, :], strain)
    d1 = box.minimum_image(w[None, :, :] - w[:, None, :], strain)
    np.testing.assert_allclose(d0, d1, atol=1e-9)
    np.testing.assert_allclose(box.wrap(w, strain), w, atol=0)  # idempotent


def test_wrap_edge_values_stay_in_cell():
    box = LeesEdwardsBox(5.0, 5.0)
    pos = np.array([[-1e-17, -1e-17], [5.0, 5.0], [0.0, 0.0]])
    w = box.wrap(pos, 0.2)
    assert np.all(w >= 0) and np.all(w[:, 0] < 5.0) and np.all(w[:, 1] < 5.0)


def test_wrap_does_not_modify_input():
    box = LeesEdwardsBox(5.0, 5.0)
    pos = np.array([[6.0, 7.0]])
    box.wrap(pos, 0.1)
    assert pos.tolist() == [[6.0, 7.0]]


@pytest.mark.parametrize("hx, hy", [(0.0, 1.0), (-1.0, 1.0), (1.0, math.inf), (1.0, math.nan), ("a", 1)])
def test_box_validation(hx, hy):
    with pytest.raises(ValueError, match="must be a positive finite number"):
        LeesEdwardsBox(hx, hy)


def test_bad_arrays():
    box = LeesEdwardsBox(5.0, 5.0)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 2\)"):
        box.minimum_image(np.zeros((3, 3)), 0.0)
    with pytest.raises(ValueError, match="NaN"):
        box.wrap(np.array([[np.nan, 0.0]]), 0.0)
    with pytest.raises(ValueError, match="strain"):
        box.offset(np.inf)


def test_frozen():
    box = LeesEdwardsBox(5.0, 6.0)
    with pytest.raises(AttributeError):
        box.hx = 3.0  # type: ignore[misc]
    assert box.area == 30.0
