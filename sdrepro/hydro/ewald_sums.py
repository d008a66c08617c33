"""Numba kernels of the Ewald-summed FTS far-field mobility (private).

Everything here is in SD units (docs/theory.md §1.1, a = 1): velocities by
γ̇a, rates by γ̇, forces by 6πηa²γ̇, torques and stresslets by 6πηa³γ̇, so a
mobility entry is in units of 1/(6πηa^n). Even sector of the monolayer,
per particle rows ``(U_x, U_y, Ω_z, E1, E2, E3)`` and columns
``(F_x, F_y, T_z, S1, S2, S3)``, orthonormal traceless basis of
docs/theory.md §1.6. The public wrapper, with all checking, is
:func:`sdrepro.hydro.far_field.mobility`.

Derivation (docs/theory.md §4.1, §4.3; re-derived for this module). Every block
is an operator of §4.1 applied to the Oseen tensor J[f] = (δ∇² − ∇∇) f with
f = r. For any radial f write F_0 = f, F_{k+1} = r⁻¹ dF_k/dr, g = ∇²f and
q = ∇⁴f, with iterates G_k, Q_k; then G_k = (2k + 3) F_{k+1} + r² F_{k+2}
(same for Q from G). Contracting the derivative tensors (sums over pairings)
with the loads gives, with r = |x_α − x_β| and the tensor forms of
docs/theory.md §4.2 (d from receiver α to source β):

* y^a = ¾[g − F1 + (q − G1)/3],  x^a = y^a − ¾ r² (F2 + G2/3)
* y^b = ⅜ r G1
* y^c = −(3/16)(q − G1),  x^c = y^c + (3/16) r² G2
* y^g = −⅜ r A1,  x^g = 2 y^g + ¾ r³ A3,
  A1 = G1 − 2F2 + (4/15)(Q1 − 2G2),  A3 = F3 + (4/15) G3
* y^h = −(3/16) r² G2
* z^m = −¾ B1,  y^m = z^m − ⅜ r² B2,  x^m = z^m + ⅔[¾ r⁴ B4 + 2(y^m − z^m)],
  B1 = G1 − 2F2 + (Q1 − 2G2)/5,  B2 = G2 − 4F3 + (Q2 − 4G3)/5,
  B4 = F4 + G4/5.

With f = r these reproduce every entry of the table in docs/theory.md §4.2
(checked in tests/test_far_field.py). The Ewald real-space kernel is the same
map with f = r·erfc(λr), whose iterates are
F_k = c_k erfc(λr) r^{1−2k} + e^{−λ²r²} Σ_j p_{kj} r^{−2j} (coefficients from
:func:`erfc_iterate_coefficients`). The Faxén Laplacians of U ← T and Ω ← S
vanish in free space and are left out of both the real and the reciprocal sum
(docs/theory.md §4.3).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from sdrepro.box import minimum_image_nb
from sdrepro.hydro.pair_blocks import pair_block_nb

_SQ2 = math.sqrt(2.0)
_SQ6 = math.sqrt(6.0)
_SQPI = math.sqrt(math.pi)

#: Highest iterate F_k needed (m with its Laplacian term needs 6 derivatives).
KMAX = 6


def erfc_iterate_coefficients(lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients of the iterates F_k of f(r) = r·erfc(λr), k = 0…6.

    F_k(r) = c[k] erfc(λr) r^{1−2k} + exp(−λ²r²) Σ_{j<k} p[k, j] r^{−2j}, from
    F_{k+1} = r⁻¹ dF_k/dr applied term by term.

    Args:
        lam: splitting parameter λ [1/a].

    Returns:
        ``(c, p)`` with shapes ``(7,)`` and ``(7, 7)``.
    """
    c = np.zeros(KMAX + 1)
    p = np.zeros((KMAX + 1, KMAX + 1))
    c[0] = 1.0
    for k in range(KMAX):
        c[k + 1] = (1.0 - 2.0 * k) * c[k]
        p[k + 1, k] += -(2.0 * lam / _SQPI) * c[k]
        for j in range(k):
            p[k + 1, j] += -2.0 * lam * lam * p[k, j]
            p[k + 1, j + 1] += -2.0 * j * p[k, j]
    return c, p


