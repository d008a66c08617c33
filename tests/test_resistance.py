"""Tests for sdrepro.hydro.resistance (dense SD resistance of the monolayer).

Independent pieces used here:

* the free-space two-sphere far-field mobility of docs/theory.md §4.2 (its pair
  scalars typed in below), lifted with the pair kernel that
  tests/test_pair_blocks.py checks against a full 3D tensor contraction;
* a brute-force image search and a plain Python sum over pairs;
* the isolated-sphere limit: U = U∞, Ω = Ω∞ and S_xy = 5/9 (Einstein,
  docs/theory.md §5 "Dilute check").
"""

import math

import numpy as np
import pytest

from sdrepro.box import LeesEdwardsBox
from sdrepro.hydro import two_sphere
from sdrepro.hydro.pair_blocks import SD_UNIT_FACTORS, pair_resistance_blocks
from sdrepro.hydro.pair_correction import ISOLATED_SCALARS11
from sdrepro.hydro.resistance import (
    NotPositiveDefiniteError,
    assemble_resistance,
    build_resistance,
    cholesky_factor,
    cholesky_solve,
    split_blocks,
)


FORMS = ["exact", "lubrication"]


def far_mobility_pair_scalars(r):
    """docs/theory.md §4.2 pair column, SD units, order XA YA YB XC YC XG YG YH XM YM ZM."""
    return np.array([
        3 / (2 * r) - 1 / r**3, 3 / (4 * r) + 1 / (2 * r**3), -3 / (4 * r**2),
        3 / (4 * r**3), -3 / (8 * r**3), 9 / (4 * r**2) - 18 / (5 * r**4), 6 / (5 * r**4),
        -9 / (8 * r**3), -9 / (2 * r**3) + 54 / (5 * r**5), 9 / (4 * r**3) - 36 / (5 * r**5),
        9 / (5 * r**5),
    ])  # fmt: skip


SELF_MOBILITY = np.array([1.0, 1.0, 0.0, 0.75, 0.75, 0.0, 0.0, 0.0, 0.9, 0.9, 0.9])


def two_sphere_far_inverse(dr):
    r = math.hypot(*dr)
    b = pair_resistance_blocks(SELF_MOBILITY, far_mobility_pair_scalars(r), dr, SD_UNIT_FACTORS)
    return np.linalg.inv(np.block([[b[0], b[1]], [b[2], b[3]]]))


def exact_pair_matrix(dr, form):
    """12 x 12 two-sphere resistance R2B of one pair from the two-sphere scalars."""
    t = two_sphere.scalar_table(np.array([math.hypot(*dr)]), form)[0]
    b = pair_resistance_blocks(t[0::2], t[1::2], dr)
    return np.block([[b[0], b[1]], [b[2], b[3]]])


BIG = LeesEdwardsBox(40.0, 40.0)


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("gap", [1e-6, 0.005, 0.8])
def test_two_spheres_no_far_field_give_r2b(form, gap):
    d = np.array([math.cos(0.6), math.sin(0.6)])
    dr = (2.0 + gap) * d
    pos = np.array([[5.0, 7.0], [5.0, 7.0] + dr])
    R = assemble_resistance(pos, BIG, 0.0, "none", form, cutoff=4.0)
    ref = exact_pair_matrix(pos[1] - pos[0], form)  # the separation as represented
    np.testing.assert_allclose(R, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))


@pytest.mark.parametrize("gap", [1e-8, 0.01, 0.5, 1.9])
def test_two_spheres_with_far_field_give_r2b(gap):
    """docs/theory.md §5 "clean unit test": (M∞)⁻¹ + R2B − R2B∞ = R2B for two spheres."""
    d = np.array([math.cos(-1.1), math.sin(-1.1)])
    dr = (2.0 + gap) * d
    pos = np.array([[20.0, 3.0], [20.0, 3.0] + dr])
    dr = pos[1] - pos[0]
    R = assemble_resistance(pos, BIG, 0.0, "ewald", "exact", r_inf=two_sphere_far_inverse(dr))
    ref = exact_pair_matrix(dr, "exact")
    np.testing.assert_allclose(R, ref, rtol=1e-9, atol=1e-9 * np.max(np.abs(ref)))


