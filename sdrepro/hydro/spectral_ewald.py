"""Matrix-free far-field mobility product M∞·L by a spectral (NUFFT) Ewald sum — prototype.

The dense far field (:func:`sdrepro.hydro.far_field.mobility`) builds the 6N × 6N grand
mobility by a real-space sum over all pairs and a reciprocal sum over all pairs and wave
vectors: O(N²) memory and O(N² K) work. Past N ~ 1000 that is the wall (design and cost
model: ``docs/fast_far_field.md``). This module evaluates the *same* operator, the
Ewald-summed FTS mobility of the periodic sheared monolayer in the even sector (rows
U_x, U_y, Ω_z, E1, E2, E3; columns F_x, F_y, T_z, S1, S2, S3; SD units, a = 1; the
conventions of :mod:`sdrepro.hydro.far_field`), applied to a load vector without forming
the reciprocal part:

* reciprocal part: with all centres at z = 0 the k_z sum is done once per in-plane wave
  vector (``ewald_sums.kz_presum``); the pair sum Σ_β Σ_k [C_k cos k·r + S_k sin k·r] L_β is
  Σ_k (C_k − i S_k) e^{ik·x_α} L̂_k with the load structure factor
  L̂_k = Σ_β L_β e^{−ik·x_β}. In the fractional coordinates of the sheared cell,
  s = (x − δ y/h_y)/h_x, t = y/h_y, the wave vectors k = n1 b1 + n2 b2 give
  k·x = 2π(n1 s + n2 t), so L̂ and the back-transform are a 2D type-1 and type-2
  non-uniform FFT on a regular mode grid (FINUFFT, Barnett, Magland & af Klinteberg 2019):
  O(N log N + K) instead of O(N K);
* real-space part: the erfc-screened kernels within r_c, as sparse 6 × 6 pair blocks
  (``ewald_sums.real_space_blocks``, the dense sum's per-pair kernel) for the pairs a cell
  list finds within r_c (``neighbors.pairs_within``); with λ fixed (independent of the
  cell) r_c is fixed, so there are O(N) blocks. A cell too small for that (2 r_c >= its
  shorter side, where a pair may have several images within r_c) takes every pair;
* self terms: :func:`sdrepro.hydro.far_field.self_block`;
* the k_z sum per in-plane wave vector by its integral (``ewald_sums.kz_presum_integral``:
  exact to exp(−|k_∥| z_c) by Poisson summation), O(1) work per vector instead of the
  O(k_c z_c) terms of the explicit sum.

The mean-field k_∥ = 0, k_z ≠ 0 terms of the tall cell are kept, as in the dense
mobility, so the product is the same operator to the Ewald tolerance and the NUFFT
tolerance (checked against the dense matrix at N = 100 in ``tests/test_spectralewald_sums.py``).
"""
from __future__ import annotations

import math

import numpy as np

from sdrepro.box import LeesEdwardsBox
from sdrepro.hydro import ewald_sums
from sdrepro.hydro.far_field import Z_CELL_FACTOR, ewald_parameters, self_block

__all__ = ["SpectralEwaldMobility"]