@njit(cache=True)
def scalars_from_iterates(r, F, out):
    """The eleven mobility scalars of one pair from the iterates F_1…F_6.

    Args:
        r: centre distance [a].
        F: ``(7,)`` iterates F_0…F_6 of the radial generator f (F_0 unused).
        out: ``(11,)`` written in the order
            ``(x^a, y^a, y^b, x^c, y^c, x^g, y^g, y^h, x^m, y^m, z^m)``, SD units.
    """
    r2 = r * r
    g = 3.0 * F[1] + r2 * F[2]
    G1 = 5.0 * F[2] + r2 * F[3]
    G2 = 7.0 * F[3] + r2 * F[4]
    G3 = 9.0 * F[4] + r2 * F[5]
    G4 = 11.0 * F[5] + r2 * F[6]
    q = 3.0 * G1 + r2 * G2
    Q1 = 5.0 * G2 + r2 * G3
    Q2 = 7.0 * G3 + r2 * G4
    ya = 0.75 * (g - F[1] + (q - G1) / 3.0)
    xa = ya - 0.75 * r2 * (F[2] + G2 / 3.0)
    yb = 0.375 * r * G1
    yc = -0.1875 * (q - G1)
    xc = yc + 0.1875 * r2 * G2
    A1 = G1 - 2.0 * F[2] + (4.0 / 15.0) * (Q1 - 2.0 * G2)
    A3 = F[3] + (4.0 / 15.0) * G3
    yg = -0.375 * r * A1
    xg = 2.0 * yg + 0.75 * r2 * r * A3
    yh = -0.1875 * r2 * G2
    B1 = G1 - 2.0 * F[2] + (Q1 - 2.0 * G2) / 5.0
    B2 = G2 - 4.0 * F[3] + (Q2 - 4.0 * G3) / 5.0
    B4 = F[4] + G4 / 5.0
    zm = -0.75 * B1
    ym = zm - 0.375 * r2 * B2
    xm = zm + (2.0 / 3.0) * (0.75 * r2 * r2 * B4 + 2.0 * (ym - zm))
    out[0] = xa
    out[1] = ya
    out[2] = yb
    out[3] = xc
    out[4] = yc
    out[5] = xg
    out[6] = yg
    out[7] = yh
    out[8] = xm
    out[9] = ym
    out[10] = zm


@njit(cache=True)
def free_iterates(r, F):
    """Iterates of f = r (free space): F_k = (−1)^{k−1}(2k−3)!! r^{1−2k}."""
    F[0] = r
    ck = 1.0
    for k in range(1, KMAX + 1):
        ck = ck * (3.0 - 2.0 * k)  # c_k = (1 - 2(k-1)) c_{k-1}
        F[k] = ck * r ** (1 - 2 * k)


@njit(cache=True)
def erfc_iterates(r, lam, c, p, F):
    """Iterates of f = r·erfc(λr) at distance r (see erfc_iterate_coefficients)."""
    ec = math.erfc(lam * r)
    ex = math.exp(-lam * lam * r * r)
    ir2 = 1.0 / (r * r)
    F[0] = r * ec
    for k in range(1, KMAX + 1):
        acc = 0.0
        pw = 1.0
        for j in range(k):
            acc += p[k, j] * pw
            pw *= ir2
        F[k] = c[k] * ec * r ** (1 - 2 * k) + ex * acc


@njit(cache=True)
def _project(exx, eyy, ezz, exy, out, row0, col):
    """Components on e1, e2, e3 of a symmetric tensor (docs/theory.md §1.6)."""
    out[row0, col] += (exx - eyy) / _SQ2
    out[row0 + 1, col] += _SQ2 * exy
    out[row0 + 2, col] += (exx + eyy - 2.0 * ezz) / _SQ6


@njit(cache=True)
def _stresslet_basis(b):
    """Components (xx, yy, zz, xy) of the even-sector basis tensor e1, e2, e3 (b = 0, 1, 2;
    docs/theory.md §1.6): e1 = (xx - yy)/sqrt2, e2 = (xy + yx)/sqrt2, e3 = (xx + yy - 2 zz)/sqrt6."""
    if b == 0:
        return 1.0 / _SQ2, -1.0 / _SQ2, 0.0, 0.0
    if b == 1:
        return 0.0, 0.0, 0.0, 1.0 / _SQ2
    return 1.0 / _SQ6, 1.0 / _SQ6, -2.0 / _SQ6, 0.0