def test_spd_exact_all_gaps_and_orientations():
    box = LeesEdwardsBox(60.0, 60.0)
    for gap in np.logspace(-10, 1, 23):
        for theta in np.linspace(0, 2 * math.pi, 9)[:-1]:
            dr = (2.0 + gap) * np.array([math.cos(theta), math.sin(theta)])
            pos = np.array([[0.0, 0.0], dr])
            res = build_resistance(pos, box, 0.0, "none", "exact", cutoff=12.5)
            np.linalg.cholesky(res.matrix)
            rf = two_sphere_far_inverse(dr)
            cholesky_factor(assemble_resistance(pos, box, 0.0, "ewald", "exact", 12.5, r_inf=rf))


@pytest.mark.parametrize("gap", np.logspace(-10, -2, 5))
@pytest.mark.parametrize("theta", [0.0, 0.9, 2.2])
def test_spd_lubrication_forms_near_contact(gap, theta):
    dr = (2.0 + gap) * np.array([math.cos(theta), math.sin(theta)])
    pos = np.array([[0.0, 0.0], dr])
    cholesky_factor(assemble_resistance(pos, BIG, 0.0, "none", "lubrication", cutoff=4.0))


@pytest.mark.parametrize("cutoff", [2.1, 4.0])
def test_far_field_singular_mode_spd_and_continuous(cutoff):
    """far_field='ewald', lubrication='lubrication': SPD at all gaps, pair term → 0 at cutoff."""
    theta = 0.35
    d = np.array([math.cos(theta), math.sin(theta)])
    for gap in np.concatenate([np.logspace(-10, math.log10(cutoff - 2.0), 12)[:-1], [cutoff - 2 - 1e-9]]):
        dr = (2.0 + gap) * d
        pos = np.array([[0.0, 0.0], dr])
        rf = two_sphere_far_inverse(dr)
        R = assemble_resistance(pos, BIG, 0.0, "ewald", "lubrication", cutoff, r_inf=rf)
        cholesky_factor(R)
    # just inside the cutoff the pair term is ~0: R == r_inf
    np.testing.assert_allclose(R, rf, atol=1e-7)
    # and near contact the 1/xi coefficient of X^A_11 is the J&O value 1/4 (SD factor 1)
    gap = 1e-6
    dr = (2.0 + gap) * np.array([1.0, 0.0])
    pos = np.array([[0.0, 0.0], dr])
    rf = two_sphere_far_inverse(dr)
    R = assemble_resistance(pos, BIG, 0.0, "ewald", "lubrication", cutoff, r_inf=rf)
    assert (R - rf)[0, 0] * gap == pytest.approx(0.25, rel=1e-4)


def lattice(n_side, spacing, jitter, seed):
    rng = np.random.default_rng(seed)
    g = (np.arange(n_side) + 0.5) * spacing
    pos = np.array([[x, y] for x in g for y in g])
    return pos + rng.uniform(-jitter, jitter, pos.shape)


def brute_force_assembly(pos, box, strain, cutoff, form):
    """Slow NumPy reference: image search, isolated diagonal, Python sum over pairs."""
    n = len(pos)
    delta = box.offset(strain)
    R = np.diag(np.tile([1.0, 1.0, 4 / 3, 10 / 9, 10 / 9, 10 / 9], n))
    n1, n2 = np.meshgrid(np.arange(-3, 4), np.arange(-3, 4))
    shifts = np.stack([n1.ravel() * box.hx + n2.ravel() * delta, n2.ravel() * box.hy], axis=1)
    for i in range(n):
        for j in range(i + 1, n):
            imgs = pos[j] - pos[i] + shifts
            rr = np.hypot(imgs[:, 0], imgs[:, 1])
            k = int(np.argmin(rr))
            if rr[k] >= cutoff:
                continue
            t = two_sphere.scalar_table(np.array([rr[k]]), form)[0]
            s11 = t[0::2] - ISOLATED_SCALARS11
            b = pair_resistance_blocks(s11, t[1::2], imgs[k])
            R[6 * i:6 * i + 6, 6 * i:6 * i + 6] += b[0]
            R[6 * i:6 * i + 6, 6 * j:6 * j + 6] += b[1]
            R[6 * j:6 * j + 6, 6 * i:6 * i + 6] += b[2]
            R[6 * j:6 * j + 6, 6 * j:6 * j + 6] += b[3]
    return R


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("strain", [0.0, 0.23, -0.61])
def test_dense_equals_brute_force(form, strain):
    pos = lattice(4, 2.3, 0.2, seed=5)  # 16 spheres, h = 9.2, pairs across the sheared edge
    box = LeesEdwardsBox(9.2, 9.2)
    cutoff = 2.6 if form == "lubrication" else 4.0
    res = build_resistance(pos, box, strain, "none", form, cutoff)
    assert res.i.size >= 16 and res.n_floored >= 1  # overlaps are floored identically
    ref = brute_force_assembly(pos, box, strain, cutoff, form)
    np.testing.assert_allclose(res.matrix, ref, rtol=1e-12, atol=1e-12)


