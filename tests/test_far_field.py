"""Tests of the Ewald-summed far-field mobility (sdrepro.hydro.far_field).

Independent references used here (nothing is read from ../shared at test time;
the numbers are copied with their source):

* docs/theory.md §4.2 table of free-space equal-sphere mobility scalars (exact
  rationals from the RPY/Faxén operator forms, Durlofsky, Brady & Bossis 1987).
* Hasimoto (1959) simple-cubic self-mobility 1 − 2.837297 a/L + (4π/3)(a/L)³,
  and c_self = (3/4)(1 − 4πa³/3L³), exact for a cubic lattice.
* docs/theory.md §4.3 regression numbers (square monolayer h = 5, sheared cell
  h = 6); per docs/theory.md they were reproduced to the printed digits by an
  independent Ewald code, K. Ichiki's libstokes.
* An independent Ewald implementation written in this file (plain numpy, full
  3D 11N FTS, generic derivative construction: F_k recursion and a sum over
  all pairings of the derivative indices, its own splitting parameter and
  cutoffs, reciprocal sum over all 3D wave vectors); it shares no code with
  the package.
"""

from __future__ import annotations

import itertools
import math
from collections import defaultdict

import numpy as np
import scipy.linalg.lapack
import pytest

from conftest import traceless_basis5
from sdrepro.hydro import ewald_sums, far_field
from sdrepro.hydro.far_field import mobility, resistance
from sdrepro.hydro.pair_blocks import pair_block_nb

SQPI = math.sqrt(math.pi)

# Paper §2 / Table 1 geometry of the N = 25 runs: h_cell = 10.3022 a,
# square-lattice spacing R0 = h_cell/5 = 2.0604 a (paper §3).
H_PAPER = 10.3022
R0_PAPER = 2.0604


# ---------------------------------------------------------------------------
# Independent reference implementation (plain numpy, full 3D, 11 per sphere)
# ---------------------------------------------------------------------------

_EPS = np.zeros((3, 3, 3))
for _i, _j, _k in itertools.permutations(range(3)):
    _EPS[_i, _j, _k] = np.linalg.det(np.eye(3)[[_i, _j, _k]])


_E5 = traceless_basis5()
#: Even-sector rows/columns of the 11-vector (U3, Ω3, E5) / (F3, T3, S5).
_EVEN = [0, 1, 5, 6, 7, 8]


def _rinv_ddr(terms: dict, lam: float) -> dict:
    """Apply r⁻¹ d/dr to a sum of terms cf·B(r)·r^pw, B ∈ {1, erfc(λr), e^{−λ²r²}}."""
    out: dict = defaultdict(float)
    for (kind, pw), cf in terms.items():
        if pw != 0:
            out[(kind, pw - 2)] += cf * pw
        if kind == "erfc":
            out[("gauss", pw - 1)] += -cf * 2.0 * lam / SQPI
        elif kind == "gauss":
            out[("gauss", pw)] += -2.0 * lam * lam * cf
    return out


def _eval_terms(terms: dict, r: np.ndarray, lam: float) -> np.ndarray:
    val = np.zeros_like(r)
    for (kind, pw), cf in terms.items():
        base = {"pow": 1.0, "erfc": None, "gauss": None}[kind]
        if kind == "erfc":
            base = np.array([math.erfc(lam * x) for x in r])
        elif kind == "gauss":
            base = np.exp(-((lam * r) ** 2))
        val = val + cf * base * r**pw
    return val


def _iterates(kind: str, lam: float, r: np.ndarray) -> list[np.ndarray]:
    """F_0…F_6 of f = r ("free") or f = r erfc(λr) ("erfc") at distances r."""
    terms = {("pow", 1): 1.0} if kind == "free" else {("erfc", 1): 1.0}
    out = [_eval_terms(terms, r, lam)]
    for _ in range(6):
        terms = _rinv_ddr(terms, lam)
        out.append(_eval_terms(terms, r, lam))
    return out


def _partial_pairings(idx: tuple) -> list[tuple[list, list]]:
    """All ways to split the indices into disjoint pairs and singles."""
    if not idx:
        return [([], [])]
    first, rest = idx[0], idx[1:]
    res = [(p, [first] + s) for p, s in _partial_pairings(rest)]
    for m, other in enumerate(rest):
        remain = rest[:m] + rest[m + 1:]
        res += [([(first, other)] + p, s) for p, s in _partial_pairings(remain)]
    return res


_LETTERS = "abcdefgh"


def _derivative_tensor(n: int, F: list, rv: np.ndarray, complete_only: bool = False):
    """∂^n f(|r|) = Σ_pairings Π δ Π r_i · F_{n − #pairs}  (docs/theory.md §4.3)."""
    M = rv.shape[0]
    D = np.zeros((M,) + (3,) * n)
    for pairs, singles in _partial_pairings(tuple(range(n))):
        if complete_only and singles:
            continue
        ops, subs = [], []
        for a, b in pairs:
            ops.append(np.eye(3))
            subs.append(_LETTERS[a] + _LETTERS[b])
        for a in singles:
            ops.append(rv)
            subs.append("z" + _LETTERS[a])
        out = ("z" if singles else "") + _LETTERS[:n]
        term = np.einsum(",".join(subs) + "->" + out, *ops)
        coef = F[n - len(pairs)]
        if singles:
            D += coef.reshape((M,) + (1,) * n) * term
        else:
            D += coef.reshape((M,) + (1,) * n) * term[None]
    return D


