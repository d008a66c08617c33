"""Interparticle forces of the paper's eq. (6) and their virial (eq. 7).

Dratler, Schowalter & Hoffman (1997), section 2, eq. (6): the force on particle
alpha due to particle beta is

.. math::

    F^{\\alpha\\beta} = \\Big(\\frac{\\tau}{\\dot\\gamma^*}\\frac{e^{-\\tau h}}{1+e^{-\\tau h}}
      + \\frac{\\tau_1}{\\dot\\gamma_1^*}\\frac{e^{-\\tau_1 h}}{1+e^{-\\tau_1 h}}\\Big)
      \\frac{r_{sep}}{|r_{sep}|},

with ``r_sep = x_alpha - x_beta`` (from beta to alpha) and ``h = |r_sep| - 2``.
The first term is the constant-potential Derjaguin electrostatic repulsion, the
second the short-range overlap repulsion (paper: tau1 = 1e6, gdot1* = 1).

Units (SD units, paper section 2): lengths in sphere radii a, forces in
6 pi eta_s a^2 gdot. Electrostatic torques are identically zero (spherically
symmetric charge, paper section 2), so only in-plane forces are returned.

Each term is switched separately: a term with ``tau == 0`` or ``gdot_star ==
inf`` contributes exactly zero and costs nothing. ``gdot_star = inf`` is the
paper's hard-sphere limit.

Numerics: the logistic factor e^{-x}/(1+e^{-x}) is evaluated as
``e^{-x}/(1+e^{-x})`` for x > 0 and ``1/(1+e^{x})`` for x <= 0, so neither branch
overflows (h < 0, i.e. overlap, is allowed and gives at most tau/gdot*).

Cutoff: a term is dropped where it is below ``REL_CUTOFF = 1e-16`` relative to
its contact value tau/(2 gdot*); that is for ``h > ln(2/1e-16)/tau``
(:func:`force_range`), e.g. h > 0.7723 for the paper's tau = 47.656 and
h > 3.68e-5 for tau1 = 1e6.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import njit
from scipy.special import expit

#: A term of eq. (6) is cut off where it is below this fraction of its contact value.
REL_CUTOFF = 1.0e-16


@dataclass(frozen=True)
class PairForceParams:
    """Parameters of eq. (6), both terms; a term is off when ``tau == 0`` or ``gdot_star`` is inf.

    Attributes:
        tau: electrostatic inverse Debye length a*kappa [-] (paper: 47.656).
        gdot_star: dimensionless shear rate gdot* of the electrostatic term [-]
            (paper: 0.6575 gdot/s^-1); ``math.inf`` switches the term off.
        tau1: overlap-repulsion decay rate [-] (paper: 1e6); 0 switches it off.
        gdot1_star: dimensionless rate of the overlap term [-] (paper: 1).
    """

    tau: float = 0.0
    gdot_star: float = math.inf
    tau1: float = 0.0
    gdot1_star: float = 1.0

    def __post_init__(self):
        for name in ("tau", "tau1"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"PairForceParams.{name} must be a finite number >= 0 (0 = term off), got {v!r}")
        for name in ("gdot_star", "gdot1_star"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and v > 0 and not math.isnan(v)):
                raise ValueError(
                    f"PairForceParams.{name} must be > 0 (math.inf = term off, the hard-sphere limit), got {v!r}"
                )

    @property
    def amplitudes(self) -> tuple[float, float]:
        """(tau/gdot*, tau1/gdot1*): the force of each term at h -> -inf, twice its contact value."""
        a0 = 0.0 if (self.tau == 0 or math.isinf(self.gdot_star)) else self.tau / self.gdot_star
        a1 = 0.0 if (self.tau1 == 0 or math.isinf(self.gdot1_star)) else self.tau1 / self.gdot1_star
        return a0, a1

    @cached_property
    def active(self) -> bool:
        """True when at least one term is non-zero."""
        return any(a > 0 for a in self.amplitudes)

    @cached_property
    def kernel_constants(self) -> tuple[float, float, float, float, float, float]:
        """(tau, tau/gdot*, h cutoff, tau1, tau1/gdot1*, h1 cutoff) as passed to the kernels."""
        a0, a1 = self.amplitudes
        return (float(self.tau), a0, force_range(self.tau) if a0 > 0 else 0.0,
                float(self.tau1), a1, force_range(self.tau1) if a1 > 0 else 0.0)

    @cached_property
    def range_cutoff(self) -> float:
        """:meth:`cutoff`, computed once."""
        return self.cutoff()

    def cutoff(self) -> float:
        """Centre distance [a] beyond which every active term is below REL_CUTOFF of its contact value."""
        a0, a1 = self.amplitudes
        h = 0.0
        if a0 > 0:
            h = max(h, force_range(self.tau))
        if a1 > 0:
            h = max(h, force_range(self.tau1))
        return 2.0 + h


def force_range(tau: float, rel: float = REL_CUTOFF) -> float:
    """Gap h [a] beyond which tau-term of eq. (6) is below ``rel`` times its contact value.

    The term is A e^{-tau h}/(1 + e^{-tau h}) <= A e^{-tau h}; its contact value is A/2;
    so it is below rel*A/2 for h > ln(2/rel)/tau.
    """
    if not tau > 0:
        raise ValueError(f"tau must be > 0 to have a finite range, got {tau!r}")
    return math.log(2.0 / rel) / tau


def derjaguin(h, tau: float):
    """The unit-strength first term of eq. (6) and its gap derivative, ``(f, df/dh)``.

    ``f = tau e^{-tau h}/(1 + e^{-tau h})`` (the constant-potential Derjaguin
    repulsion divided by 1/gdot*), ``df/dh = -tau^2 p (1 - p)`` with
    ``p = e^{-tau h}/(1 + e^{-tau h})`` (``scipy.special.expit(-tau h)``, no overflow
    for either sign of h). Vectorised over ``h`` [a]. The force kernels below evaluate
    the same logistic factor by :func:`_logistic` (numba); the linear stability model
    (:mod:`sdrepro.stability`) uses this function.
    """
    p = expit(-tau * np.asarray(h, dtype=float))
    return tau * p, -tau**2 * p * (1.0 - p)


@njit(cache=True)
def _logistic(x):
    """e^{-x}/(1+e^{-x}) without overflow for either sign of x."""
    if x > 0.0:
        e = math.exp(-x)
        return e / (1.0 + e)
    return 1.0 / (1.0 + math.exp(x))


@njit(cache=True)
def force_magnitude(h, tau, amp0, h0, tau1, amp1, h1):
    """Magnitude of eq. (6) at gap h [a]; positive = repulsive. Terms with amp = 0 or h > cutoff skipped."""
    f = 0.0
    if amp0 > 0.0 and h < h0:
        f += amp0 * _logistic(tau * h)
    if amp1 > 0.0 and h < h1:
        f += amp1 * _logistic(tau1 * h)
    return f


@njit(cache=True)
def pair_forces_kernel(n, pi, pj, dr, tau, amp0, h0, tau1, amp1, h1, forces):
    """Accumulate eq. (6) over a pair list; return the eq. (7) virial sum.

    Args:
        n: number of particles.
        pi, pj: int arrays (M,), the pair (i, j), each unordered pair listed once.
        dr: (M, 2) minimum-image separations x_j - x_i [a].
        tau, amp0, h0: electrostatic decay rate, amplitude tau/gdot*, gap cutoff.
        tau1, amp1, h1: the same for the overlap repulsion.
        forces: (n, 2) output, overwritten: total interparticle force on each particle.

    Returns:
        sum over pairs of F^{ij}_x (y_j - y_i) [6 pi eta a^3 gdot]: the double
        sum of eq. (7) with each pair counted once (the term is symmetric in i, j).
    """
    for k in range(n):
        forces[k, 0] = 0.0
        forces[k, 1] = 0.0
    virial = 0.0
    for m in range(pi.shape[0]):
        dx = dr[m, 0]
        dy = dr[m, 1]
        r = math.sqrt(dx * dx + dy * dy)
        h = r - 2.0
        f = force_magnitude(h, tau, amp0, h0, tau1, amp1, h1)
        if f == 0.0:
            continue
        # force on i due to j is along r_sep = x_i - x_j = -dr
        fx = -f * dx / r
        fy = -f * dy / r
        i = pi[m]
        j = pj[m]
        forces[i, 0] += fx
        forces[i, 1] += fy
        forces[j, 0] -= fx
        forces[j, 1] -= fy
        virial += fx * dy
    return virial


@njit(cache=True)
def force_magnitude_derivative(h, tau, amp0, h0, tau1, amp1, h1):
    """d/dh of :func:`force_magnitude` [6 pi eta a gdot]; <= 0 (the repulsion weakens with the gap).

    d/dh [amp e^{-tau h}/(1 + e^{-tau h})] = -amp tau s (1 - s) with s the logistic factor.
    A term beyond its cutoff contributes 0, as in :func:`force_magnitude`.
    """
    d = 0.0
    if amp0 > 0.0 and h < h0:
        s = _logistic(tau * h)
        d -= amp0 * tau * s * (1.0 - s)
    if amp1 > 0.0 and h < h1:
        s = _logistic(tau1 * h)
        d -= amp1 * tau1 * s * (1.0 - s)
    return d


@njit(cache=True)
def _pair_stiffness(dx, dy, tau, amp0, h0, tau1, amp1, h1):
    """Stiffness block (kxx, kyy, kxy) = dF_i/dx_i of one pair with separation dr = x_j - x_i.

    F_i = f(h) n with n = -dr/r and h = r - 2, so
    K = f'(h) n n + (f/r)(I - n n). Returns zeros when the force vanishes.
    """
    r = math.sqrt(dx * dx + dy * dy)
    h = r - 2.0
    f = force_magnitude(h, tau, amp0, h0, tau1, amp1, h1)
    if f == 0.0:
        return 0.0, 0.0, 0.0
    fp = force_magnitude_derivative(h, tau, amp0, h0, tau1, amp1, h1)
    nx = -dx / r
    ny = -dy / r
    t = f / r
    return fp * nx * nx + t * (1.0 - nx * nx), fp * ny * ny + t * (1.0 - ny * ny), (fp - t) * nx * ny


@njit(cache=True)
def pair_force_jacobian_kernel(n, pi, pj, dr, tau, amp0, h0, tau1, amp1, h1, jac):
    """Dense Jacobian dF/dx (2N x 2N) of the eq. (6) forces over a pair list.

    Rows/columns are ordered (x_0, y_0, x_1, y_1, ...). For a pair with unit vector
    n = (x_i - x_j)/r, force magnitude f(h) and derivative f'(h), the force on i is
    F_i = f n and its 2 x 2 stiffness block is K = f' n n^T + (f/r)(I - n n^T):
    dF_i/dx_i = dF_j/dx_j = K, dF_i/dx_j = dF_j/dx_i = -K. K is symmetric, so the
    Jacobian is symmetric (conservative central forces).

    Args:
        n: number of particles.
        pi, pj, dr: pair list as for :func:`pair_forces_kernel` (dr = x_j - x_i [a]).
        tau, amp0, h0, tau1, amp1, h1: :attr:`PairForceParams.kernel_constants`.
        jac: (2N, 2N) output, overwritten [6 pi eta a gdot].
    """
    for a in range(2 * n):
        for b in range(2 * n):
            jac[a, b] = 0.0
    for m in range(pi.shape[0]):
        kxx, kyy, kxy = _pair_stiffness(dr[m, 0], dr[m, 1], tau, amp0, h0, tau1, amp1, h1)
        if kxx == 0.0 and kyy == 0.0 and kxy == 0.0:
            continue
        i2 = 2 * pi[m]
        j2 = 2 * pj[m]
        for q in range(4):
            a = i2 if q == 0 or q == 2 else j2
            b = i2 if q == 0 or q == 3 else j2
            sgn = 1.0 if q < 2 else -1.0
            jac[a, b] += sgn * kxx
            jac[a + 1, b + 1] += sgn * kyy
            jac[a, b + 1] += sgn * kxy
            jac[a + 1, b] += sgn * kxy


@njit(cache=True)
def pair_force_shift_rate_kernel(n, pi, pj, dr, shift, tau, amp0, h0, tau1, amp1, h1, out):
    """dF/dt at fixed positions when pair m's separation grows by ``shift[m]`` (x only) per unit time.

    Lees–Edwards: the image of j used by a pair across the y boundary moves in x by
    ``shift = n_y h_y`` per unit strain (0 for pairs inside the cell), so
    dF_i/dt = -K (shift, 0) and dF_j/dt = +K (shift, 0) with K the pair's stiffness
    block (:func:`pair_force_jacobian_kernel`). ``out`` (n, 2) is overwritten.
    """
    for k in range(n):
        out[k, 0] = 0.0
        out[k, 1] = 0.0
    for m in range(pi.shape[0]):
        s = shift[m]
        if s == 0.0:
            continue
        kxx, _, kxy = _pair_stiffness(dr[m, 0], dr[m, 1], tau, amp0, h0, tau1, amp1, h1)
        i = pi[m]
        j = pj[m]
        out[i, 0] -= kxx * s
        out[i, 1] -= kxy * s
        out[j, 0] += kxx * s
        out[j, 1] += kxy * s


def pair_force_jacobian(n: int, i: np.ndarray, j: np.ndarray, dr: np.ndarray,
                        params: PairForceParams) -> np.ndarray:
    """Dense (2N, 2N) Jacobian dF/dx of eq. (6) over a pair list (see :func:`pair_force_jacobian_kernel`).

    Args:
        n: number of particles.
        i, j: pair indices (each unordered pair once), dr: (M, 2) separations x_j - x_i [a].
        params: the two terms of eq. (6).

    Returns:
        Symmetric (2N, 2N) array [6 pi eta a gdot]; zero when no term is active.
    """
    jac = np.zeros((2 * n, 2 * n))
    tau, a0, h0, tau1, a1, h1 = params.kernel_constants
    if (a0 == 0 and a1 == 0) or len(i) == 0:
        return jac
    pair_force_jacobian_kernel(
        n,
        np.ascontiguousarray(i, dtype=np.int64),
        np.ascontiguousarray(j, dtype=np.int64),
        np.ascontiguousarray(dr, dtype=np.float64),
        tau, a0, h0, tau1, a1, h1, jac,
    )
    return jac


@dataclass(frozen=True)
class ForceResult:
    """Interparticle forces of one configuration.

    Attributes:
        forces: (N, 2) force on each particle [6 pi eta a^2 gdot] (torques are zero).
        virial: sum_{alpha<beta} F^{alpha beta}_x (y_beta - y_alpha) [6 pi eta a^3 gdot],
            the pair sum of eq. (7) (multiply by 3 phi_a / N for its viscosity part).
        n_pairs: number of pairs within the force cutoff examined.
    """

    forces: np.ndarray
    virial: float
    n_pairs: int


def pair_forces(n: int, i: np.ndarray, j: np.ndarray, dr: np.ndarray, params: PairForceParams) -> ForceResult:
    """Eq. (6) summed over a given pair list (each unordered pair once, dr = x_j - x_i)."""
    forces = np.zeros((n, 2))
    tau, a0, h0, tau1, a1, h1 = params.kernel_constants
    if (a0 == 0 and a1 == 0) or len(i) == 0:
        return ForceResult(forces, 0.0, int(len(i)))
    virial = pair_forces_kernel(
        n,
        np.ascontiguousarray(i, dtype=np.int64),
        np.ascontiguousarray(j, dtype=np.int64),
        np.ascontiguousarray(dr, dtype=np.float64),
        tau, a0, h0, tau1, a1, h1, forces,
    )
    return ForceResult(forces, float(virial), int(len(i)))


def interparticle_forces(positions: np.ndarray, box, strain: float, params: PairForceParams) -> ForceResult:
    """Eq. (6) for all pairs of a Lees–Edwards cell, with minimum images.

    Args:
        positions: (N, 2) particle centres [a].
        box: :class:`sdrepro.box.LeesEdwardsBox`.
        strain: accumulated strain (sets the Lees–Edwards offset).
        params: the two terms of eq. (6).

    Returns:
        :class:`ForceResult`; all zero (and no pair search) when no term is active.
    """
    positions = np.asarray(positions, dtype=float)
    n = positions.shape[0]
    if not params.active:
        return ForceResult(np.zeros((n, 2)), 0.0, 0)
    from sdrepro.neighbors import pairs_within

    i, j, dr = pairs_within(positions, box, strain, params.range_cutoff)
    return pair_forces(n, i, j, dr, params)