@njit(cache=True)
def add_block_3d(s, dx, dy, dz, out):
    """Add the even-sector 6 × 6 block of one receiver–source pair, any 3D d.

    Applies the tensor forms of docs/theory.md §4.2 (operator form, equivalent
    to §1.3) to each even load and keeps the even responses. Used for images
    that are out of the z = 0 plane (z images closer than the real-space
    cutoff); the in-plane case uses the 2D lift of
    :func:`sdrepro.hydro.pair_blocks.pair_block_nb`, to which this reduces
    for dz = 0.

    Args:
        s: ``(11,)`` SD-unit scalars (order of :func:`scalars_from_iterates`).
        dx, dy, dz: unit vector from receiver to source.
        out: ``(6, 6)`` accumulator (rows U_x,U_y,Ω_z,E1,E2,E3; columns
            F_x,F_y,T_z,S1,S2,S3).
    """
    xa, ya, yb, xc, yc, xg, yg, yh, xm, ym, zm = (
        s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10])
    # forces F = e_x, e_y
    for col in range(2):
        fx = 1.0 if col == 0 else 0.0
        fy = 1.0 - fx
        dF = dx * fx + dy * fy
        out[0, col] += ya * fx + (xa - ya) * dx * dF
        out[1, col] += ya * fy + (xa - ya) * dy * dF
        out[2, col] += yb * (fx * dy - fy * dx)
        exx = xg * (dx * dx - 1.0 / 3.0) * dF + yg * (2.0 * dx * fx - 2.0 * dx * dx * dF)
        eyy = xg * (dy * dy - 1.0 / 3.0) * dF + yg * (2.0 * dy * fy - 2.0 * dy * dy * dF)
        ezz = xg * (dz * dz - 1.0 / 3.0) * dF + yg * (-2.0 * dz * dz * dF)
        exy = xg * dx * dy * dF + yg * (dx * fy + fx * dy - 2.0 * dx * dy * dF)
        _project(exx, eyy, ezz, exy, out, 3, col)
    # torque T = e_z: U = y^b (T × d), Ω = c·T, E = y^h[(T×d)d + d(T×d)]
    wx = -dy
    wy = dx
    out[0, 2] += yb * wx
    out[1, 2] += yb * wy
    out[2, 2] += yc + (xc - yc) * dz * dz
    _project(2.0 * yh * wx * dx, 2.0 * yh * wy * dy, 0.0,
             yh * (wx * dy + dx * wy), out, 3, 2)
    # stresslets S = e_b
    for b in range(3):
        sxx, syy, szz, sxy = _stresslet_basis(b)
        sdx = sxx * dx + sxy * dy
        sdy = sxy * dx + syy * dy
        sdz = szz * dz
        dsd = dx * sdx + dy * sdy + dz * sdz
        col = 3 + b
        out[0, col] += -2.0 * yg * sdx - (xg - 2.0 * yg) * dsd * dx
        out[1, col] += -2.0 * yg * sdy - (xg - 2.0 * yg) * dsd * dy
        out[2, col] += 2.0 * yh * (dx * sdy - dy * sdx)
        u = 1.5 * (xm - zm) * dsd
        v = ym - zm
        exx = zm * sxx + u * (dx * dx - 1.0 / 3.0) + v * (2.0 * dx * sdx - 2.0 * dx * dx * dsd)
        eyy = zm * syy + u * (dy * dy - 1.0 / 3.0) + v * (2.0 * dy * sdy - 2.0 * dy * dy * dsd)
        ezz = zm * szz + u * (dz * dz - 1.0 / 3.0) + v * (2.0 * dz * sdz - 2.0 * dz * dz * dsd)
        exy = zm * sxy + u * dx * dy + v * (dx * sdy + sdx * dy - 2.0 * dx * dy * dsd)
        _project(exx, eyy, ezz, exy, out, 3, col)


@njit(cache=True)
def _add_image(r3x, r3y, r3z, lam, c, p, F, s, ones, blk, acc):
    """Add the real-space block of one image, r3 = x_α − (x_β + n)."""
    r = math.sqrt(r3x * r3x + r3y * r3y + r3z * r3z)
    erfc_iterates(r, lam, c, p, F)
    scalars_from_iterates(r, F, s)
    dx = -r3x / r
    dy = -r3y / r
    if r3z == 0.0:
        pair_block_nb(s, ones, dx, dy, True, blk)
        for a in range(6):
            for b in range(6):
                acc[a, b] += blk[a, b]
    else:
        add_block_3d(s, dx, dy, -r3z / r, acc)