def _fts_operators(D: dict) -> np.ndarray:
    """Upper-type 11 × 11 blocks (U,Ω,E ← F,T,S) from derivative tensors of f.

    Operators of docs/theory.md §4.1 in SD units (×6πη, a = 1, so c₀ → 3/4):
    a = ¾[J + ⅓∇²J], b̃ = ¾R, c = ⅜ ε∂R, g̃ = −¾[K + (4/15)∇²K],
    h̃ = −⅜ ε∂K, m = −⅜[∂_jK_ikl + ∂_iK_jkl + ⅕∇²(…)], J = (δ∇² − ∇∇)f.
    Lower-type blocks (Ω ← F, E ← F, E ← T) are left zero.
    """
    D2, D3, D4, D5, D6 = (D[k] for k in (2, 3, 4, 5, 6))
    dt = np.result_type(D2.dtype, np.float64)
    I3 = np.eye(3)
    J = I3 * np.einsum("zii->z", D2)[:, None, None] - D2
    LJ = I3 * np.einsum("ziijj->z", D4)[:, None, None] - np.einsum("zijkk->zij", D4)
    a = 0.75 * (J + LJ / 3.0)
    dJ = I3[None, :, :, None] * np.einsum("zmmk->zk", D3)[:, None, None, :] - D3
    R = -0.5 * np.einsum("jkl,zilk->zij", _EPS, dJ)
    ddJ = (I3[None, :, :, None, None] * np.einsum("zppkm->zkm", D4)[:, None, None]
           - D4)  # ddJ[z,l,n,k,m] = ∂_k ∂_m J_ln
    dR = -0.5 * np.einsum("jmn,zlnkm->zljk", _EPS, ddJ)  # ∂_k R_lj
    c = 0.375 * np.einsum("ikl,zljk->zij", _EPS, dR)
    K = 0.5 * (dJ + np.swapaxes(dJ, 2, 3))
    dLJ = (I3[None, :, :, None] * np.einsum("zkppqq->zk", D5)[:, None, None, :]
           - np.einsum("zijkpp->zijk", D5))
    LK = 0.5 * (dLJ + np.swapaxes(dLJ, 2, 3))
    gt = -0.75 * (K + (4.0 / 15.0) * LK)
    # dK[z,m,j,k,l] = ∂_l K_mjk
    dK = 0.5 * (np.einsum("zmjlk->zmjkl", ddJ) + np.einsum("zmklj->zmjkl", ddJ))
    ht = -0.375 * np.einsum("ilm,zmjkl->zijk", _EPS, dK)
    ddLJ = (I3[None, :, :, None, None] * np.einsum("zabppqq->zab", D6)[:, None, None]
            - np.einsum("zcdabpp->zcdab", D6))  # ∇²∂_a∂_b J_cd
    # ∂_j K_ikl and its Laplacian
    dK_j = np.einsum("ziklj->zijkl", dK)
    LdK_j = 0.5 * (np.einsum("zikjl->zijkl", ddLJ) + np.einsum("ziljk->zijkl", ddLJ))
    mm = -0.375 * (dK_j + np.einsum("zjikl->zijkl", dK_j)
                   + 0.2 * (LdK_j + np.einsum("zjikl->zijkl", LdK_j)))
    out = np.zeros((D2.shape[0], 11, 11), dtype=dt)
    out[:, 0:3, 0:3] = a
    out[:, 0:3, 3:6] = 0.75 * R
    out[:, 0:3, 6:11] = np.einsum("zijk,bjk->zib", gt, _E5)
    out[:, 3:6, 3:6] = c
    out[:, 3:6, 6:11] = np.einsum("zijk,bjk->zib", ht, _E5)
    out[:, 6:11, 6:11] = np.einsum("aij,zijkl,bkl->zab", _E5, mm, _E5)
    return out


def _real_blocks(kind: str, lam: float, rv: np.ndarray) -> np.ndarray:
    r = np.linalg.norm(rv, axis=1)
    F = _iterates(kind, lam, r)
    D = {n: _derivative_tensor(n, F, rv) for n in range(2, 7)}
    return _fts_operators(D)


def _smooth_at_origin(lam: float) -> np.ndarray:
    """O[J^k](0) for f = r erf(λr): complete pairings × F_m(0) (docs/theory.md §4.3)."""
    Fm0 = [0.0] + [(2 / SQPI) * (-1) ** (m - 1) * lam ** (2 * m - 1) * 2**m * m / (2 * m - 1)
                   for m in range(1, 7)]
    F = [np.array([Fm0[m]]) for m in range(7)]
    rv = np.zeros((1, 3))
    D = {n: _derivative_tensor(n, F, rv, complete_only=True) for n in range(2, 7)}
    return _fts_operators(D)[0]


def _recip_multipliers(lam: float, kv: np.ndarray) -> np.ndarray:
    """Ô(k): the operators applied to D^n = (ik)^{⊗n} f̂, f̂ = −8πφ/k⁴.

    f̂ is the transform of r erf(λr) for which Ĵ = 8πφ(δ − k̂k̂)/k²
    (docs/theory.md §4.3), φ = (1 + k²/4λ² + k⁴/8λ⁴) e^{−k²/4λ²}.
    """
    k2 = np.einsum("zi,zi->z", kv, kv)
    x = k2 / (4 * lam * lam)
    fhat = -8 * np.pi * (1 + x + 2 * x * x) * np.exp(-x) / k2**2
    D = {}
    t = fhat.astype(complex)
    cur = t
    for n in range(1, 7):
        cur = np.einsum("z...,zi->z...i", cur, 1j * kv)
        D[n] = cur
    return _fts_operators(D)