class SpectralEwaldMobility:
    """The far-field operator M∞ of one configuration, applied matrix-free.

    Args:
        positions: ``(N, 2)`` in-plane centres [a].
        cell: ``(h_x, h_y)`` [a].
        strain: shear strain γ (Lees–Edwards offset δ = γ h_y wrapped, as in far_field).
        z_cell: z period [a]; None = the paper's 100 h_y (paper §2).
        tol: Ewald truncation tolerance per entry (sets r_c and k_c, as in far_field).
        xi: splitting parameter λ [1/a]. Default 1.0: fixed, so that r_c does not grow
            with the cell (the real-space part stays O(N) entries) and the reciprocal
            mode count grows as the cell area (∝ N).
        nufft_eps: relative tolerance of the non-uniform FFTs.

    Attributes:
        n_modes: ``(M1, M2)`` reciprocal mode grid; ``kernel``: ``(6, 6, M1, M2)`` complex
            multipliers C − iS; ``pairs``: ``(ii, jj)`` of the real-space blocks ``blocks``
            ``(P, 6, 6)``; ``self_blk``: the 6 × 6 self term.
    """

    def __init__(self, positions, cell, strain: float = 0.0, z_cell: float | None = None,
                 tol: float = 1e-10, xi: float | None = 1.0, nufft_eps: float = 1e-13):
        pos = np.ascontiguousarray(np.asarray(positions, dtype=np.float64)[:, :2])
        if pos.ndim != 2 or pos.shape[0] < 1:
            raise ValueError(f"positions: expected an (N, 2) array, got shape {np.shape(positions)}")
        hx, hy = (float(c) for c in cell)
        if not (hx > 0 and hy > 0):
            raise ValueError(f"cell = {cell}: both lengths must be positive [a]")
        zc = Z_CELL_FACTOR * hy if z_cell is None else float(z_cell)
        self.n = pos.shape[0]
        self.hx, self.hy, self.zc = hx, hy, zc
        self.delta = LeesEdwardsBox(hx, hy).offset(strain)
        self.lam, self.r_cut, self.k_cut = ewald_parameters(hx, hy, tol, xi)
        self.nufft_eps = float(nufft_eps)
        # fractional coordinates times 2π, in [-π, π)
        t = pos[:, 1] / hy
        s = (pos[:, 0] - self.delta * t) / hx
        self._u = np.mod(2.0 * math.pi * s + math.pi, 2.0 * math.pi) - math.pi
        self._v = np.mod(2.0 * math.pi * t + math.pi, 2.0 * math.pi) - math.pi
        self.kernel, self.n_modes = self._kernel()
        self._plans = None
        # real space: sparse pair blocks within r_c, and the self terms
        self.pairs, self.blocks = self._real_space(pos)
        self.self_blk = self_block(self.lam)

    def _real_space(self, pos):
        """``((ii, jj), blocks)``: every pair with an image within r_c, and its real-space block."""
        from sdrepro.neighbors import pairs_within

        n, hx, hy = self.n, self.hx, self.hy
        if 2.0 * self.r_cut < min(hx, hy):  # at most one image within r_c: the minimum image
            box = LeesEdwardsBox(hx, hy)
            strain = self.delta / hy  # an offset with the same lattice
            ii, jj, _ = pairs_within(pos, box, strain, self.r_cut)
        else:
            ii, jj = np.triu_indices(n)
        ii = np.ascontiguousarray(ii, dtype=np.int64)
        jj = np.ascontiguousarray(jj, dtype=np.int64)
        c, p = ewald_sums.erfc_iterate_coefficients(self.lam)
        blocks = np.empty((len(ii), 6, 6))
        ewald_sums.real_space_blocks(pos, ii, jj, hx, hy, self.delta, self.zc, self.lam, self.r_cut, c, p,
                                     blocks)
        return (ii, jj), blocks

    def apply_real(self, loads: np.ndarray) -> np.ndarray:
        """Real-space and self part of M∞·L for loads ``(6N,)`` (sparse blocks)."""
        L = np.ascontiguousarray(loads, dtype=np.float64)
        out = (L.reshape(self.n, 6) @ self.self_blk.T).ravel()
        ewald_sums.apply_blocks(self.pairs[0], self.pairs[1], self.blocks, L, out)
        return out

    def _kernel(self):
        """Multipliers C_k − i S_k on the full mode grid (zero beyond k_c), k_z presummed."""
        hx, hy, d = self.hx, self.hy, self.delta
        n1max = int(math.floor(self.k_cut * hx / (2.0 * math.pi)))
        # |ky| <= k_c with ky = 2π(n2 - n1 δ/h_x)/h_y bounds n2
        n2max = int(math.ceil(self.k_cut * hy / (2.0 * math.pi) + n1max * abs(d) / hx))
        m1, m2 = 2 * n1max + 1, 2 * n2max + 1
        n1, n2 = np.meshgrid(np.arange(-n1max, n1max + 1), np.arange(-n2max, n2max + 1), indexing="ij")
        kx = 2.0 * math.pi * n1 / hx
        ky = 2.0 * math.pi * (n2 - n1 * d / hx) / hy
        inside = kx * kx + ky * ky <= self.k_cut * self.k_cut
        kpar = np.ascontiguousarray(np.stack([kx[inside], ky[inside]], axis=1))
        weight = np.full(kpar.shape[0], 1.0 / (hx * hy * self.zc))
        C = np.zeros((kpar.shape[0], 6, 6))
        S = np.zeros((kpar.shape[0], 6, 6))
        x, w = np.polynomial.legendre.leggauss(ewald_sums.KZ_INTEGRAL_NODES)
        ewald_sums.kz_presum_integral(kpar, weight, self.zc, self.lam, self.k_cut, x, w, C, S)
        kern = np.zeros((6, 6, m1, m2), dtype=np.complex128)
        kern[:, :, inside] = np.transpose(C - 1j * S, (1, 2, 0))
        return kern, (m1, m2)

    def _nufft_plans(self):
        """Type-1 (loads -> modes, isign -1) and type-2 (modes -> centres, isign +1) plans for
        the six load components at once; modes ordered -n..n (FINUFFT's modeord 0)."""
        if self._plans is None:
            try:
                import finufft  # noqa: PLC0415 - optional dependency of the fast far field
            except ImportError as exc:  # pragma: no cover - finufft is in the dev extra
                raise ImportError("the spectral Ewald far field needs FINUFFT: pip install finufft "
                                  "(or pip install -e '.[dev]')") from exc
            p1 = finufft.Plan(1, self.n_modes, n_trans=6, eps=self.nufft_eps, isign=-1)
            p2 = finufft.Plan(2, self.n_modes, n_trans=6, eps=self.nufft_eps, isign=1)
            p1.setpts(self._u, self._v)
            p2.setpts(self._u, self._v)
            self._plans = (p1, p2)
        return self._plans

    def apply_reciprocal(self, loads: np.ndarray) -> np.ndarray:
        """Reciprocal part of M∞·L for loads ``(6N,)`` (particle-major), by two NUFFTs."""
        p1, p2 = self._nufft_plans()
        L = np.ascontiguousarray(np.asarray(loads, dtype=np.float64).reshape(self.n, 6).T, dtype=np.complex128)
        hat = p1.execute(L)                                   # L̂_k = Σ_β L_β e^{-i k·x_β}
        uhat = np.ascontiguousarray(np.einsum("abij,bij->aij", self.kernel, hat))
        out = p2.execute(uhat)                                # Σ_k (C − iS) L̂_k e^{+i k·x_α}
        return np.ascontiguousarray(out.real.T).reshape(6 * self.n)

    def apply(self, loads: np.ndarray) -> np.ndarray:
        """M∞·L for loads ``(6N,)``: real space and self (sparse blocks) plus the NUFFT reciprocal part."""
        loads = np.asarray(loads, dtype=np.float64)
        if loads.shape != (6 * self.n,):
            raise ValueError(f"loads: expected shape ({6 * self.n},), got {loads.shape}")
        return self.apply_real(loads) + self.apply_reciprocal(loads)


