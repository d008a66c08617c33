"""Tests for sdrepro.hydro.pair_blocks: the in-plane lift of the 11 scalars.

Independent reference: a full 3D Cartesian construction of the two-sphere
grand resistance written here from the tensor forms of Kim & Karrila §11.3 /
Jeffrey & Onishi (1984) eq. (1.6) as quoted in docs/theory.md §1.3, using ONE
unit vector d (sphere 1 → 2) for all four blocks and the λ = 1 symmetry
relations (even functions X_22 = X_11, X_21 = X_12; odd Y^B, X^G, Y^G change
sign; Y^H_21 = Y^H_12 with no sign), projected on the orthonormal basis of
docs/theory.md §1.6. The package instead uses the 2D formulas of §3 and the
"d → −d" equal-sphere rule, so agreement checks both.
"""

import math

import numpy as np
import pytest

from conftest import traceless_basis5
from sdrepro.hydro.pair_correction import ISOLATED_SCALARS11
from sdrepro.hydro.pair_blocks import (
    KK_TO_SD,
    SD_UNIT_FACTORS,
    add_pair_blocks_nb,
    pair_resistance_blocks,
)

EVEN = [0, 1, 5, 6, 7, 8]  # U_x, U_y, Omega_z, E1, E2, E3 in the 11-vector (U3, Omega3, E5)
ODD_SIGN = {"YB": -1.0, "XG": -1.0, "YG": -1.0}  # lambda = 1 relations for 21 / 22
SD_FACTOR = {"A": 1.0, "B": 2 / 3, "C": 4 / 3, "G": 2 / 3, "H": 4 / 3, "M": 10 / 9}
NAMES = ("XA", "YA", "YB", "XC", "YC", "XG", "YG", "YH", "XM", "YM", "ZM")


E5 = traceless_basis5()
EPS = np.zeros((3, 3, 3))
EPS[0, 1, 2] = EPS[1, 2, 0] = EPS[2, 0, 1] = 1
EPS[0, 2, 1] = EPS[2, 1, 0] = EPS[1, 0, 2] = -1
I3 = np.eye(3)


def tensors(sc, d):
    """K&K tensors (SD-scaled) for a dict of letter -> value and 3D unit d."""
    f = {k: sc[k] * SD_FACTOR[k[1]] for k in sc}
    dd = np.outer(d, d)
    A = f["XA"] * dd + f["YA"] * (I3 - dd)
    B = f["YB"] * np.einsum("ijk,k->ij", EPS, d)
    C = f["XC"] * dd + f["YC"] * (I3 - dd)
    G = np.zeros((3, 3, 3))
    H = np.zeros((3, 3, 3))
    M = np.zeros((3, 3, 3, 3))
    for i in range(3):
        for j in range(3):
            for k in range(3):
                G[i, j, k] = f["XG"] * (d[i] * d[j] - I3[i, j] / 3) * d[k] + f["YG"] * (
                    d[i] * I3[j, k] + d[j] * I3[i, k] - 2 * d[i] * d[j] * d[k]
                )
                H[i, j, k] = f["YH"] * sum(
                    EPS[i, k, l] * d[l] * d[j] + EPS[j, k, l] * d[l] * d[i] for l in range(3)
                )
                for l in range(3):
                    d0 = 1.5 * (d[i] * d[j] - I3[i, j] / 3) * (d[k] * d[l] - I3[k, l] / 3)
                    d1 = 0.5 * (
                        d[i] * I3[j, l] * d[k] + d[j] * I3[i, l] * d[k] + d[i] * I3[j, k] * d[l]
                        + d[j] * I3[i, k] * d[l] - 4 * d[i] * d[j] * d[k] * d[l]
                    )
                    d2 = 0.5 * (
                        I3[i, k] * I3[j, l] + I3[j, k] * I3[i, l] - I3[i, j] * I3[k, l]
                        + d[i] * d[j] * I3[k, l] + I3[i, j] * d[k] * d[l]
                        - d[i] * I3[j, l] * d[k] - d[j] * I3[i, l] * d[k]
                        - d[i] * I3[j, k] * d[l] - d[j] * I3[i, k] * d[l]
                        + d[i] * d[j] * d[k] * d[l]
                    )
                    M[i, j, k, l] = f["XM"] * d0 + f["YM"] * d1 + f["ZM"] * d2
    return A, B, C, G, H, M


def grand_3d(s11, s12, d2):
    """22 x 22 grand resistance (rows F,T,S5 / cols U,Omega,E5 per sphere), K&K same-d form."""
    d = np.array([d2[0], d2[1], 0.0])
    base = {"11": dict(zip(NAMES, s11)), "12": dict(zip(NAMES, s12))}
    funcs = {}
    for ab in ("11", "12", "21", "22"):
        src = base["11"] if ab in ("11", "22") else base["12"]
        flip = ab in ("21", "22")
        funcs[ab] = {k: (ODD_SIGN.get(k, 1.0) if flip else 1.0) * v for k, v in src.items()}
    T = {ab: tensors(funcs[ab], d) for ab in funcs}
    R = np.zeros((22, 22))
    for a in range(2):
        for b in range(2):
            ab, ba = f"{a + 1}{b + 1}", f"{b + 1}{a + 1}"
            A, B, C, G, H, M = T[ab]
            _, Bt, _, Gt, Ht, _ = T[ba]
            blk = np.zeros((11, 11))
            blk[0:3, 0:3] = A
            blk[3:6, 0:3] = B
            blk[3:6, 3:6] = C
            blk[6:, 0:3] = np.einsum("aij,ijk->ak", E5, G)
            blk[6:, 3:6] = np.einsum("aij,ijk->ak", E5, H)
            blk[6:, 6:] = np.einsum("aij,ijkl,bkl->ab", E5, M, E5)
            blk[0:3, 3:6] = Bt.T  # Btilde^{ab}_{ij} = B^{ba}_{ji}
            blk[0:3, 6:] = np.einsum("bjk,jki->ib", E5, Gt)  # Gtilde^{ab}_{i,jk} = G^{ba}_{jk,i}
            blk[3:6, 6:] = np.einsum("bjk,jki->ib", E5, Ht)
            R[11 * a:11 * a + 11, 11 * b:11 * b + 11] = blk
    return R