def _lattice_vectors(hx, hy, delta, zc):
    return np.array([[hx, 0.0, 0.0], [delta, hy, 0.0], [0.0, 0.0, zc]])


def reference_mobility_11(pos2, hx, hy, delta, zc, lam, s_cut=6.5, pairs=None):
    """Independent Ewald M∞ blocks T(α, β) of the full 3D FTS problem.

    Args:
        pos2: ``(N, 2)`` in-plane centres; lam: own splitting parameter.
        s_cut: λ r_c and k_c/(2λ).
        pairs: ordered pairs (α, β) wanted (default all).

    Returns:
        dict (α, β) → 11 × 11 block M^{αβ} (rows U,Ω,E of α; columns F,T,S of β).
    """
    n = pos2.shape[0]
    pos = np.column_stack([pos2, np.zeros(n)])
    L = _lattice_vectors(hx, hy, delta, zc)
    V = abs(np.linalg.det(L))
    rc = s_cut / lam
    kc = 2 * lam * s_cut
    # real-space image set: generous integer box, filtered by distance
    nmax = [int(math.ceil(rc / hx)) + 2, int(math.ceil(rc / hy)) + 2, int(math.ceil(rc / zc)) + 1]
    grid = np.array(list(itertools.product(*[range(-m, m + 1) for m in nmax])), dtype=float)
    images = grid @ L
    # reciprocal set (half space of the 3D reciprocal lattice, weight 2)
    B = 2 * np.pi * np.linalg.inv(L).T  # rows: reciprocal vectors
    mmax = [int(math.ceil(kc * np.linalg.norm(L[i]) / (2 * np.pi))) + 2 for i in range(3)]
    kg = np.array(list(itertools.product(*[range(-m, m + 1) for m in mmax])), dtype=float)
    kvec = kg @ B
    keep = (np.linalg.norm(kvec, axis=1) <= kc) & (np.linalg.norm(kvec, axis=1) > 0)
    kvec = kvec[keep]
    half = (kvec[:, 2] > 0) | ((kvec[:, 2] == 0) & ((kvec[:, 1] > 0) | ((kvec[:, 1] == 0) & (kvec[:, 0] > 0))))
    kvec = kvec[half]
    # Σ_k Ô(k) e^{ik·r}: r has no z part, so group the k by their in-plane part
    kin = np.round(kvec[:, :2], 12)
    uniq, inv = np.unique(kin, axis=0, return_inverse=True)
    Osum = np.zeros((uniq.shape[0], 11, 11), dtype=complex)
    for start in range(0, kvec.shape[0], 4000):
        sl = slice(start, start + 4000)
        np.add.at(Osum, inv[sl].ravel(), _recip_multipliers(lam, kvec[sl]))
    bare = np.diag([1.0] * 3 + [0.75] * 3 + [0.9] * 5)
    self_smooth = _smooth_at_origin(lam)
    want = pairs if pairs is not None else [(a, b) for a in range(n) for b in range(n)]
    need = sorted(set(want) | {(b, a) for a, b in want})
    T = {}
    for a, b in need:
        r = pos[a] - pos[b]
        rv = r[None, :] + images
        rn = np.linalg.norm(rv, axis=1)
        ok = (rn < rc) & (rn > 1e-12)
        blk = _real_blocks("erfc", lam, rv[ok]).sum(axis=0)
        phase = np.exp(1j * (uniq @ r[:2]))
        blk = blk + (2.0 / V) * np.real(np.einsum("q,qij->ij", phase, Osum))
        if a == b:
            blk = blk + bare - self_smooth
        T[(a, b)] = blk
    lower = np.zeros((11, 11), dtype=bool)
    lower[3:6, 0:3] = lower[6:11, 0:3] = lower[6:11, 3:6] = True
    return {(a, b): np.where(lower, T[(b, a)].T, T[(a, b)]) for a, b in want}


def even_sector(blocks: dict, n: int) -> np.ndarray:
    M = np.zeros((6 * n, 6 * n))
    for (a, b), blk in blocks.items():
        M[6 * a:6 * a + 6, 6 * b:6 * b + 6] = blk[np.ix_(_EVEN, _EVEN)]
    return M


def zero_sum_force_projector(n: int) -> np.ndarray:
    """Projector onto loads whose forces sum to zero (torques, stresslets free)."""
    P = np.eye(6 * n)
    for c in (0, 1):
        idx = np.arange(n) * 6 + c
        P[np.ix_(idx, idx)] -= 1.0 / n
    return P


# ---------------------------------------------------------------------------
# Helpers
# ---------------------------------------------------------------------------