@njit(cache=True)
def real_space_sum(pos, hx, hy, delta, zc, lam, rc, c, p, all_images, nimg, M):
    """Real-space Ewald sum over all pairs, added into ``M`` (6N × 6N).

    Lattice ℓ1 = (hx, 0, 0), ℓ2 = (δ, hy, 0), ℓ3 = (0, 0, zc). For each pair
    α ≤ β the images n of the source with |x_α − x_β − n| < rc are summed
    (n = 0 excluded for α = β); M^{βα} = (M^{αβ})ᵀ.

    Args:
        pos: ``(N, 2)`` in-plane centres [a].
        hx, hy, delta, zc: cell lengths and Lees–Edwards offset [a].
        lam: splitting parameter λ [1/a]; rc: real-space cutoff [a].
        c, p: from :func:`erfc_iterate_coefficients`.
        all_images: if True ignore ``rc`` and sum exactly the images with
            |n_i| ≤ nimg (the paper's scheme), without minimum imaging.
        nimg: image range for ``all_images``.
        M: ``(6N, 6N)`` accumulator.
    """
    n = pos.shape[0]
    F = np.zeros(KMAX + 1)
    s = np.zeros(11)
    ones = np.ones(6)
    blk = np.zeros((6, 6))
    acc = np.zeros((6, 6))
    for al in range(n):
        for be in range(al, n):
            _real_space_pair(pos, al, be, hx, hy, delta, zc, lam, rc, c, p, all_images, nimg,
                             F, s, ones, blk, acc, M)


