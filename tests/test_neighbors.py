"""Tests for sdrepro.neighbors.pairs_within against a brute-force image search."""

import numpy as np
import pytest

from sdrepro.box import LeesEdwardsBox
from sdrepro.neighbors import pairs_within


def brute_pairs(pos, hx, hy, delta, cutoff):
    """All pairs i<j with an image closer than cutoff, by explicit image search."""
    n1, n2 = np.meshgrid(np.arange(-7, 8), np.arange(-7, 8))
    shifts = np.stack([n1.ravel() * hx + n2.ravel() * delta, n2.ravel() * hy], axis=1)
    out = {}
    for i in range(len(pos)):
        for j in range(i + 1, len(pos)):
            imgs = pos[j] - pos[i] + shifts
            r = np.hypot(imgs[:, 0], imgs[:, 1])
            k = np.argmin(r)
            if r[k] < cutoff:
                out[(i, j)] = imgs[k]
    return out


CASES = [
    # (hx, hy, N, cutoff): >= 3 cell rows and columns (cell path when forced), and the
    # all-pairs fallback (9 x 8.5)
    (20.0, 18.0, 120, 4.0),
    (9.0, 8.5, 30, 4.0),
    (30.0, 12.0, 150, 3.0),
]


@pytest.mark.parametrize("hx, hy, n, cutoff", CASES, ids=lambda v: str(v))
@pytest.mark.parametrize("strain", [0.0, 0.17, 0.5, -2.3])
@pytest.mark.parametrize("cell_min_n", [0, None], ids=["cells", "default"])
def test_matches_brute_force(hx, hy, n, cutoff, strain, cell_min_n, monkeypatch):
    import sdrepro.neighbors as nbm

    if cell_min_n is not None:  # force the cell list at these sizes
        monkeypatch.setattr(nbm, "CELL_MIN_N", cell_min_n)
    rng = np.random.default_rng(int(100 * hx + n))
    pos = rng.uniform(-hx, 2 * hx, (n, 2)) * np.array([1.0, hy / hx])
    box = LeesEdwardsBox(hx, hy)
    i, j, dr = pairs_within(pos, box, strain, cutoff)
    ref = brute_pairs(pos, hx, hy, box.offset(strain), cutoff)
    assert len(ref) > 0
    assert sorted(zip(i.tolist(), j.tolist())) == sorted(ref)
    assert list(zip(i.tolist(), j.tolist())) == sorted(zip(i.tolist(), j.tolist()))
    for k in range(len(i)):
        np.testing.assert_allclose(dr[k], ref[(int(i[k]), int(j[k]))], atol=1e-9)
    assert np.all(i < j)
    assert np.all(np.hypot(dr[:, 0], dr[:, 1]) < cutoff)


def test_pair_across_sheared_boundary():
    box = LeesEdwardsBox(12.0, 12.0)
    strain = 0.4  # delta = 4.8
    pos = np.array([[3.0, 11.5], [3.0 + 1.0 - 4.8, 0.5 + 12.0 - 12.0]])
    # image of particle 1 above the top edge sits at (3 + 1, 12.5): separation (1, 1)
    i, j, dr = pairs_within(pos, box, strain, 3.0)
    assert i.tolist() == [0] and j.tolist() == [1]
    np.testing.assert_allclose(dr[0], [1.0, 1.0], atol=1e-12)


def test_empty_and_single():
    box = LeesEdwardsBox(10.0, 10.0)
    i, j, dr = pairs_within(np.array([[1.0, 1.0]]), box, 0.0, 4.0)
    assert i.size == 0 and dr.shape == (0, 2)
    i, j, dr = pairs_within(np.array([[1.0, 1.0], [6.0, 6.0]]), box, 0.0, 4.0)
    assert i.size == 0


def test_rejects_cutoff_larger_than_half_cell():
    box = LeesEdwardsBox(10.0, 7.0)
    with pytest.raises(ValueError, match="min\\(hx, hy\\)/2"):
        pairs_within(np.zeros((2, 2)), box, 0.0, 3.6)


@pytest.mark.parametrize(
    "pos, cutoff, match",
    [
        (np.zeros((3, 3)), 2.0, "shape \\(N, 2\\)"),
        (np.array([[np.nan, 0.0]]), 2.0, "NaN"),
        (np.zeros((2, 2)), -1.0, "positive"),
    ],
)
def test_bad_input(pos, cutoff, match):
    with pytest.raises(ValueError, match=match):
        pairs_within(pos, LeesEdwardsBox(10.0, 10.0), 0.0, cutoff)


def test_rejects_non_box():
    with pytest.raises(ValueError, match="LeesEdwardsBox"):
        pairs_within(np.zeros((2, 2)), (10.0, 10.0), 0.0, 2.0)