def hex_configuration(phi: float, nx: int, ny: int, jitter: float, rng) -> tuple[np.ndarray, tuple]:
    """Jittered hexagonal monolayer at area fraction phi, cell (nx s, ny s √3/2)."""
    s = math.sqrt(2 * math.pi / (math.sqrt(3) * phi))
    pts = [((i + 0.5 * (j % 2)) * s, j * s * math.sqrt(3) / 2) for j in range(ny) for i in range(nx)]
    pos = np.array(pts) + rng.uniform(-jitter, jitter, (nx * ny, 2))
    return pos, (nx * s, ny * s * math.sqrt(3) / 2)


def min_distance(pos, hx, hy, delta):
    d = pos[:, None] - pos[None]
    ny = np.round(d[..., 1] / hy)
    dy = d[..., 1] - ny * hy
    dx = d[..., 0] - ny * delta
    dx -= np.round(dx / hx) * hx
    r = np.hypot(dx, dy)
    r[np.diag_indices(len(pos))] = np.inf
    return r.min()


def square_lattice(m: int, spacing: float) -> np.ndarray:
    g = (np.arange(m) + 0.5) * spacing
    X, Y = np.meshgrid(g, g, indexing="ij")
    return np.column_stack([X.ravel(), Y.ravel()])


# ---------------------------------------------------------------------------
# Kernel-level checks
# ---------------------------------------------------------------------------

def free_space_table(r: float) -> np.ndarray:
    """docs/theory.md §4.2 pair scalars (SD units): x^a, y^a, y^b, x^c, y^c, x^g, y^g, y^h, x^m, y^m, z^m."""
    return np.array([
        3 / (2 * r) - 1 / r**3, 3 / (4 * r) + 1 / (2 * r**3), -3 / (4 * r**2),
        3 / (4 * r**3), -3 / (8 * r**3), 9 / (4 * r**2) - 18 / (5 * r**4), 6 / (5 * r**4),
        -9 / (8 * r**3), -9 / (2 * r**3) + 54 / (5 * r**5), 9 / (4 * r**3) - 36 / (5 * r**5),
        9 / (5 * r**5)])