def near_field_matrix(positions, box, strain: float, cutoff: float = 4.0, min_gap: float | None = None):
    """R_nf = Σ_pairs (R2B_exact − R2B∞) within ``cutoff`` [a] as a sparse 6N × 6N CSR matrix
    (the pair blocks ``engine.assemble_ewald_exact`` adds to the dense (M∞)⁻¹; gaps floored at
    ``min_gap``, default ``two_sphere.MIN_GAP``)."""
    import scipy.sparse as sp

    from sdrepro.hydro.pair_blocks import KK_TO_SD
    from sdrepro.hydro.pair_correction import far_field_correction_table
    from sdrepro.hydro.system import pair_triplets_full_nb
    from sdrepro.hydro.two_sphere import MIN_GAP
    from sdrepro.neighbors import pairs_within

    pos = np.asarray(positions, dtype=np.float64)
    n = len(pos)
    i, j, dr = pairs_within(pos, box, strain, cutoff)
    nnz = 144 * len(i)
    rows = np.empty(nnz, np.int64)
    cols = np.empty(nnz, np.int64)
    vals = np.empty(nnz)
    if len(i):
        r = np.hypot(dr[:, 0], dr[:, 1])
        table = far_field_correction_table(r, "exact", min_gap=MIN_GAP if min_gap is None else float(min_gap))
        pair_triplets_full_nb(np.ascontiguousarray(i, np.int64), np.ascontiguousarray(j, np.int64),
                              np.ascontiguousarray(dr), np.ascontiguousarray(table[:, 0::2]),
                              np.ascontiguousarray(table[:, 1::2]), KK_TO_SD, rows, cols, vals)
    return sp.csr_matrix((vals, (rows, cols)), shape=(6 * n, 6 * n))