def test_relabelling_and_translation_invariance():
    pos = lattice(4, 2.25, 0.15, seed=9)
    box = LeesEdwardsBox(9.0, 9.0)
    strain = 0.4
    R = assemble_resistance(pos, box, strain, "none", "lubrication", cutoff=2.3)
    perm = np.random.default_rng(1).permutation(len(pos))
    Rp = assemble_resistance(pos[perm], box, strain, "none", "lubrication", cutoff=2.3)
    idx = (6 * perm[:, None] + np.arange(6)[None, :]).ravel()
    np.testing.assert_allclose(Rp, R[np.ix_(idx, idx)], rtol=1e-12, atol=1e-12)
    Rt = assemble_resistance(pos + np.array([3.3, -7.1]), box, strain, "none", "lubrication", cutoff=2.3)
    np.testing.assert_allclose(Rt, R, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("strain", [0.0, 0.3])
def test_pair_split_across_sheared_boundary_equals_pair_inside(strain):
    box = LeesEdwardsBox(12.0, 12.0)
    delta = box.offset(strain)
    dr = np.array([0.7, 1.95])  # |dr| = 2.07
    inside = np.array([[6.0, 5.0], [6.0, 5.0] + dr])
    # particle 1 placed just below the top edge; its partner is the image of a particle near y = 0
    top = np.array([6.0, 11.5])
    partner = top + dr - np.array([delta, box.hy])  # wrapped back through the sheared edge
    split = np.array([top, partner])
    a = assemble_resistance(inside, box, strain, "none", "lubrication", cutoff=2.5)
    b = assemble_resistance(split, box, strain, "none", "lubrication", cutoff=2.5)
    assert np.abs(a - np.diag(np.diag(a))).max() > 0.1  # the pair is really there
    np.testing.assert_allclose(b, a, rtol=1e-12, atol=1e-12)


def test_overlap_is_floored_and_counted():
    pos = np.array([[1.0, 1.0], [2.9, 1.0], [10.0, 10.0], [12.5, 10.0]])
    res = build_resistance(pos, BIG, 0.0, "none", "lubrication", cutoff=4.0)
    assert res.n_floored == 1
    assert np.all(np.isfinite(res.matrix))
    touching = np.array([[1.0, 1.0], [3.0 + two_sphere.MIN_GAP, 1.0]])
    ref = assemble_resistance(touching, BIG, 0.0, "none", "lubrication", cutoff=4.0)
    np.testing.assert_allclose(res.matrix[:12, :12], ref, rtol=1e-3)
    assert res.gaps.min() == pytest.approx(-0.1)


@pytest.mark.parametrize("far", ["none", "ewald"])
def test_larger_gap_floor_is_the_resistance_of_the_pair_moved_to_the_floor(far):
    """``min_gap`` = f: a touching pair and an overlapping one (both closer than f) get the
    matrix of the same pair moved apart along its line to gap f under the default floor;
    both are counted, and the floored matrix differs from the default-floor one. Over the
    far field both builds share one (M∞)⁻¹, so only the pair correction can differ."""
    f = 2.0 ** -13  # dyadic: 3 + f is exact, so the moved pair is at gap f exactly
    pos = np.array([[1.0, 1.0], [3.0, 1.0], [10.0, 10.0], [11.9, 10.0]])
    moved = np.array([[1.0, 1.0], [3.0 + f, 1.0], [10.0, 10.0], [12.0 + f, 10.0]])
    r_inf = None if far == "none" else np.eye(24)  # any background: the same in both builds
    got = build_resistance(pos, BIG, 0.0, far, "exact", cutoff=4.0, r_inf=r_inf, min_gap=f)
    ref = build_resistance(moved, BIG, 0.0, far, "exact", cutoff=4.0, r_inf=r_inf)
    assert got.n_floored == 2 and ref.n_floored == 0
    np.testing.assert_array_equal(got.matrix, ref.matrix)
    default = build_resistance(pos, BIG, 0.0, far, "exact", cutoff=4.0, r_inf=r_inf)
    assert default.n_floored == 2
    # the squeeze entry X^A of the touching pair: ~1/(4 xi) at the floor, 1e-12 vs f
    assert default.matrix[0, 0] > 1e3 * got.matrix[0, 0] > 1e3


@pytest.mark.parametrize("bad", [0.0, 1e-13, -1.0, float("nan")])
def test_bad_gap_floor_is_refused_before_any_work(bad):
    with pytest.raises(ValueError, match=r"^min_gap \(gap floor \[a\]\)"):
        build_resistance(np.array([[1.0, 1.0], [3.5, 1.0]]), BIG, 0.0, "none", "exact", min_gap=bad)


def test_isolated_sphere_solve_gives_einstein_stresslet():
    box = LeesEdwardsBox(10.0, 10.0)
    res = build_resistance(np.array([[2.0, 3.0]]), box, 0.0, "none", "exact")
    R_VV, R_VE, R_SV, R_SE = split_blocks(res.matrix)
    strain_vec = np.array([0.0, 1 / math.sqrt(2.0), 0.0])
    V = cholesky_solve(cholesky_factor(R_VV, res, block=3), R_VE @ strain_vec)
    np.testing.assert_allclose(V, 0.0, atol=1e-15)
    S = -R_SV @ V + R_SE @ strain_vec
    assert S[1] / math.sqrt(2.0) == pytest.approx(5 / 9, rel=1e-14)


def test_split_blocks_indices():
    n = 3
    R = np.arange(36 * n * n, dtype=float).reshape(6 * n, 6 * n)
    R_VV, R_VE, R_SV, R_SE = split_blocks(R)
    assert R_VV[3, 4] == R[6, 7] and R_VE[5, 0] == R[8, 3]
    assert R_SV[2, 3] == R[5, 6] and R_SE[8, 8] == R[17, 17]


def test_cholesky_diagnostic_names_the_pair():
    pos = lattice(3, 2.05, 0.0, seed=0)
    box = LeesEdwardsBox(6.15, 6.15)
    res = build_resistance(pos, box, 0.0, "none", "singular", cutoff=2.1)
    bad = res.matrix.copy()
    bad[6 * 4 + 1, 6 * 4 + 1] = -5.0
    with pytest.raises(NotPositiveDefiniteError, match=r"particle 4 .*closest partner .*gap 5\.0"):
        cholesky_factor(bad, res)
    with pytest.raises(NotPositiveDefiniteError, match="not symmetric"):
        cholesky_factor(np.array([[1.0, 0.5], [0.0, 1.0]]))
    L = cholesky_factor(res.matrix, res)
    b = np.arange(res.matrix.shape[0], dtype=float)
    np.testing.assert_allclose(res.matrix @ cholesky_solve(L, b), b, atol=1e-10)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(far_field="full"), "far_field="),
        (dict(lubrication="lub"), "lubrication="),
        (dict(cutoff=1.5), "cutoff"),
        (dict(cutoff=6.0), "min\\(hx, hy\\)/2"),
        (dict(r_inf=np.eye(12)), "r_inf is only used"),
        (dict(far_field="ewald", r_inf=np.eye(6)), "r_inf must be"),
    ],
)
def test_bad_options(kwargs, match):
    pos = np.array([[1.0, 1.0], [3.5, 1.0]])
    with pytest.raises(ValueError, match=match):
        build_resistance(pos, LeesEdwardsBox(10.0, 10.0), 0.0, **kwargs)