@pytest.mark.parametrize("r", [2.0, 2.5, 3.7, 10.0])
def test_package_scalar_map_reproduces_free_space_table(r):
    F = np.zeros(7)
    s = np.zeros(11)
    ewald_sums.free_iterates(r, F)
    ewald_sums.scalars_from_iterates(r, F, s)
    np.testing.assert_allclose(s, free_space_table(r), rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("r", [2.5, 4.0])
def test_reference_operators_reproduce_free_space_table(r):
    """The independent generic construction, free space, d = x̂, extraction rules of §1.3."""
    rv = np.array([[-r, 0.0, 0.0]])  # r = x_α − x_β with the source at +x: d = x̂
    T = _real_blocks("free", 0.0, rv)[0]
    a, bt, gt, c, ht, m = T[0:3, 0:3], T[0:3, 3:6], T[0:3, 6:11], T[3:6, 3:6], T[3:6, 6:11], T[6:, 6:]
    ref = free_space_table(r)
    e = _E5
    got = {
        "xa": a[0, 0], "ya": a[1, 1], "yb": bt[1, 2],  # U_y ← T_z = y^b ε_yzx d_x
        "xc": c[0, 0], "yc": c[1, 1],
        # U ← S = −[g^{βα}]ᵀ: x^g = (3/2) g_xxx, y^g = g_xyy with g = E ← F
        "xg": -1.5 * np.einsum("b,b->", gt[0], np.einsum("bij->bij", e)[:, 0, 0]),
        "yg": -np.einsum("b,b->", gt[1], e[:, 0, 1]),
        "yh": np.einsum("b,b->", ht[2], e[:, 0, 1]),  # Ω_z ← S: y^h = h_xyz
    }
    mfull = np.einsum("aij,ab,bkl->ijkl", e, m, e)
    got.update({"xm": 1.5 * mfull[0, 0, 0, 0], "ym": 2 * mfull[0, 1, 0, 1], "zm": 2 * mfull[1, 2, 1, 2]})
    names = ["xa", "ya", "yb", "xc", "yc", "xg", "yg", "yh", "xm", "ym", "zm"]
    np.testing.assert_allclose([got[k] for k in names], ref, rtol=1e-12, atol=1e-14)


def test_3d_lift_equals_pair_block_lift_in_plane():
    rng = np.random.default_rng(5)
    for _ in range(5):
        s = rng.normal(size=11)
        th = rng.uniform(0, 2 * np.pi)
        a = np.zeros((6, 6))
        b = np.zeros((6, 6))
        ewald_sums.add_block_3d(s, math.cos(th), math.sin(th), 0.0, a)
        pair_block_nb(s, np.ones(6), math.cos(th), math.sin(th), True, b)
        np.testing.assert_allclose(a, b, atol=1e-14)


def test_erfc_iterates_match_independent_recursion():
    lam = 0.37
    c, p = ewald_sums.erfc_iterate_coefficients(lam)
    F = np.zeros(7)
    for r in (0.8, 2.3, 7.5):
        ewald_sums.erfc_iterates(r, lam, c, p, F)
        ref = [x[0] for x in _iterates("erfc", lam, np.array([r]))]
        np.testing.assert_allclose(F, ref, rtol=1e-12)


# ---------------------------------------------------------------------------
# Lattice sums against published / exact values
# ---------------------------------------------------------------------------

@pytest.mark.parametrize("L", [5.0, 8.0, 12.0])
def test_simple_cubic_hasimoto_and_rotation(L):
    """One sphere per cubic cell: the monolayer code with z_cell = h_x = h_y = L."""
    M = mobility(np.zeros((1, 2)), (L, L), z_cell=L)
    hasimoto = 1 - 2.837297 / L + (4 * np.pi / 3) / L**3  # Hasimoto 1959, coefficient to 6 digits
    assert abs(M[0, 0] - hasimoto) < 1e-7 * 8 / L + 1e-9
    assert abs(M[1, 1] - hasimoto) < 1e-7 * 8 / L + 1e-9
    assert M[2, 2] == pytest.approx(0.75 * (1 - 4 * np.pi / (3 * L**3)), abs=1e-9)


def test_simple_cubic_regression_L8():
    """docs/theory.md §4.3: a_self, c_self, m_self(e2), m_self(e1) at L = 8 (cross-checked by libstokes)."""
    M = mobility(np.zeros((1, 2)), (8.0, 8.0), z_cell=8.0)
    assert M[0, 0] == pytest.approx(0.653519046, abs=2e-9)
    assert M[2, 2] == pytest.approx(0.743864077, abs=2e-9)
    assert M[4, 4] == pytest.approx(0.905634551, abs=2e-9)
    assert M[3, 3] == pytest.approx(0.873140405, abs=2e-9)


def test_square_monolayer_regression_h5():
    """docs/theory.md §4.3 square monolayer lattice h = 5a (cross-checked by libstokes)."""
    M = mobility(np.zeros((1, 2)), (5.0, 5.0))
    assert M[2, 2] == pytest.approx(0.7228991, abs=1e-7)
    assert M[3, 3] == pytest.approx(0.8044923, abs=1e-7)
    assert M[4, 4] == pytest.approx(0.9164041, abs=1e-7)
    assert M[5, 5] == pytest.approx(0.8252944, abs=1e-7)
    assert 1 / (2 * M[4, 4]) == pytest.approx(0.5456109, abs=1e-7)  # S_xy of the lattice


def test_sheared_cell_regression_h6():
    """docs/theory.md §4.3 sheared square cell h = 6, z_cell = 10h, δ = 0.25h; source at (2.4, 1.0)."""
    M = mobility(np.array([[0.0, 0.0], [2.4, 1.0]]), (6.0, 6.0), strain=0.25, z_cell=60.0)
    P = M[0:6, 6:12]  # receiver at the origin, source at (2.4, 1.0)
    S = M[0:6, 0:6]
    expect_pair = {(0, 0): 2.4605648, (0, 1): 0.0250728, (1, 1): 2.3025854, (0, 2): 0.0356171,
                   (1, 2): -0.0551158, (2, 2): -0.0421392, (0, 4): -0.1398932, (1, 3): -0.0715412,
                   (2, 4): -0.0775296, (4, 4): -0.0271497, (3, 5): -0.0684281}
    for ij, v in expect_pair.items():
        assert P[ij] == pytest.approx(v, abs=1e-7), ij
    expect_self = {(0, 0): 2.8828909, (2, 2): 0.7344033, (4, 4): 0.9001370, (3, 4): 0.0105043,
                   (2, 4): -0.0015631}
    for ij, v in expect_self.items():
        assert S[ij] == pytest.approx(v, abs=1e-7), ij


# ---------------------------------------------------------------------------
# Invariances
# ---------------------------------------------------------------------------

def test_splitting_parameter_invariance_sheared_nonsquare_offaxis():
    hx, hy = 9.0, 7.5
    pos = np.array([[0.3, 0.2], [2.6, 1.3], [5.1, 5.9], [7.7, 3.1]])
    kw = dict(strain=0.37, z_cell=10 * hy, tol=1e-13)
    base = far_field.XI_CELL_FACTOR / math.sqrt(hx * hy)
    Ms = [mobility(pos, (hx, hy), xi=f * base, **kw) for f in (0.6, 1.0, 1.6)]
    for M in Ms[1:]:
        diff = np.abs(M - Ms[0])
        assert np.all(diff <= 1e-9 * np.maximum(np.abs(Ms[0]), 1e-2)), diff.max()


@pytest.mark.parametrize("n", [16, 25, 64])
def test_scene_splitting_bounds_keep_the_matrix_to_tol_and_beyond_them_it_does_not(n):
    """The scene's bounds on the split (``XI_CELL_FACTOR_MIN`` on lambda h, ``XI_MAX`` on
    lambda): at both the dense monolayer at phi_a = 0.74 (square lattice, jittered, sheared,
    the paper's z-cell) gives the default split's matrix to the scene tolerance 1e-10 per
    entry (an invariance: lambda only moves work between the real and reciprocal sums); at
    twice XI_MAX the cutoffs of ``ewald_parameters`` no longer hold it, whatever the cell,
    which is why the scene refuses it."""
    h = math.sqrt(n * math.pi / 0.74)
    m = math.isqrt(n)
    rng = np.random.default_rng(7)
    g = (np.arange(m) + 0.5) * h / m
    pos = np.column_stack([np.tile(g, m), np.repeat(g, m)]) + rng.uniform(-0.02, 0.02, (n, 2))
    kw = dict(strain=0.3, z_cell=100 * h, tol=1e-10)
    base = mobility(pos, (h, h), **kw)
    for lam in (far_field.XI_CELL_FACTOR_MIN / h, far_field.XI_MAX):
        err = np.abs(mobility(pos, (h, h), xi=lam, **kw) - base).max()
        assert 0 < err < 1e-10, (lam, err)
    err = np.abs(mobility(pos, (h, h), xi=2 * far_field.XI_MAX, **kw) - base).max()
    assert err > 1e-10, err


def test_tolerance_controls_truncation():
    hx, hy = 9.0, 7.5
    pos = np.array([[0.3, 0.2], [2.6, 1.3], [5.1, 5.9]])
    ref = mobility(pos, (hx, hy), strain=0.2, z_cell=75.0, tol=1e-14)
    for tol in (1e-6, 1e-8, 1e-10):
        err = np.abs(mobility(pos, (hx, hy), strain=0.2, z_cell=75.0, tol=tol) - ref).max()
        assert err < tol


def relax_overlaps(pos, hx, hy, delta, rmin=2.02, iters=5000):
    """Push overlapping pairs apart (Lees–Edwards minimum image) until r > rmin."""
    pos = pos.copy()
    for _ in range(iters):
        d = pos[None] - pos[:, None]  # d[i, j] = x_j − x_i
        ny = np.round(d[..., 1] / hy)
        d[..., 1] -= ny * hy
        d[..., 0] -= ny * delta
        d[..., 0] -= np.round(d[..., 0] / hx) * hx
        r = np.hypot(d[..., 0], d[..., 1])
        np.fill_diagonal(r, np.inf)
        if r.min() > rmin:
            return pos
        push = np.where(r < rmin, (rmin - r) / 2 + 1e-3, 0.0) / r
        pos -= np.einsum("ij,ijk->ik", push, d)
    raise RuntimeError("could not remove overlaps")


def test_symmetric_and_positive_definite_random_dense():
    rng = np.random.default_rng(11)
    for phi, jitter in ((0.78, 0.3), (0.6, 0.6), (0.4, 1.0)):
        pos0, (hx, hy) = hex_configuration(phi, 4, 4, jitter, rng)
        for _ in range(2):
            strain = rng.uniform(-3, 3)
            delta = far_field.lees_edwards_offset(strain, hx, hy)
            assert -hx / 2 <= delta < hx / 2
            pos = relax_overlaps(pos0, hx, hy, delta)
            assert min_distance(pos, hx, hy, delta) > 2.0
            M = mobility(pos, (hx, hy), strain=strain, z_cell=20 * hy)
            np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-13)
            assert np.linalg.eigvalsh(M).min() > 0.0