@njit(cache=True, parallel=True)
def real_space_sum_parallel(pos, hx, hy, delta, zc, lam, rc, c, p, all_images, nimg, M):
    """:func:`real_space_sum` on numba's threads (``NUMBA_NUM_THREADS``), bitwise the same.

    Each pair's block is made by the same :func:`_real_space_pair` in the same order and
    written to its own two blocks of ``M``, so no two threads touch one entry. Rows are
    taken in pairs (α, N − 1 − α) of N + 1 pair blocks together, so the threads' shares of
    the triangle are equal.
    """
    n = pos.shape[0]
    for q in prange((n + 1) // 2):
        F = np.zeros(KMAX + 1)
        s = np.zeros(11)
        ones = np.ones(6)
        blk = np.zeros((6, 6))
        acc = np.zeros((6, 6))
        for be in range(q, n):
            _real_space_pair(pos, q, be, hx, hy, delta, zc, lam, rc, c, p, all_images, nimg,
                             F, s, ones, blk, acc, M)
        al = n - 1 - q
        if al != q:
            for be in range(al, n):
                _real_space_pair(pos, al, be, hx, hy, delta, zc, lam, rc, c, p, all_images, nimg,
                                 F, s, ones, blk, acc, M)


@njit(cache=True)
def _real_space_pair(pos, al, be, hx, hy, delta, zc, lam, rc, c, p, all_images, nimg,
                     F, s, ones, blk, acc, M):
    """The real-space block of the pair α ≤ β (:func:`real_space_sum`), added into its αβ
    and βα blocks of ``M``; F, s, ones, blk, acc are scratch."""
    _real_space_block(pos, al, be, hx, hy, delta, zc, lam, rc, c, p, all_images, nimg, F, s, ones, blk, acc)
    for a in range(6):
        for b in range(6):
            M[6 * al + a, 6 * be + b] += acc[a, b]
            if al != be:
                M[6 * be + b, 6 * al + a] += acc[a, b]


@njit(cache=True)
def _real_space_block(pos, al, be, hx, hy, delta, zc, lam, rc, c, p, all_images, nimg,
                      F, s, ones, blk, acc):
    """``acc`` = the real-space 6 × 6 block αβ: every image of β within rc of α (n = 0
    left out for α = β), or exactly the images |n_i| <= nimg for ``all_images``."""
    for a in range(6):
        for b in range(6):
            acc[a, b] = 0.0
    rx = pos[al, 0] - pos[be, 0]
    ry = pos[al, 1] - pos[be, 1]
    if all_images:
        for i in range(-nimg, nimg + 1):
            for j in range(-nimg, nimg + 1):
                for k in range(-nimg, nimg + 1):
                    if al == be and i == 0 and j == 0 and k == 0:
                        continue
                    _add_image(rx - i * hx - j * delta, ry - j * hy, -k * zc,
                               lam, c, p, F, s, ones, blk, acc)
    else:
        # minimum image first (docs/theory.md §6), then all images in rc
        rx, ry = minimum_image_nb(rx, ry, hx, hy, delta)
        jmax = int(math.ceil(rc / hy)) + 1
        kmax = int(math.floor(rc / zc))
        rc2 = rc * rc
        for k in range(-kmax, kmax + 1):
            rz = -k * zc
            for j in range(-jmax, jmax + 1):
                ryj = ry - j * hy
                if ryj * ryj + rz * rz >= rc2:
                    continue
                rxj = rx - j * delta
                ilo = int(math.ceil((rxj - rc) / hx))
                ihi = int(math.floor((rxj + rc) / hx))
                for i in range(ilo, ihi + 1):
                    rxi = rxj - i * hx
                    r2 = rxi * rxi + ryj * ryj + rz * rz
                    if r2 >= rc2:
                        continue
                    if al == be and i == 0 and j == 0 and k == 0:
                        continue
                    _add_image(rxi, ryj, rz, lam, c, p, F, s, ones, blk, acc)


@njit(cache=True)
def real_space_blocks(pos, ii, jj, hx, hy, delta, zc, lam, rc, c, p, B):
    """``B[m]`` = the real-space block of the pair (ii[m], jj[m]) (:func:`_real_space_block`,
    all images within rc): the sparse form of :func:`real_space_sum` for a pair list that
    holds every pair with an image within rc (block βα = block αβ transposed)."""
    F = np.zeros(KMAX + 1)
    s = np.zeros(11)
    ones = np.ones(6)
    blk = np.zeros((6, 6))
    acc = np.zeros((6, 6))
    for m in range(ii.shape[0]):
        _real_space_block(pos, ii[m], jj[m], hx, hy, delta, zc, lam, rc, c, p, False, 0, F, s, ones, blk, acc)
        for a in range(6):
            for b in range(6):
                B[m, a, b] = acc[a, b]


@njit(cache=True)
def apply_blocks(ii, jj, B, L, out):
    """out += Σ_m (block αβ · L_β and, for α ≠ β, block αβᵀ · L_α) for the pair blocks
    ``B`` of (α, β) = (ii[m], jj[m]); ``L`` and ``out`` are (6N,) particle-major."""
    for m in range(ii.shape[0]):
        al = ii[m]
        be = jj[m]
        for a in range(6):
            acc = 0.0
            for b in range(6):
                acc += B[m, a, b] * L[6 * be + b]
            out[6 * al + a] += acc
        if al != be:
            for b in range(6):
                acc = 0.0
                for a in range(6):
                    acc += B[m, a, b] * L[6 * al + a]
                out[6 * be + b] += acc


@njit(cache=True)
def add_multipliers(kx, ky, kz, lam, w, C, S):
    """Add w × the even-sector Fourier multipliers of one wave vector k.

    docs/theory.md §4.3 (SD units, a = 1), with φ(k) =
    (1 + k²/4λ² + k⁴/8λ⁴) exp(−k²/4λ²):
    â = 6πφ(1 − k²/3)(δ − k̂k̂)/k²; U ← T: 3πφ (T × k)/k² (sine);
    ĉ = (3π/2)φ(δ − k̂k̂); U ← S: 3πφ(1 − 4k²/15)[2Sk − 2k(k·S·k)/k²]/k²
    (sine); Ω ← S: 3πφ k × (Sk)/k²; E ← S:
    3πφ(1 − k²/5)[(Sk)k + k(Sk) − 2kk(k·S·k)/k²]/k², projected on e1…e3.
    The contribution of k to block αβ is ``C cos(k·r) + S sin(k·r)`` with
    r = x_α − x_β (the caller divides by the cell volume); C is symmetric,
    S antisymmetric, and the mirrored entries are filled here.

    Args:
        kx, ky, kz: non-zero wave vector [1/a].
        lam: splitting parameter λ [1/a].
        w: weight (e.g. 1/V, doubled for a ±k pair).
        C, S: ``(6, 6)`` accumulators.
    """
    k2 = kx * kx + ky * ky + kz * kz
    x = k2 / (4.0 * lam * lam)
    phi = w * (1.0 + x + 2.0 * x * x) * math.exp(-x)
    ik2 = 1.0 / k2
    A = 6.0 * math.pi * phi * (1.0 - k2 / 3.0) * ik2
    C[0, 0] += A * (1.0 - kx * kx * ik2)
    C[1, 1] += A * (1.0 - ky * ky * ik2)
    axy = -A * kx * ky * ik2
    C[0, 1] += axy
    C[1, 0] += axy
    Bk = 3.0 * math.pi * phi * ik2
    S[0, 2] += -Bk * ky
    S[1, 2] += Bk * kx
    S[2, 0] += Bk * ky
    S[2, 1] += -Bk * kx
    C[2, 2] += 1.5 * math.pi * phi * (1.0 - kz * kz * ik2)
    G = 3.0 * math.pi * phi * (1.0 - 4.0 * k2 / 15.0) * ik2
    Mk = 3.0 * math.pi * phi * (1.0 - k2 / 5.0) * ik2
    for b in range(3):
        sxx, syy, szz, sxy = _stresslet_basis(b)
        skx = sxx * kx + sxy * ky
        sky = sxy * kx + syy * ky
        skz = szz * kz
        ksk = (kx * skx + ky * sky + kz * skz) * ik2
        col = 3 + b
        ux = G * (2.0 * skx - 2.0 * kx * ksk)
        uy = G * (2.0 * sky - 2.0 * ky * ksk)
        S[0, col] += ux
        S[1, col] += uy
        S[col, 0] -= ux
        S[col, 1] -= uy
        oz = Bk * (kx * sky - ky * skx)
        C[2, col] += oz
        C[col, 2] += oz
        exx = Mk * (2.0 * skx * kx - 2.0 * kx * kx * ksk)
        eyy = Mk * (2.0 * sky * ky - 2.0 * ky * ky * ksk)
        ezz = Mk * (2.0 * skz * kz - 2.0 * kz * kz * ksk)
        exy = Mk * (skx * ky + kx * sky - 2.0 * kx * ky * ksk)
        C[3, col] += (exx - eyy) / _SQ2
        C[4, col] += _SQ2 * exy
        C[5, col] += (exx + eyy - 2.0 * ezz) / _SQ6


@njit(cache=True)
def _add_kz_terms(kx, ky, rem, dk, lam, w, C, S):
    """Add the k_z = ±m dk terms, m = 1 … floor(sqrt(rem)/dk), of one in-plane vector
    (m and −m together, weight 2w; ``rem`` = k_cut² − k_∥²)."""
    mmax = int(math.floor(math.sqrt(rem) / dk))
    for m in range(1, mmax + 1):
        add_multipliers(kx, ky, m * dk, lam, 2.0 * w, C, S)


@njit(cache=True)
def kz_presum_direct(kpar, weight, zc, lam, k_cut, C, S):
    """:func:`kz_presum` term by term: :func:`add_multipliers` at every k_z (the reference the
    moment form is tested against; 3-10x slower)."""
    dk = 2.0 * math.pi / zc
    for q in range(kpar.shape[0]):
        kx = kpar[q, 0]
        ky = kpar[q, 1]
        rem = k_cut * k_cut - kx * kx - ky * ky
        if rem < 0.0:
            continue
        if kx != 0.0 or ky != 0.0:
            add_multipliers(kx, ky, 0.0, lam, weight[q], C[q], S[q])
        _add_kz_terms(kx, ky, rem, dk, lam, weight[q], C[q], S[q])


#: Gauss–Legendre nodes of :func:`kz_presum_integral` (in u = asinh(k_z/|k_∥|)): the
#: integrand is analytic in the strip |Im u| < π/2, so the rule converges geometrically;
#: 40 nodes reach 1e-14 of the sum for |k_∥| >= 0.07/a (a 1600-sphere cell at φ_a = 0.74;
#: tests/test_spectral_ewald.py).
KZ_INTEGRAL_NODES = 40


@njit(cache=True)
def kz_presum_integral(kpar, weight, zc, lam, k_cut, x, w, C, S):
    """:func:`kz_presum` with the k_z sum of every k_∥ ≠ 0 replaced by its integral.

    By Poisson summation Σ_m f(2πm/z_c) = (z_c/2π) Σ_j f̂(j z_c), and the j ≠ 0 terms (the
    z images of the smooth kernel) decay as exp(−|k_∥| z_c), below 1e-100 for |k_∥| >= 2π/h
    and z_c >= 25 h. So Σ_m f = (z_c/π) ∫_0^{k_max} f dk_z (f is even in k_z; k_max the
    cutoff's sqrt(k_c² − k_∥²)), integrated by Gauss–Legendre in u = asinh(k_z/|k_∥|)
    (nodes ``x``, weights ``w`` on [−1, 1]). The k_∥ = 0 vector (the mean-field terms)
    keeps the explicit sum. Cost O(nodes) per in-plane vector against O(k_c z_c) terms for
    the sum (3800 at N = 100, z_c = 100 h): the set-up of the matrix-free far field
    (:mod:`sdrepro.hydro.spectral_ewald`)."""
    dk = 2.0 * math.pi / zc
    for q in range(kpar.shape[0]):
        kx = kpar[q, 0]
        ky = kpar[q, 1]
        kp2 = kx * kx + ky * ky
        rem = k_cut * k_cut - kp2
        if rem < 0.0:
            continue
        if kp2 == 0.0:
            _add_kz_terms(kx, ky, rem, dk, lam, weight[q], C[q], S[q])
            continue
        kp = math.sqrt(kp2)
        half = 0.5 * math.asinh(math.sqrt(rem) / kp)
        for j in range(x.shape[0]):
            u = half * (x[j] + 1.0)
            kz = kp * math.sinh(u)
            jac = kp * math.cosh(u) * half
            add_multipliers(kx, ky, kz, lam, weight[q] * (zc / math.pi) * w[j] * jac, C[q], S[q])


@njit(cache=True)
def kz_presum(kpar, weight, zc, lam, k_cut, C, S):
    """Sum the multipliers over k_z = 2πm/z_cell for each in-plane k, |k| ≤ k_cut.

    With all centres at z = 0, e^{ik·r} does not depend on k_z, so this sum
    is done once per in-plane wave vector. Even-sector entries are even in
    k_z, so m and −m are added together. k = 0 is excluded.

    The terms are those of :func:`add_multipliers`, regrouped: at fixed (k_x, k_y) every
    entry is a polynomial in k_x, k_y times one of thirteen k_z sums of scalar functions of
    k² and k_z² (φ, φ(1 − k²/3)/k², … below), so the 6 × 6 blocks are formed once per
    in-plane vector from those sums, and exp(−k²/4λ²) = exp(−k_∥²/4λ²) exp(−k_z²/4λ²)
    with the second factor tabulated once. The same sum, reordered (tested against
    :func:`kz_presum_direct` to round-off).

    Args:
        kpar: ``(K, 2)`` in-plane wave vectors [1/a].
        weight: ``(K,)`` weights (1/V, or 2/V for one of a ±k pair).
        zc: z period [a]; lam: λ [1/a]; k_cut: cutoff [1/a].
        C, S: ``(K, 6, 6)`` accumulators.
    """
    dk = 2.0 * math.pi / zc
    i4l2 = 1.0 / (4.0 * lam * lam)
    mtop = int(math.floor(k_cut / dk))
    ez = np.empty(mtop + 1)  # exp(-kz^2 / 4 lam^2), kz = m dk
    kz2 = np.empty(mtop + 1)
    for m in range(mtop + 1):
        kz2[m] = (m * dk) * (m * dk)
        ez[m] = math.exp(-kz2[m] * i4l2)
    pi = math.pi
    for q in range(kpar.shape[0]):
        kx = kpar[q, 0]
        ky = kpar[q, 1]
        q2 = kx * kx + ky * ky
        rem = k_cut * k_cut - q2
        if rem < 0.0:
            continue
        mmax = int(math.floor(math.sqrt(rem) / dk))
        eq = math.exp(-q2 * i4l2)
        sa = sa1 = sb = sp = spz = sg = sg1 = sgz = sm = sm1 = smz = smz0 = smzz = 0.0
        m0 = 0 if q2 != 0.0 else 1
        for m in range(m0, mmax + 1):
            z2 = kz2[m]
            k2 = q2 + z2
            x = k2 * i4l2
            phi = (1.0 + x + 2.0 * x * x) * (eq * ez[m])
            if m > 0:
                phi *= 2.0
            ik2 = 1.0 / k2
            b = phi * ik2
            a = b * (1.0 - k2 / 3.0)
            g = b * (1.0 - 4.0 * k2 / 15.0)
            mk = b * (1.0 - k2 / 5.0)
            sa += a
            sa1 += a * ik2
            sb += b
            sp += phi
            spz += z2 * b
            sg += g
            sg1 += g * ik2
            sgz += z2 * g * ik2
            sm += mk
            sm1 += mk * ik2
            smz += z2 * mk * ik2
            smz0 += z2 * mk
            smzz += z2 * z2 * mk * ik2
        w = weight[q]
        Cq = C[q]
        Sq = S[q]
        A = 6.0 * pi * w
        Cq[0, 0] += A * (sa - kx * kx * sa1)
        Cq[1, 1] += A * (sa - ky * ky * sa1)
        axy = -A * kx * ky * sa1
        Cq[0, 1] += axy
        Cq[1, 0] += axy
        Bk = 3.0 * pi * w * sb
        Sq[0, 2] += -Bk * ky
        Sq[1, 2] += Bk * kx
        Sq[2, 0] += Bk * ky
        Sq[2, 1] += -Bk * kx
        Cq[2, 2] += 1.5 * pi * w * (sp - spz)
        t = 3.0 * pi * w
        for bb in range(3):
            sxx, syy, szz, sxy = _stresslet_basis(bb)
            skx = sxx * kx + sxy * ky
            sky = sxy * kx + syy * ky
            qb = kx * skx + ky * sky
            col = 3 + bb
            gk = qb * sg1 + szz * sgz  # sum of G k.S.k / k^2 over k_z, over 3 pi w
            ux = t * (2.0 * skx * sg - 2.0 * kx * gk)
            uy = t * (2.0 * sky * sg - 2.0 * ky * gk)
            Sq[0, col] += ux
            Sq[1, col] += uy
            Sq[col, 0] -= ux
            Sq[col, 1] -= uy
            oz = Bk * (kx * sky - ky * skx)
            Cq[2, col] += oz
            Cq[col, 2] += oz
            mkk = qb * sm1 + szz * smz  # sum of M k.S.k / k^2
            exx = t * (2.0 * skx * kx * sm - 2.0 * kx * kx * mkk)
            eyy = t * (2.0 * sky * ky * sm - 2.0 * ky * ky * mkk)
            ezz = t * (2.0 * szz * smz0 - 2.0 * (qb * smz + szz * smzz))
            exy = t * ((skx * ky + kx * sky) * sm - 2.0 * kx * ky * mkk)
            Cq[3, col] += (exx - eyy) / _SQ2
            Cq[4, col] += _SQ2 * exy
            Cq[5, col] += (exx + eyy - 2.0 * ezz) / _SQ6


#: Rows/columns of the even sector, per particle, whose Fourier multipliers are cosine
#: (C) within a class and sine (S) across classes: class 0 = (U_x, U_y) / (F_x, F_y),
#: class 1 = (Ω_z, E1, E2, E3) / (T_z, S1, S2, S3). The force-velocity and the torque-stresslet
#: couplings are even in k, the force-(rotation, strain) ones odd (:func:`add_multipliers`).
PARITY_CLASS = np.array([0, 0, 1, 1, 1, 1])
_ENTRIES = sorted(((a, b) for a in range(6) for b in range(6)),
                  key=lambda e: PARITY_CLASS[e[0]] != PARITY_CLASS[e[1]])
_ENTRY_ROW = np.array([a for a, _ in _ENTRIES])
_ENTRY_COL = np.array([b for _, b in _ENTRIES])
#: number of within-class (cosine) entries of a 6 x 6 block
NC = int(sum(PARITY_CLASS[a] == PARITY_CLASS[b] for a, b in _ENTRIES))


@njit(cache=True)
def reciprocal_pair_sum(pos, kpar, C, S, M):
    """Add Σ_k [C_k cos(k·r) + S_k sin(k·r)] for all pairs, r = x_α − x_β.

    C_k is zero across the two classes of :data:`PARITY_CLASS` and S_k within them (as
    :func:`kz_presum` makes them; tested), so each entry takes one product per k: the
    within-class entries C cos, the cross-class ones S sin.

    Args:
        pos: ``(N, 2)`` centres [a].
        kpar: ``(K, 2)`` in-plane wave vectors [1/a].
        C, S: ``(K, 6, 6)`` multipliers, already summed over k_z and divided by
            the cell volume.
        M: ``(6N, 6N)`` accumulator; both αβ and βα blocks are written.
    """
    n = pos.shape[0]
    nk = kpar.shape[0]
    cs = np.empty((n, nk))
    sn = np.empty((n, nk))
    for a in range(n):
        for q in range(nk):
            ph = kpar[q, 0] * pos[a, 0] + kpar[q, 1] * pos[a, 1]
            cs[a, q] = math.cos(ph)
            sn[a, q] = math.sin(ph)
    # the within-class entries' C (cosine) and the cross-class entries' S (sine), (K, NC), (K, 36 - NC)
    Dc = np.empty((nk, NC))
    Ds = np.empty((nk, 36 - NC))
    for q in range(nk):
        for e in range(36):
            a = _ENTRY_ROW[e]
            b = _ENTRY_COL[e]
            if e < NC:
                Dc[q, e] = C[q, a, b]
            else:
                Ds[q, e - NC] = S[q, a, b]
    # row al's pairs (al, be >= al): cos k.r and sin k.r, then both sums as matrix products
    cq = np.empty((n, nk))
    sq = np.empty((n, nk))
    for al in range(n):
        m = n - al
        for t in range(m):
            be = al + t
            for q in range(nk):
                cq[t, q] = cs[al, q] * cs[be, q] + sn[al, q] * sn[be, q]
                sq[t, q] = sn[al, q] * cs[be, q] - cs[al, q] * sn[be, q]
        ac = np.dot(cq[:m], Dc)
        ss = np.dot(sq[:m], Ds)
        for t in range(m):
            be = al + t
            for e in range(36):
                a = _ENTRY_ROW[e]
                b = _ENTRY_COL[e]
                v = ac[t, e] if e < NC else ss[t, e - NC]
                M[6 * al + a, 6 * be + b] += v
                if al != be:
                    M[6 * be + b, 6 * al + a] += v