def test_positions_validation():
    box = LeesEdwardsBox(10.0, 10.0)
    with pytest.raises(ValueError, match="z = 0"):
        assemble_resistance(np.array([[1.0, 1.0, 0.5]]), box, 0.0)
    with pytest.raises(ValueError, match="shape \\(N, 2\\)"):
        assemble_resistance(np.zeros((2, 4)), box, 0.0)
    R3 = assemble_resistance(np.array([[1.0, 1.0, 0.0], [3.2, 1.0, 0.0]]), box, 0.0, lubrication="lubrication")
    R2 = assemble_resistance(np.array([[1.0, 1.0], [3.2, 1.0]]), box, 0.0, lubrication="lubrication")
    np.testing.assert_array_equal(R3, R2)


@pytest.mark.parametrize("far_field", ["none", "ewald"])
def test_singular_mode_is_spd_on_dense_perturbed_lattice(far_field):
    """φ_a = 0.74 square lattice (spacing (π/φ_a)^½ = 2.0606), perturbed, overlaps included."""
    spacing = math.sqrt(math.pi / 0.74)
    pos = lattice(6, spacing, 0.05, seed=2)
    box = LeesEdwardsBox(6 * spacing, 6 * spacing)
    r_inf = None
    if far_field == "ewald":  # any SPD stand-in for (M∞)⁻¹ exercises the assembly
        r_inf = np.diag(np.tile([1.0, 1.0, 4 / 3, 10 / 9, 10 / 9, 10 / 9], len(pos)))
    for strain in (0.0, 0.31):
        res = build_resistance(pos, box, strain, far_field, "singular", cutoff=4.0, r_inf=r_inf)
        assert res.n_floored > 0
        cholesky_factor(res.matrix, res)