def test_offset_and_offset_plus_minus_h_give_same_matrix():
    hx, hy = 8.0, 6.0
    pos = np.array([[0.5, 0.4], [3.1, 2.0], [6.0, 5.1]])
    lam, rc, kc = far_field.ewald_parameters(hx, hy, 1e-12, None)
    ref = far_field._mobility_offset(pos, hx, hy, 1.7, 60.0, lam, rc, kc, False)
    for d in (1.7 + hx, 1.7 - hx, 1.7 + 2 * hx):
        M = far_field._mobility_offset(pos, hx, hy, d, 60.0, lam, rc, kc, False)
        np.testing.assert_allclose(M, ref, rtol=0, atol=1e-11)


def test_relabelling_and_translation_invariance():
    rng = np.random.default_rng(3)
    pos, (hx, hy) = hex_configuration(0.5, 3, 2, 0.3, rng)
    kw = dict(strain=0.8, z_cell=10 * hy)
    M = mobility(pos, (hx, hy), **kw)
    perm = rng.permutation(len(pos))
    idx = (6 * perm[:, None] + np.arange(6)).ravel()
    Mp = mobility(pos[perm], (hx, hy), **kw)
    np.testing.assert_allclose(Mp, M[np.ix_(idx, idx)], atol=1e-12)
    Mt = mobility(pos + np.array([3.3, -7.9]), (hx, hy), **kw)
    np.testing.assert_allclose(Mt, M, atol=1e-11)
    # moving one particle by a sheared lattice vector (δ, h_y) changes nothing
    delta = far_field.lees_edwards_offset(0.8, hx, hy)
    shifted = pos.copy()
    shifted[1] += np.array([delta + hx, hy])
    np.testing.assert_allclose(mobility(shifted, (hx, hy), **kw), M, atol=1e-11)


def test_zero_sum_forces_independent_of_z_cell():
    rng = np.random.default_rng(8)
    pos, (hx, hy) = hex_configuration(0.7, 3, 2, 0.1, rng)
    P = zero_sum_force_projector(len(pos))
    Ms = [mobility(pos, (hx, hy), strain=0.3, z_cell=f * hy) for f in (50, 100, 200)]
    for M in Ms[1:]:
        np.testing.assert_allclose(M @ P, Ms[0] @ P, rtol=0, atol=1e-9)
    # the full matrix does feel z_cell, through the mean-field constant of a_xx
    K = [M[0, 0] for M in Ms]
    assert K[1] - K[0] == pytest.approx(np.pi / 2 * 50 * hy / (hx * hy), rel=1e-3)