def even_sector(R22):
    idx = EVEN + [11 + k for k in EVEN]
    return R22[np.ix_(idx, idx)]


def blocks12(s11, s12, d):
    R11, R12, R21, R22 = pair_resistance_blocks(s11, s12, d)
    return np.block([[R11, R12], [R21, R22]])


@pytest.fixture
def random_scalars():
    rng = np.random.default_rng(12345)
    return rng.normal(size=11), rng.normal(size=11)


@pytest.mark.parametrize("theta", [0.0, 0.3, 1.2, math.pi / 2, 2.5, -2.0], ids=lambda t: f"th={t:.2f}")
def test_matches_full_3d_contraction(random_scalars, theta):
    s11, s12 = random_scalars
    d = np.array([math.cos(theta), math.sin(theta)])
    ref = even_sector(grand_3d(s11, s12, d))
    got = blocks12(s11, s12, d)
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13)


def test_3d_reference_has_no_even_odd_coupling(random_scalars):
    """Parity (docs/theory.md §3): the in-plane reduction drops nothing."""
    s11, s12 = random_scalars
    R = grand_3d(s11, s12, np.array([math.cos(0.7), math.sin(0.7)]))
    even = EVEN + [11 + k for k in EVEN]
    odd = [k for k in range(22) if k not in even]
    assert np.max(np.abs(R[np.ix_(even, odd)])) < 1e-14


@pytest.mark.parametrize("theta", [0.1, 1.9, -0.8])
def test_pair_matrix_symmetric(random_scalars, theta):
    s11, s12 = random_scalars
    M = blocks12(s11, s12, np.array([math.cos(theta), math.sin(theta)]))
    np.testing.assert_allclose(M, M.T, atol=1e-14)


def test_single_sphere_diagonal():
    R11, _, _, R22 = pair_resistance_blocks(ISOLATED_SCALARS11, np.zeros(11), np.array([0.6, 0.8]))
    expect = np.diag([1.0, 1.0, 4 / 3, 10 / 9, 10 / 9, 10 / 9])
    np.testing.assert_allclose(R11, expect, atol=1e-15)
    np.testing.assert_allclose(R22, expect, atol=1e-15)


def test_relabelling_swaps_blocks(random_scalars):
    """Pair (1,2) with d equals pair (2,1) with -d, blocks swapped."""
    s11, s12 = random_scalars
    d = np.array([math.cos(0.4), math.sin(0.4)])
    a = pair_resistance_blocks(s11, s12, d)
    b = pair_resistance_blocks(s11, s12, -d)
    np.testing.assert_allclose(a[0], b[3], atol=1e-15)
    np.testing.assert_allclose(a[1], b[2], atol=1e-15)


def test_dense_adder_places_blocks(random_scalars):
    s11, s12 = random_scalars
    d = np.array([0.28, -0.96])
    M = np.zeros((18, 18))
    add_pair_blocks_nb(M, 2, 0, s11, s12, d, KK_TO_SD)
    R11, R12, R21, R22 = pair_resistance_blocks(s11, s12, d)
    np.testing.assert_allclose(M[12:18, 12:18], R11, atol=0)
    np.testing.assert_allclose(M[0:6, 0:6], R22, atol=0)
    np.testing.assert_allclose(M[12:18, 0:6], R12, atol=0)
    np.testing.assert_allclose(M[0:6, 12:18], R21, atol=0)
    assert np.all(M[6:12] == 0) and np.all(M[:, 6:12] == 0)


def test_sd_unit_factors_skip_conversion(random_scalars):
    s11, s12 = random_scalars
    d = np.array([1.0, 0.0])
    kk = pair_resistance_blocks(s11, s12, d)
    sd = pair_resistance_blocks(s11 * np.repeat(KK_TO_SD, [2, 1, 2, 2, 1, 3]),
                                s12 * np.repeat(KK_TO_SD, [2, 1, 2, 2, 1, 3]), d, SD_UNIT_FACTORS)
    for a, b in zip(kk, sd):
        np.testing.assert_allclose(a, b, atol=1e-14)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(scalars11=np.zeros(10), scalars12=np.zeros(11), d=[1, 0]), "scalars11"),
        (dict(scalars11=np.zeros(11), scalars12=np.full(11, np.nan), d=[1, 0]), "scalars12"),
        (dict(scalars11=np.zeros(11), scalars12=np.zeros(11), d=[0, 0]), "d must be non-zero"),
        (dict(scalars11=np.zeros(11), scalars12=np.zeros(11), d=[1, 0, 0]), "d must be"),
    ],
)
def test_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        pair_resistance_blocks(**kwargs)