def solve_saddle_point(op: SpectralEwaldMobility, rnf, forces, rtol: float = 1e-10, maxiter: int = 400):
    """The kinematic solve of the engine (paper eq. 5) without (M∞)⁻¹: GMRES on the saddle point.

    Unknowns: the far-field loads λ = (M∞)⁻¹ y (6N) and the velocities V (3N) relative to the
    imposed flow, with y = P_Kᵀ V + y₀ the 6N kinematic vector (y₀: −ℰ on the strain
    coordinates, ℰ = (0, 1/√2, 0), docs/theory.md §5). The system

        [ M∞    −P_Kᵀ  ] [ λ ]   [ y₀                     ]
        [ P_K   R_nf,KK ] [ V ] = [ F_p − P_K R_nf y₀       ]

    (P_K picks the kinematic coordinates) has V equal to the solution of
    ((M∞)⁻¹ + R_nf)_VV V = (R∞_VE + R_nf,VE) ℰ + F_p. Each GMRES iteration is one matrix-free
    M∞ product (``op.apply``) and one sparse R_nf product. Preconditioner (right, block upper
    triangular, as the block LU of the system): M∞ ≈ the isolated sphere's diagonal mobility,
    the inverse of ``pair_correction.ISOLATED_DIAGONAL`` (docs/theory.md §1.4), and the Schur
    complement R_nf,KK + P_K M∞⁻¹ P_Kᵀ ≈ R_nf,KK + diag(1, 1, 4/3), factorised once by
    SuperLU (the near-field-plus-diagonal-far-field preconditioner of Fast Stokesian
    Dynamics, Fiore & Swan 2019).

    Args:
        op: the far-field operator of the configuration.
        rnf: ``(6N, 6N)`` sparse near-field correction (:func:`near_field_matrix`).
        forces: ``(N, 2)`` interparticle forces F_p [6πηa²γ̇].
        rtol: GMRES relative residual tolerance.
        maxiter: GMRES iteration cap (restart = maxiter: no restarts).

    Returns:
        ``(V (N, 3), iterations)``.

    Raises:
        RuntimeError: no convergence within ``maxiter``.
    """
    import scipy.sparse as sp
    from scipy.sparse.linalg import LinearOperator, gmres, splu

    from sdrepro.hydro.pair_correction import ISOLATED_DIAGONAL

    n = op.n
    kin = (6 * np.arange(n)[:, None] + np.arange(3)).ravel()  # P_K: U_x, U_y, Ω_z of each sphere
    rnf = sp.csr_matrix(rnf)
    rkk = rnf[kin][:, kin].tocsc()
    y0 = np.zeros(6 * n)
    y0[6 * np.arange(n) + 4] = -1.0 / math.sqrt(2.0)
    fp = np.zeros((n, 3))
    fp[:, :2] = forces
    b = np.concatenate([y0, fp.ravel() - (rnf @ y0)[kin]])

    def matvec(z):
        lam, v = z[:6 * n], z[6 * n:]
        top = op.apply(lam)
        top[kin] -= v
        return np.concatenate([top, lam[kin] + rkk @ v])

    minv = np.tile(ISOLATED_DIAGONAL, n)  # M~^-1: the isolated sphere's resistance
    lu = splu((rkk + sp.diags(minv[kin])).tocsc())

    def precond(z):  # [[M~, -P_K^T], [0, S~]]^-1 z
        v = lu.solve(z[6 * n:])
        top = z[:6 * n].copy()
        top[kin] += v
        return np.concatenate([minv * top, v])

    m = 9 * n
    A = LinearOperator((m, m), matvec=matvec, dtype=np.float64)
    P = LinearOperator((m, m), matvec=precond, dtype=np.float64)
    count = [0]

    def cb(_):
        count[0] += 1

    z, info = gmres(A, b, M=P, rtol=rtol, atol=0.0, restart=maxiter, maxiter=maxiter, callback=cb,
                    callback_type="pr_norm")
    if info != 0:
        raise RuntimeError(f"solve_saddle_point: GMRES did not reach rtol {rtol:g} in {maxiter} iterations "
                           f"(info {info}); raise maxiter or check the configuration")
    return z[6 * n:].reshape(n, 3), count[0]