def test_free_space_limit_two_spheres():
    """h → ∞: the periodic pair reproduces docs/theory.md §4.2 (via the independent operators)."""
    L = 2000.0
    for r, th in ((2.5, 0.3), (4.0, 2.0), (7.0, -1.1)):
        pos = np.array([[0.0, 0.0], [r * math.cos(th), r * math.sin(th)]])
        M = mobility(pos, (L, L), z_cell=L)
        rv = -np.array([[pos[1, 0], pos[1, 1], 0.0]])
        free_pair = _real_blocks("free", 0.0, rv)
        free_pair_rev = _real_blocks("free", 0.0, -rv)
        blocks = {(0, 1): free_pair[0], (1, 0): free_pair_rev[0]}
        lower = np.zeros((11, 11), dtype=bool)
        lower[3:6, 0:3] = lower[6:11, 0:3] = lower[6:11, 3:6] = True
        pair = np.where(lower, blocks[(1, 0)].T, blocks[(0, 1)])[np.ix_(_EVEN, _EVEN)]
        self_free = np.diag([1.0, 1.0, 0.75, 0.9, 0.9, 0.9])
        # periodic corrections cancel in the difference up to O(r²/L³)
        np.testing.assert_allclose(M[0:6, 6:12] - M[0:6, 0:6], pair - self_free, atol=1e-8)
        # and are O(1/L) in the blocks themselves (Hasimoto: 2.84/L)
        np.testing.assert_allclose(M[0:6, 6:12], pair, atol=3.0 / L)


# ---------------------------------------------------------------------------
# Paper scheme, resistance, input checking
# ---------------------------------------------------------------------------

def test_paper_scheme_equals_converged_when_real_space_fits_in_5x5():
    pos = square_lattice(5, R0_PAPER) + 0.1 * np.sin(np.arange(50)).reshape(25, 2)
    cell = (H_PAPER, H_PAPER)
    conv = mobility(pos, cell, strain=0.1, z_cell=10 * H_PAPER)
    # r_c = s/λ below one cell length: the 5 × 5 image block holds every term
    lam_big = 7.0 / H_PAPER
    paper = mobility(pos, cell, strain=0.1, z_cell=10 * H_PAPER, scheme="paper", xi=lam_big)
    np.testing.assert_allclose(paper, conv, atol=1e-9)
    # a small λ needs images beyond the 5 × 5 block: truncation shows
    lam_small = 1.0 / H_PAPER
    paper_small = mobility(pos, cell, strain=0.1, z_cell=10 * H_PAPER, scheme="paper", xi=lam_small)
    assert np.abs(paper_small - conv).max() > 1e-6


def test_resistance_is_inverse_and_spd():
    rng = np.random.default_rng(2)
    pos, (hx, hy) = hex_configuration(0.74, 3, 2, 0.05, rng)
    M = mobility(pos, (hx, hy), strain=0.4)
    R = resistance(pos, (hx, hy), strain=0.4)
    np.testing.assert_allclose(R @ M, np.eye(M.shape[0]), atol=1e-8)
    np.testing.assert_allclose(R, R.T, atol=0)
    assert np.linalg.eigvalsh(R).min() > 0
    # C-ordered (the engine's kernels are compiled for it), and its lower triangle is the
    # LAPACK inverse's own: dpotri of the Cholesky factor, read independently here
    assert R.flags.c_contiguous
    chol, _ = scipy.linalg.lapack.dpotrf(M, lower=True)
    inv, _ = scipy.linalg.lapack.dpotri(chol, lower=True)
    np.testing.assert_array_equal(np.tril(R), np.tril(inv))


def test_resistance_rejects_non_positive_definite_mobility():
    pos = np.array([[0.0, 0.0], [0.6, 0.0]])  # deeply overlapping: RPY far form is indefinite
    with pytest.raises(ValueError, match="positive definite"):
        resistance(pos, (10.0, 10.0), z_cell=100.0)


def test_kinematic_resistance_blocks_are_those_of_the_inverse():
    """The factored far field's R_VV, R_VE.E and stresslets are those of (M∞)⁻¹, the inverse here
    by numpy's LU (another route than the Cholesky of the package), and its matrix() is R∞."""
    rng = np.random.default_rng(3)
    pos, (hx, hy) = hex_configuration(0.74, 3, 3, 0.05, rng)  # 9 spheres, 6N = 54
    n = len(pos)
    M = mobility(pos, (hx, hy), strain=0.7)
    inv = np.linalg.inv(M)
    kin = (6 * np.arange(n)[:, None] + np.arange(3)).ravel()  # U_x, U_y, Ω_z of each sphere
    e2 = 6 * np.arange(n) + 4
    K = far_field.kinematic_resistance(pos, (hx, hy), strain=0.7)
    scale = np.abs(inv).max()
    np.testing.assert_allclose(K.rvv, inv[np.ix_(kin, kin)], rtol=0, atol=1e-11 * scale)
    np.testing.assert_allclose(K.rhs, inv[np.ix_(kin, e2)].sum(axis=1) / math.sqrt(2), rtol=0,
                               atol=1e-11 * scale)
    np.testing.assert_array_equal(K.rvv, K.rvv.T)
    assert K.rvv.flags.f_contiguous and K.n_full == 0
    # the far field's stresslets by one solve: system.stresslets_nb on the explicit inverse
    from sdrepro.hydro.system import stresslets_nb

    v = np.random.default_rng(6).normal(size=3 * n)
    ref = np.empty((n, 3))
    stresslets_nb(np.ascontiguousarray(inv), v, ref)
    np.testing.assert_allclose(K.stresslets(v), ref, rtol=0, atol=1e-11 * scale * np.abs(v).max())
    assert K.n_full == 0
    R = K.matrix()
    assert K.matrix() is R and K.n_full == 1  # formed once
    np.testing.assert_allclose(R, resistance(pos, (hx, hy), strain=0.7), rtol=0, atol=1e-11 * scale)


