"""Ewald-summed FTS far-field mobility M∞ of a periodic, sheared monolayer.

Paper §2 (Dratler, Schowalter & Hoffman 1997, between eqs. 4 and 5): the far
field is "efficiently incorporated into (4) using an Ewald sum (see Brady et
al. 1988)"; the monolayer of N spheres in the z = 0 plane is replicated in
the plane (Lees–Edwards sheared cell h_x × h_y) and "periodically replicated
in the z-direction. These periodic images are located at z = ±z_cell and
z = ±2z_cell, with z_cell = 100h_cell". Here the z periodicity is infinite
(an Ewald sum over the 3D lattice); the paper's literal finite image set is
the ``scheme="paper"`` option of :func:`mobility`.

This module builds the grand mobility of that 3D lattice at FTS level with the
RPY/Faxén operators of docs/theory.md §4.1, Ewald split (Hasimoto/Beenakker) as
in docs/theory.md §4.3, and reduces it exactly to the monolayer even sector
(docs/theory.md §3): per particle

    rows (U_x − U∞_x, U_y − U∞_y, Ω_z − Ω∞_z, −E1, −E2, −E3)
    columns (F_x, F_y, T_z, S1, S2, S3),

the loads exerted by the particles on the fluid, in the orthonormal traceless
basis e1 = (xx − yy)/√2, e2 = (xy + yx)/√2, e3 = (xx + yy − 2zz)/√6
(docs/theory.md §1.6). Units are SD units (docs/theory.md §1.1, a = 1): an
isolated sphere has the diagonal self block (1, 1, 3/4, 9/10, 9/10, 9/10).
R∞ = (M∞)⁻¹ is the far-field resistance (:func:`resistance`).

The same kernels run on any lattice ℓ1 = (h_x, 0, 0), ℓ2 = (δ, h_y, 0),
ℓ3 = (0, 0, z_cell): with z_cell = h_x = h_y and one sphere this is the simple
cubic lattice of Hasimoto (1959), which the tests use.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
import scipy.linalg.lapack
from numba import njit

from sdrepro.box import LeesEdwardsBox, lees_edwards_offset, minimum_image_nb
from sdrepro.hydro import ewald_sums

__all__ = ["mobility", "resistance", "kinematic_resistance", "KinematicFarField", "lees_edwards_offset",
           "ewald_parameters", "self_block", "SCHEMES",
           "XI_CELL_FACTOR", "XI_CELL_FACTOR_MIN", "XI_MAX"]

#: Image schemes: ``"ewald"`` converged to ``tol``; ``"paper"`` the paper's
#: literal truncation of the real-space image domains (see :func:`mobility`).
SCHEMES = ("ewald", "paper")

#: Default z period in units of h_y (paper §2: z_cell = 100 h_cell).
Z_CELL_FACTOR = 100.0

#: Default splitting parameter λ·sqrt(h_x h_y) [-] (balances the real-space and
#: reciprocal work; a scene sets another with ``effects.far_field.xi_cell_factor``).
XI_CELL_FACTOR = 3.0

#: Smallest λ·sqrt(h_x h_y) a scene accepts (``sdrepro.scene.FarField.xi_cell_factor``):
#: the real-space cutoff s/λ grows as 1/λ (24 h at 0.25), so a build costs >= 36x the
#: default's below it (N = 25: 0.15 s at 0.25, 0.9 s at 0.1, against 4 ms at 3).
XI_CELL_FACTOR_MIN = 0.25

#: Largest splitting parameter λ [1/a] a scene accepts. The truncated terms carry powers of
#: λ that the cutoffs of :func:`ewald_parameters` leave out, so the largest entry error
#: grows as ~λ^4 at a given ``tol`` (measured, tol = 1e-10, square lattices at phi_a = 0.74,
#: N = 9 to 64, against the default split: 3e-11 at λ = 0.55, 5e-11 at 0.58, 1.5e-10 at
#: 0.73, 1.6e-9 at 1.16 [1/a]; tests/test_far_field.py). Up to it the matrix is the
#: default's to ``tol``. (The default λ = 3/h itself exceeds it for h < 5 a, N <= 5 at
#: phi_a = 0.74.)
XI_MAX = 0.6

#: From this N on the real-space sum runs on numba's threads
#: (``ewald_sums.real_space_sum_parallel``, bitwise the serial sum; ``NUMBA_NUM_THREADS``,
#: default the machine's cores). Below it a build is milliseconds and the threads' start-up
#: and an ensemble's oversubscribed cores would cost more than they give.
PARALLEL_MIN_N = 200

#: Image range of the paper's scheme: cells that abut the computational cell
#: "or abut those" (paper §2), i.e. |n_1|, |n_2| ≤ 2, and z images up to ±2.
PAPER_IMAGE_RANGE = 2

_SQPI = math.sqrt(math.pi)


def ewald_parameters(hx: float, hy: float, tol: float, xi: float | None) -> tuple[float, float, float]:
    """Splitting parameter and cutoffs for a requested tolerance.

    The real-space terms decay as erfc(λr) and e^{−λ²r²} times powers of λr,
    the reciprocal ones as e^{−k²/4λ²} times powers of k/2λ; with
    s = sqrt(ln(1/tol)) + 1 the cutoffs are r_c = s/λ and k_c = 2λs. The
    resulting truncation error per entry is below ``tol`` (absolute, SD
    units; measured in tests/test_far_field.py).

    Args:
        hx, hy: cell lengths [a].
        tol: target absolute error per matrix entry.
        xi: splitting parameter λ [1/a], or None for XI_CELL_FACTOR/sqrt(hx hy).

    Returns:
        ``(lam, r_cut, k_cut)`` in [1/a], [a], [1/a].
    """
    lam = XI_CELL_FACTOR / math.sqrt(hx * hy) if xi is None else float(xi)
    s = math.sqrt(math.log(1.0 / tol)) + 1.0
    return lam, s / lam, 2.0 * lam * s


def _check_inputs(positions, cell, strain, z_cell, tol, xi, scheme):
    pos = np.asarray(positions, dtype=np.float64)
    if pos.ndim != 2 or pos.shape[1] not in (2, 3) or pos.shape[0] < 1:
        raise ValueError(
            f"positions must have shape (N, 2) or (N, 3) with N >= 1; got {pos.shape}.")
    if not np.all(np.isfinite(pos)):
        raise ValueError("positions contain NaN or inf.")
    if pos.shape[1] == 3:
        if np.any(pos[:, 2] != 0.0):
            raise ValueError(
                "positions[:, 2] must be 0: the far field is built for a monolayer in the "
                "z = 0 plane; pass (N, 2) in-plane centres.")
        pos = pos[:, :2]
    pos = np.ascontiguousarray(pos)
    c = np.asarray(cell, dtype=np.float64)
    if c.shape != (2,) or not np.all(np.isfinite(c)) or np.any(c <= 0.0):
        raise ValueError(f"cell must be (h_x, h_y) with positive finite lengths [a]; got {cell!r}.")
    hx, hy = float(c[0]), float(c[1])
    if not math.isfinite(strain):
        raise ValueError(f"strain must be finite; got {strain!r}.")
    zc = Z_CELL_FACTOR * hy if z_cell is None else float(z_cell)
    if not (math.isfinite(zc) and zc > 0.0):
        raise ValueError(f"z_cell must be a positive length [a] or None (= 100 h_y); got {z_cell!r}.")
    if not (0.0 < tol <= 1e-2):
        raise ValueError(f"tol must be in (0, 1e-2]; got {tol!r}.")
    if xi is not None and not (math.isfinite(xi) and xi > 0.0):
        raise ValueError(f"xi (splitting parameter, 1/a) must be positive or None; got {xi!r}.")
    if scheme not in SCHEMES:
        raise ValueError(f"scheme must be one of {SCHEMES}; got {scheme!r}.")
    return pos, hx, hy, zc


def _check_distinct(pos, hx, hy, delta):
    i, j, r2 = _closest_pair_nb(pos, hx, hy, delta)
    if r2 < 1e-20:
        raise ValueError(
            f"positions {i} and {j} coincide (modulo the lattice); the far field "
            "needs distinct centres.")


@njit(cache=True)
def _closest_pair_nb(pos, hx, hy, delta):
    """The pair (i < j) of smallest minimum-image distance and its square [a^2] ((0, 0, inf)
    for one centre); the first such pair in (i, j) order on ties."""
    n = pos.shape[0]
    bi = bj = 0
    best = math.inf
    for i in range(n):
        for j in range(i + 1, n):
            dx, dy = minimum_image_nb(pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], hx, hy, delta)
            r2 = dx * dx + dy * dy
            if r2 < best:
                best, bi, bj = r2, i, j
    return bi, bj, best


def _wave_vectors(hx, hy, delta, k_cut):
    """In-plane reciprocal vectors of the sheared cell in a half plane, |k| ≤ k_cut.

    k = n1 b1 + n2 b2 with b1 = (2π/h_x)(1, −δ/h_y), b2 = (0, 2π/h_y)
    (docs/theory.md §6). Returns ``(kpar (K, 2), weight (K,))``: k = 0 first
    (weight 1), then one of each ±k pair (weight 2).
    """
    return _wave_vectors_nb(hx, hy, delta, k_cut)


@njit(cache=True)
def _wave_vectors_nb(hx, hy, delta, k_cut):
    n1max = int(math.floor(k_cut * hx / (2.0 * math.pi)))
    cap = 1
    for n1 in range(0, n1max + 1):  # an upper bound on the count: the rows' n2 ranges
        kx = 2.0 * math.pi * n1 / hx
        rem = k_cut * k_cut - kx * kx
        if rem >= 0.0:
            cap += int(2.0 * math.sqrt(rem) * hy / (2.0 * math.pi)) + 2
    kpar = np.zeros((cap, 2))
    weight = np.zeros(cap)
    weight[0] = 1.0
    m = 1
    for n1 in range(0, n1max + 1):
        kx = 2.0 * math.pi * n1 / hx
        rem = k_cut * k_cut - kx * kx
        if rem < 0.0:
            continue
        kym = math.sqrt(rem)
        shift = -2.0 * math.pi * n1 * delta / (hx * hy)
        lo = math.ceil((-kym - shift) * hy / (2.0 * math.pi))
        hi = math.floor((kym - shift) * hy / (2.0 * math.pi))
        for n2 in range(lo, hi + 1):
            if n1 == 0 and n2 <= 0:
                continue
            ky = shift + 2.0 * math.pi * n2 / hy
            if kx * kx + ky * ky <= k_cut * k_cut:
                kpar[m, 0] = kx
                kpar[m, 1] = ky
                weight[m] = 2.0
                m += 1
    return kpar[:m].copy(), weight[:m].copy()


def self_block(lam: float) -> np.ndarray:
    """Isolated-sphere block minus the smooth Ewald part at the origin.

    docs/theory.md §4.3 "Self terms": translation 1 − 6λ/√π + (40/3)λ³/√π
    (Beenakker 1986), rotation 3/4 − 10λ³/√π, stresslet
    9/10 − [12λ³ − (756/25)λ⁵]/√π (SD units, a = 1).
    """
    blk = np.zeros((6, 6))
    at = 1.0 - 6.0 * lam / _SQPI + (40.0 / 3.0) * lam**3 / _SQPI
    blk[0, 0] = blk[1, 1] = at
    blk[2, 2] = 0.75 - 10.0 * lam**3 / _SQPI
    ms = 0.9 - (12.0 * lam**3 - (756.0 / 25.0) * lam**5) / _SQPI
    blk[3, 3] = blk[4, 4] = blk[5, 5] = ms
    return blk


def mobility(
    positions: np.ndarray,
    cell: tuple[float, float],
    strain: float = 0.0,
    z_cell: float | None = None,
    tol: float = 1e-10,
    xi: float | None = None,
    scheme: str = "ewald",
) -> np.ndarray:
    """Periodic far-field grand mobility M∞ of the monolayer, even sector.

    The lattice is ℓ1 = (h_x, 0, 0), ℓ2 = (δ, h_y, 0), ℓ3 = (0, 0, z_cell)
    with δ = γ h_y wrapped into [−h_x/2, h_x/2) (the image cell at +h_y is
    shifted by γ h_y in x; flow x, gradient y; docs/theory.md §6). Operators:
    RPY translation, rotlet, and the Faxén-corrected stresslet couplings of
    docs/theory.md §4.1, summed by the Ewald split of docs/theory.md §4.3: a
    real-space sum of the erfc-screened kernels (images within r_c), a
    reciprocal sum with the cosine parts (U ← F, Ω ← T, Ω ← S, E ← S) and the
    sine parts (U ← T, U ← S) of the smooth kernel, and self terms with the
    translational, rotational and stresslet corrections. Because every
    centre is at z = 0 the k_z sum is done once per in-plane wave vector.

    **k = 0 (mean flow).** The k = 0 term of the reciprocal sum is left out,
    as in any Ewald sum of Stokes flow: a net force on the cell is balanced
    by a uniform back-force (pressure gradient) and the mean velocity of the
    lattice is zero. For a monolayer in a tall cell the k_∥ = 0, k_z ≠ 0
    terms then leave a mean-field constant K ≈ (π/2) z_cell/(h_x h_y), added
    equally to every a_xx and a_yy entry, pair and self alike (docs/theory.md
    §4.3 "Monolayer in a tall cell"; ≈ 31.5 at h = 5, z_cell = 100h). It
    multiplies Σ_β F_β only, so loads whose forces sum to zero — force-free
    shear with pairwise interparticle forces — do not feel it and results do
    not depend on z_cell; it is kept (not subtracted) so that M∞ is the
    mobility of the paper's lattice. It makes M∞ worse conditioned as z_cell
    grows.

    Args:
        positions: ``(N, 2)`` in-plane centres [a]; ``(N, 3)`` with z = 0 is
            accepted. Centres must be distinct; overlapping spheres get the
            non-overlapping RPY form (no clamp).
        cell: ``(h_x, h_y)`` [a].
        strain: shear strain γ [-] (time in SD units).
        z_cell: z period [a]; None = the paper's 100 h_y.
        tol: target absolute truncation error per entry (SD units); sets the
            cutoffs (:func:`ewald_parameters`).
        xi: Ewald splitting parameter λ [1/a]; None = XI_CELL_FACTOR/sqrt(h_x h_y)
            (3/sqrt(h_x h_y)). The result does not depend on it to ``tol`` for
            λ <= ``XI_MAX`` (larger λ: see there).
        scheme: ``"ewald"`` (converged) or ``"paper"``: the paper's literal
            truncation, i.e. the real-space sum over exactly the image cells
            n1, n2 ∈ {−2…2} ("image domains that abut the computational
            domain, or abut those", paper §2) and n3 ∈ {−2…2} (z images at
            ±z_cell, ±2z_cell), sources at their given (not minimum-image)
            positions wrapped into the cell [0, h_x) × [0, h_y), with the
            converged reciprocal sum at the same λ. The
            paper does not state its λ, so this is one reading of its scheme.

    Returns:
        ``(6N, 6N)`` symmetric matrix in SD units, particle-major, per
        particle rows (U_x, U_y, Ω_z, E1, E2, E3) and columns
        (F_x, F_y, T_z, S1, S2, S3).

    Raises:
        ValueError: bad shapes, non-finite values, z ≠ 0, non-positive cell,
            tol outside (0, 1e-2], coincident centres, unknown scheme.
    """
    pos, hx, hy, zc = _check_inputs(positions, cell, strain, z_cell, tol, xi, scheme)
    box = LeesEdwardsBox(hx, hy)
    delta = box.offset(strain)
    _check_distinct(pos, hx, hy, delta)
    lam, r_cut, k_cut = ewald_parameters(hx, hy, tol, xi)
    if scheme == "paper":  # image cells are counted from the computational cell
        pos = np.ascontiguousarray(box.wrap(pos, strain))
    return _mobility_offset(pos, hx, hy, delta, zc, lam, r_cut, k_cut, scheme == "paper")


def _mobility_offset(pos, hx, hy, delta, zc, lam, r_cut, k_cut, paper):
    """M∞ for an explicit offset δ (any value: δ and δ ± h_x are one lattice).

    Real-space sum, k_z-presummed reciprocal sum and self terms; symmetric by
    construction (the βα blocks are the transposes of the αβ blocks).
    """
    n = pos.shape[0]
    M = np.zeros((6 * n, 6 * n))
    c, p = ewald_sums.erfc_iterate_coefficients(lam)
    real = ewald_sums.real_space_sum_parallel if n >= PARALLEL_MIN_N else ewald_sums.real_space_sum
    real(pos, hx, hy, delta, zc, lam, r_cut, c, p, paper, PAPER_IMAGE_RANGE, M)
    kpar, weight = _wave_vectors(hx, hy, delta, k_cut)
    C = np.zeros((kpar.shape[0], 6, 6))
    S = np.zeros((kpar.shape[0], 6, 6))
    ewald_sums.kz_presum(kpar, weight / (hx * hy * zc), zc, lam, k_cut, C, S)
    ewald_sums.reciprocal_pair_sum(pos, kpar, C, S, M)
    _add_self_blocks_nb(M, self_block(lam))
    return M


@njit(cache=True)
def _add_self_blocks_nb(M, blk):
    """M[6a:6a+6, 6a:6a+6] += blk for every particle a."""
    for a in range(M.shape[0] // 6):
        for i in range(6):
            for j in range(6):
                M[6 * a + i, 6 * a + j] += blk[i, j]


def resistance(
    positions: np.ndarray,
    cell: tuple[float, float],
    strain: float = 0.0,
    **kw,
) -> np.ndarray:
    """Far-field resistance R∞ = (M∞)⁻¹ via Cholesky, with an SPD check.

    Args:
        positions, cell, strain: as for :func:`mobility`.
        **kw: further keywords of :func:`mobility` (z_cell, tol, xi, scheme).

    Returns:
        ``(6N, 6N)`` symmetric positive-definite matrix in SD units, rows
        (F_x, F_y, T_z, S1, S2, S3), columns
        (U_x − U∞_x, U_y − U∞_y, Ω_z − Ω∞_z, −E1, −E2, −E3) per particle
        (docs/theory.md §1.2, §5).

    Raises:
        ValueError: as :func:`mobility`, or if M∞ is not positive definite
            (e.g. strongly overlapping spheres).
    """
    M = mobility(positions, cell, strain, **kw)
    if not np.all(np.isfinite(M)):
        raise ValueError("far-field mobility M∞ has non-finite entries; check positions.")
    # LAPACK: Cholesky factor (potrf), then the inverse from it (potri)
    chol, info = scipy.linalg.lapack.dpotrf(M, lower=True, clean=False)
    if info != 0:
        raise ValueError(
            "far-field mobility M∞ is not positive definite (leading minor "
            f"{info} of {M.shape[0]}): overlapping spheres, or too loose a tol; check "
            "positions or lower tol.")
    inv, info = scipy.linalg.lapack.dpotri(chol, lower=True)
    if info != 0:
        raise ValueError(f"inverting the Cholesky factor of M∞ failed (info = {info}).")
    _mirror_lower_nb(inv)  # in place: np.tril(inv) + np.tril(inv, -1).T cost 0.3 s at N = 400
    # symmetric now, so a Fortran-ordered result's transpose is the same matrix, C-ordered
    return inv.T if inv.flags.f_contiguous and not inv.flags.c_contiguous else inv


@njit(cache=True)
def _mirror_lower_nb(a):
    """Copy the lower triangle of the square ``a`` onto its upper one, in place (the
    entries are copied, not recomputed: the same values as ``tril(a) + tril(a, -1).T``)."""
    n = a.shape[0]
    for j in range(n):
        for i in range(j + 1, n):
            a[j, i] = a[i, j]


def _kinematic_last(n: int) -> np.ndarray:
    """Row/column order of the 6N coordinates with the 3N stresslet ones (S1, S2, S3 per
    particle) first and the 3N kinematic ones (U_x, U_y, Ω_z per particle) last, each
    particle-major: entry 3N + 3a + p of the new order is 6a + p of the old."""
    idx = np.arange(6 * n).reshape(n, 6)
    return np.concatenate([idx[:, 3:].ravel(), idx[:, :3].ravel()])


class KinematicFarField:
    """R∞ = (M∞)⁻¹ held as the Cholesky factor of M∞, with the parts a step needs formed.

    With the kinematic coordinates ordered last (:func:`_kinematic_last`), M∞ = L Lᵀ and
    L = [[L11, 0], [L21, L22]], the inverse's kinematic block is (M∞⁻¹)_VV = L22⁻ᵀ L22⁻¹
    (L⁻¹ is lower triangular with L22⁻¹ as its last diagonal block), so R∞_VV is the inverse
    of a 3N × 3N factor: (3N)³/3 flops of dpotri against (6N)³/3 for the whole inverse,
    after the same dpotrf. R∞_VE·E = (M∞⁻¹ e)_V is two triangular solves (e: 1/√2 on every
    E2 coordinate, system.kinematic_system_nb's convention). The 6N × 6N R∞ is formed from
    the same factor only when asked (:meth:`matrix`, for the assemblies that need the whole
    matrix); the far field's part of the stresslets takes one solve (:meth:`stresslets`).

    Attributes:
        n: number of particles.
        rvv: ``(3N, 3N)`` R∞_VV, full symmetric, Fortran order; rows (F_x, F_y, T_z),
            columns (U_x − U∞_x, U_y − U∞_y, Ω_z − Ω∞_z) per particle (SD units).
        rhs: ``(3N,)`` R∞_VE·E, the kinematic rows of R∞ applied to the imposed shear.
        n_full: how often :meth:`matrix` formed R∞ (0 or 1).

    Equal to :func:`resistance` to round-off (tests/test_far_field.py), not bitwise: the
    factorisation runs in another order.
    """

    def __init__(self, chol: np.ndarray, order: np.ndarray):
        self._chol = chol
        self._order = order
        m = chol.shape[0]
        self.n = m // 6
        k = 3 * self.n
        l22 = np.array(chol[k:, k:], order="F")
        rvv, info = scipy.linalg.lapack.dpotri(l22, lower=True, overwrite_c=True)
        if info != 0:
            raise ValueError(f"inverting the kinematic block of the factor of M∞ failed (info = {info}).")
        _mirror_lower_nb(rvv)
        self.rvv = np.asfortranarray(rvv)
        e = np.zeros(m)
        e[1:k:3] = 1.0 / math.sqrt(2.0)  # S2 of every particle in the stresslet-first order
        x, info = scipy.linalg.lapack.dpotrs(chol, e, lower=True)
        if info != 0:
            raise ValueError(f"the solve with the factor of M∞ failed (info = {info}).")
        self.rhs = np.ascontiguousarray(x[k:])
        self._full = None
        self.n_full = 0

    def stresslets(self, v: np.ndarray) -> np.ndarray:
        """The far field's part of eq. (8), S∞ = −R∞_SV·V + R∞_SE·E, by one solve with the
        factor (no 6N × 6N inverse): (R∞ y)_S with y = (−V, E) per particle.

        Args:
            v: ``(3N,)`` or ``(N, 3)`` velocities relative to the imposed flow
                (U_x − U∞_x, U_y − U∞_y, Ω_z − Ω∞_z) per particle.

        Returns:
            ``(N, 3)`` stresslets in the (e1, e2, e3) basis (system.stresslets_nb's layout).
        """
        n, k = self.n, 3 * self.n
        y = np.zeros(6 * n)
        y[k:] = -np.asarray(v, dtype=float).ravel()  # the kinematic coordinates, ordered last
        y[1:k:3] = 1.0 / math.sqrt(2.0)               # E2 of every particle
        x, info = scipy.linalg.lapack.dpotrs(self._chol, y, lower=True)
        if info != 0:
            raise ValueError(f"the solve with the factor of M∞ failed (info = {info}).")
        return x[:k].reshape(n, 3).copy()

    def matrix(self) -> np.ndarray:
        """R∞ (6N × 6N, the layout of :func:`resistance`), formed once from the factor."""
        if self._full is None:
            inv, info = scipy.linalg.lapack.dpotri(self._chol, lower=True)
            if info != 0:
                raise ValueError(f"inverting the Cholesky factor of M∞ failed (info = {info}).")
            _mirror_lower_nb(inv)
            full = np.empty_like(inv, order="C")
            full[np.ix_(self._order, self._order)] = inv
            self._full = full
            self.n_full += 1
        return self._full


def kinematic_resistance(positions: np.ndarray, cell: tuple[float, float], strain: float = 0.0,
                         **kw) -> KinematicFarField:
    """R∞ for stepping: its kinematic block and R∞_VE·E from one factorisation of M∞.

    Args and errors as :func:`resistance`; returns a :class:`KinematicFarField`, whose
    :meth:`~KinematicFarField.matrix` is :func:`resistance`'s matrix (to round-off).
    At N = 400 (6N = 2400) this skips the 6N dpotri, most of a rebuild.
    """
    M = mobility(positions, cell, strain, **kw)
    if not np.all(np.isfinite(M)):
        raise ValueError("far-field mobility M∞ has non-finite entries; check positions.")
    order = _kinematic_last(M.shape[0] // 6)
    Mp = np.empty(M.shape, order="F")
    _gather_lower_nb(M, order, Mp)  # dpotrf(lower) reads only the lower triangle
    del M
    chol, info = scipy.linalg.lapack.dpotrf(Mp, lower=True, clean=False, overwrite_a=True)
    if info != 0:
        raise ValueError(
            "far-field mobility M∞ is not positive definite (leading minor "
            f"{info} of {Mp.shape[0]} in the stresslet-first order): overlapping spheres, or "
            "too loose a tol; check positions or lower tol.")
    return KinematicFarField(chol, order)


@njit(cache=True)
def _gather_lower_nb(a, order, out):
    """out[i, j] = a[order[i], order[j]] for i >= j, for a symmetric ``a`` (C order) and a
    Fortran-ordered ``out``: column j is read from row order[j] of ``a``. The upper
    triangle of ``out`` is left as it was."""
    m = order.shape[0]
    for j in range(m):
        r = order[j]
        for i in range(j, m):
            out[i, j] = a[r, order[i]]