@pytest.mark.parametrize("form", FORMS)
def test_pairwise_additive_mode_is_indefinite_on_dense_lattice(form):
    """The documented warning: uniform translation of a square lattice near contact.

    Its Rayleigh quotient is exactly 1 + 2(X^A_11 + X^A_12 − 1) + 2(Y^A_11 + Y^A_12 − 1)
    (nearest neighbours only, cutoff 2.1), negative near contact.
    """
    spacing = 2.01
    pos = lattice(3, spacing, 0.0, seed=0)
    box = LeesEdwardsBox(3 * spacing, 3 * spacing)
    R = assemble_resistance(pos, box, 0.0, "none", form, cutoff=2.1)
    u = np.zeros(R.shape[0])
    u[0::6] = 1.0 / 3.0
    t = two_sphere.resistance_scalars(spacing, form)
    expect = 1 + 2 * (t["XA11"] + t["XA12"] - 1) + 2 * (t["YA11"] + t["YA12"] - 1)
    assert u @ R @ u == pytest.approx(expect, rel=1e-12)
    assert expect < -0.2
    with pytest.raises(NotPositiveDefiniteError):
        cholesky_factor(R)


def test_ewald_without_r_inf_builds_it_from_far_field_module():
    from sdrepro.hydro import far_field  # helper "ewald"'s module

    pos = np.array([[1.0, 1.0], [3.3, 1.5], [6.0, 6.2]])
    box = LeesEdwardsBox(10.0, 10.0)
    strain = 0.2
    a = assemble_resistance(pos, box, strain, "ewald", "singular", 4.0)
    r_inf = far_field.resistance(pos, (box.hx, box.hy), strain=strain)
    b = assemble_resistance(pos, box, strain, "ewald", "singular", 4.0, r_inf=r_inf)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - r_inf).max() > 1e-3  # the pair term was added
    cholesky_factor(a)


@pytest.mark.parametrize("strain", [0.0, 0.27])
def test_ewald_exact_is_spd_on_dense_lattice(strain):
    """Full SD resistance ((M∞)⁻¹ + Σ(R2B − R2B∞)) at φ_a = 0.74, N = 16, perturbed lattice."""
    spacing = math.sqrt(math.pi / 0.74)
    pos = lattice(4, spacing, 0.02, seed=4)
    box = LeesEdwardsBox(4 * spacing, 4 * spacing)
    res = build_resistance(pos, box, strain, "ewald", "exact", cutoff=4.0)
    cholesky_factor(res.matrix, res)
    R_VV = split_blocks(res.matrix)[0]
    cholesky_factor(R_VV, res, block=3)