def test_kinematic_resistance_rejects_non_positive_definite_mobility():
    pos = np.array([[0.0, 0.0], [0.6, 0.0]])
    with pytest.raises(ValueError, match="positive definite"):
        far_field.kinematic_resistance(pos, (10.0, 10.0), z_cell=100.0)


def test_parallel_real_space_sum_is_bitwise_the_serial_one():
    """Both triangles, odd and even N, the converged and the paper's image sets."""
    rng = np.random.default_rng(4)
    for nx, ny in ((3, 3), (4, 2)):
        pos, (hx, hy) = hex_configuration(0.74, nx, ny, 0.1, rng)
        lam, rc, _ = far_field.ewald_parameters(hx, hy, 1e-8, None)
        c, p = ewald_sums.erfc_iterate_coefficients(lam)
        for paper in (False, True):
            out = []
            for fn in (ewald_sums.real_space_sum, ewald_sums.real_space_sum_parallel):
                m = np.zeros((6 * len(pos), 6 * len(pos)))
                fn(pos, hx, hy, 0.3, 50.0, lam, rc, c, p, paper, 2, m)
                out.append(m)
            assert np.abs(out[0]).max() > 0
            np.testing.assert_array_equal(out[0], out[1])


@pytest.mark.parametrize("kwargs, match", [
    (dict(positions=np.zeros((2, 3)) + [0, 0, 1.0]), "positions\\[:, 2\\]"),
    (dict(positions=np.zeros((2, 4))), "positions must have shape"),
    (dict(cell=(10.0, -1.0)), "cell"),
    (dict(z_cell=-5.0), "z_cell"),
    (dict(tol=0.5), "tol"),
    (dict(xi=0.0), "xi"),
    (dict(scheme="direct"), "scheme"),
    (dict(positions=np.array([[0.0, 0.0], [10.0, 0.0]])), "coincide"),
    (dict(strain=float("nan")), "strain"),
])
def test_bad_input_raises_value_error(kwargs, match):
    args = dict(positions=np.array([[0.0, 0.0], [3.0, 1.0]]), cell=(10.0, 10.0))
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        mobility(**args)


# ---------------------------------------------------------------------------
# Acceptance: agreement with the independent Ewald implementation
# ---------------------------------------------------------------------------

def _compare_with_reference(pos, hx, hy, strain, zc, lam_ref, tol=1e-8):
    """Package vs reference, even sector, on loads with zero total force."""
    delta = far_field.lees_edwards_offset(strain, hx, hy)
    M = mobility(pos, (hx, hy), strain=strain, z_cell=zc)
    n = len(pos)
    blocks = reference_mobility_11(pos, hx, hy, delta, zc, lam_ref)
    # the reference couples no even to odd components for in-plane centres (docs/theory.md §3)
    odd = [i for i in range(11) if i not in _EVEN]
    assert max(np.abs(b[np.ix_(_EVEN, odd)]).max() for b in blocks.values()) < 1e-12
    Mref = even_sector(blocks, n)
    P = zero_sum_force_projector(n)
    np.testing.assert_allclose(M @ P, Mref @ P, rtol=0, atol=tol)
    return M, Mref


def test_independent_reference_pair_in_paper_cell():
    pos = np.array([[1.0, 2.0], [3.3, 3.1]])
    _compare_with_reference(pos, H_PAPER, H_PAPER, 0.0, 100 * H_PAPER, lam_ref=1.4 / H_PAPER)


def test_independent_reference_sheared_cell():
    pos = np.array([[0.4, 0.3], [2.9, 1.2], [5.0, 6.1]])
    _compare_with_reference(pos, 8.5, 7.0, 0.63, 10 * 7.0, lam_ref=1.6 / math.sqrt(8.5 * 7.0))


def test_independent_reference_paper_lattice_selected_blocks():
    """Fast subset of the N = 25 lattice check: a few full blocks M^{αβ} (same k = 0 treatment)."""
    pos = square_lattice(5, R0_PAPER)
    M = mobility(pos, (H_PAPER, H_PAPER))
    pairs = [(0, 0), (1, 0), (0, 6), (24, 3)]
    ref = reference_mobility_11(pos, H_PAPER, H_PAPER, 0.0, 100 * H_PAPER, 1.4 / H_PAPER, pairs=pairs)
    for (a, b), blk in ref.items():
        np.testing.assert_allclose(M[6 * a:6 * a + 6, 6 * b:6 * b + 6], blk[np.ix_(_EVEN, _EVEN)],
                                   rtol=0, atol=1e-9)


@pytest.mark.slow
def test_independent_reference_25_particle_square_lattice():
    """Paper cell N = 25 (h = 10.3022, z_cell = 100h), square lattice of spacing R0 = 2.0604.

    5 R0 = 10.302 ≠ h, so the lattice is not exactly commensurate with the cell and
    all 625 ordered pairs are computed by the reference.
    """
    pos = square_lattice(5, R0_PAPER)
    _compare_with_reference(pos, H_PAPER, H_PAPER, 0.0, 100 * H_PAPER, lam_ref=1.4 / H_PAPER)
