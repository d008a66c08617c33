"""Linear stability of a sliding layer (paper section 3.3, eqs. 10-19, figures 11-13).

The model of Dratler, Schowalter & Hoffman (1997) section 3.3: a single string
of equal spheres at ``y = 0`` in the simple shear ``u∞ = (y, 0, 0)``, with two
particles per period (eq. 10: ``x_{i+2} = x_i + 2 R0``, ``y_{i+2} = y_i``,
equal velocities), ``R0 = (pi/phi_a)^(1/2)``. Particle 1's neighbours are
particle 2 and the image of 2 at ``x_2 − 2 R0``; particle 2's are particle 1
and the image of 1 at ``x_1 + 2 R0``. Two distinct pairs therefore enter:

* pair A: particle 1 and particle 2, separation ``Δ_A = p_2 − p_1``;
* pair B: particle 1 and the image of 2, ``Δ_B = p_2 − p_1 − (2 R0, 0)``
  (the same pair as particle 2 and the image of 1, translated).

Hydrodynamics (eq. 11): the isolated-sphere resistance plus the lubrication
interaction of each pair, including the strain couplings G̃, H̃. Units are the
SD units of the package (lengths by a, time by 1/gdot, velocities by gdot a,
forces by 6 pi eta a² gdot, torques by 6 pi eta a³ gdot). Resistance
convention (docs/theory.md §1.2, §5): loads on the fluid ``ℱ = R·𝒰`` with
``𝒰 = (U − U∞, Ω − Ω∞, −E∞)``, so force- and torque-free particles obey
``R_VV · V = R_VE · ℰ + F_p`` with ``V = (U − U∞, Ω − Ω∞)`` per particle and
``ℰ = (0, 1/√2, 0)`` in the basis (e1, e2, e3) — the paper's eqs. (16)-(17).

Rotation readings (:data:`ROTATION_READINGS`). Eq. (11) is written with forces
*and torques* on both particles, but eqs. (15)-(17) use 4-component vectors,
``x̂ = (x1, y1, x2, y2)``, ``û``, ``F̂_h`` and a 4 × 4 ``R_ij`` (i = 1…4), with
"angular positions are neglected". Two readings follow:

* ``"translational"`` (default): the literal 4 × 4 of eqs. (15)-(17). Only the
  translational (A) block of the resistance and the translational part of B
  (the G̃ couplings) enter; the particles' rotation is not solved for and is
  taken as the flow's, ``ω = ω∞`` (so the B̃ columns multiply zero and the
  torque rows are not imposed): ``û = û∞ + A⁻¹(B_F + F̂_p)``;
* ``"torque_free"``: the rotations are unknowns and eliminated by the torque
  balance ("as in the simulations, particles are assumed to be force- and
  torque-free"), a 6 × 6 solve per pair whose translational part is returned.

Which reading is the default, and why: the text of eqs. (15)-(17) writes
every vector and R with four components (i = 1…4), which is only the
translational block, and the numbers decide between the two: with every
lubrication form of the sensitivity table, the translational reading gives
critical rates of 38.8 (near-field forms, the default), 40.3 (exact minus
isolated) and 46.0 1/s (singular terms), the paper's "≈ 40 1/s (γ̇* ≈ 26.3)"
within its band, against 64.4, 67.7 and 80.4 1/s torque-free (none in band);
R2B − R2B∞ gives 74.9 and 87.4. The lubrication default was chosen before
this comparison, on the text alone (below), and is not changed by it; the
numbers are measured (``make stability``, tests), not fitted.

Electrostatics:

* within the layer, the first (Derjaguin) term of eq. (6) between each pair,
  ``F^{αβ} = (tau/gdot*) e^{−tau h}/(1 + e^{−tau h}) r̂_{βα}``, ``h = r − 2``
  (the overlap term is neglected, as the paper does in section 3.3);
* the adjacent layers at ``y = ±R0``, time averaged, eqs. (12)-(14):
  ``F_y = (2/gdot*) (y/R0) I`` with ``I = ∫_{−R0/2}^{R0/2} g_y(x, 0) dx``
  (``g`` the integrand of eq. 12; the paper gives ``I = −29.653358 R0``);
  ``F_x = 0``. The O(y³) terms of (14) are dropped, as in the paper.

The motion equations (15) ``dx̂/dt = û(x̂)`` with ``x̂ = (x1, y1, x2, y2)``
are linearised (eq. 18) about the base state ``x̂_b = (0, 0, R0, 0)``; the
eigenpairs of the 4 × 4 coefficient matrix are the growth rates σ and mode
shapes of eq. (19).

Because ``R`` does not depend on ``gdot*``, the coefficient matrix is exactly
``J(gdot*) = J_h + J_f / gdot*`` (hydrodynamic part + unit-strength force
part); :class:`LayerJacobian` stores both.

Structure of the spectrum (derived here, tested in ``tests/test_stability.py``):

* a uniform translation in x, ``(1, 0, 1, 0)``, changes no separation and, as
  ``u∞`` depends on y only, no velocity: it is an exact null vector of J
  (the neutral mode of the paper, σ = 0 for every shear rate);
* the base state is invariant under the point reflection about the midpoint
  of particles 1 and 2 (which maps the shear flow and the adjacent-layer
  force onto themselves and swaps 1 and 2), so J is block diagonal in the
  "translation" subspace ``(a, b, a, b)`` and the "pair" subspace
  ``(a, b, −a, −b)``; the doublet-forming mode of figure 13 lives in the
  latter, which is why the two members move by exactly equal amounts;
* the mirror x -> −x maps the base state onto itself and reverses the shear,
  i.e. (Stokes flow being reversible) reverses every velocity: the
  hydrodynamic pair block is therefore purely off-diagonal and the force
  block diagonal, ``[[f/gdot*, c1], [c2, k/gdot*]]`` in the (pair-x, pair-y)
  basis; its determinant vanishes — a pair mode crosses zero — at
  ``gdot_c* = (f k / (c1 c2))^½`` (:func:`pair_block`). Here f < 0 is the
  in-layer repulsion restoring pair-x (eq. 6), k < 0 the net restoring of
  pair-y (adjacent layers, eq. 14, minus the sideways push of the
  neighbours), ``c1 = ∂u_x/∂y`` (shear advection minus hydrodynamic
  entrainment, a small difference of O(1) terms) and ``c2 = ∂u_y/∂x`` (the
  lubrication-induced transverse drift of a closer pair). Without the
  in-layer repulsion (f = 0) the layer is unstable at every shear rate.

Lubrication models. The paper's tensors were never published ("available
from the JFM editorial office"), so the "lubrication interaction" of a pair is
a choice; :data:`LUBRICATION_MODELS` holds the defensible readings (each a
:class:`ScalarProvider` of the pair part of the 22 two-sphere scalars, added
to the isolated-sphere resistance):

* ``"singular"``: the singular terms ``g1/ξ + g2 ln(1/ξ)`` only;
* ``"near_field"`` (default): the full near-field forms of Jeffrey & Onishi
  (1984) as given in Kim & Karrila (1991) chapter 11,
  ``g1/ξ + g2 ln(1/ξ) + F0 + g3 ξ ln(1/ξ)``, minus the isolated-sphere part;
* ``"exact_minus_r2binf"``: the exact two-sphere functions minus the two-body
  far field (R2B − R2B∞, the SD lubrication correction);
* ``"exact_minus_isolated"``: the exact two-sphere functions minus the
  isolated sphere (pairwise-additive exact two-body resistance).

Why ``"near_field"`` is the default: the paper says the force on each
particle is "the force that would exist if that particle were alone in the
fluid, plus contributions due to lubrication interactions with its two nearest
neighbours", with tensors that are "adaptations of quantities presented in Kim
& Karrila (1991), with a correction given by Ladd (1990)". The quantities Kim
& Karrila present for close pairs are the near-field (lubrication) asymptotic
forms of Jeffrey & Onishi with their O(1) constants; the isolated-sphere part
must then be taken out of the "11" functions so that the isolated-sphere drag
is not counted three times; and "detailed expressions" suggests closed forms
rather than the exact twin-multipole series. The singular-only reading drops
the O(1) constants that Kim & Karrila do give; the R2B − R2B∞ reading is the
SD lubrication correction, which the paper uses in its simulations but does
not describe here (the far field is expressly excluded by "alone in the fluid
plus lubrication"). No reading was tuned towards the paper's 40 s⁻¹.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np
from scipy.integrate import quad
from scipy.optimize import brentq

from sdrepro.forces import derjaguin as _derjaguin
from sdrepro.hydro.pair_blocks import pair_resistance_blocks
from sdrepro.hydro.pair_correction import ISOLATED_SCALARS
from sdrepro.hydro.two_sphere import SCALAR_NAMES, SINGULAR_COEFFICIENTS
from sdrepro.parameters import lattice_spacing, paper_values

__all__ = [
    "ScalarProvider",
    "SingularProvider",
    "NearFieldProvider",
    "FunctionProvider",
    "LUBRICATION_MODELS",
    "DEFAULT_LUBRICATION",
    "ROTATION_READINGS",
    "DEFAULT_ROTATION",
    "lubrication_provider",
    "adjacent_layer_integral",
    "adjacent_layer_integral_check",
    "SlidingLayer",
    "LayerJacobian",
    "fd_jacobian",
    "Modes",
    "modes",
    "compare_jacobians",
    "critical_gdot_star",
    "SweepResult",
    "sweep",
    "StabilityMap",
    "stability_map",
    "critical_shear_rate_si",
    "sensitivity_table",
    "stability_summary",
    "sign_pattern_ok",
    "pair_block",
]

#: Number of two-sphere scalar functions (SCALAR_NAMES of ``two_sphere``).
N_SCALARS = 22

#: Imposed strain in the orthonormal basis (e1, e2, e3): E∞_xy = 1/2 gives
#: E2 = e2:E∞ = 1/√2 (docs/theory.md §1.6; package conventions).
STRAIN_VECTOR = np.array([0.0, 1.0 / math.sqrt(2.0), 0.0])

#: Generator of in-plane rotations acting on a per-particle 6-vector
#: (U_x, U_y, Ω_z, E1, E2, E3): U turns by θ, (E1, E2) by 2θ, Ω_z and E3 are
#: invariant. A pair block at angle θ is Q(θ) B(0) Q(θ)ᵀ with Q = exp(θ K), so
#: dB/dθ = K B − B K (exact; tested against the lift).
_J2 = np.array([[0.0, -1.0], [1.0, 0.0]])
ROTATION_GENERATOR = np.zeros((6, 6))
ROTATION_GENERATOR[0:2, 0:2] = _J2
ROTATION_GENERATOR[3:5, 3:5] = 2.0 * _J2



# --------------------------------------------------------------------------
# Scalar providers: the pair part of the 22 scalars and its r-derivative.
# --------------------------------------------------------------------------
class ScalarProvider(Protocol):
    """The pair ("lubrication") part of the 22 two-sphere scalars.

    ``values(r)`` and ``derivatives(r)`` return ``(22,)`` arrays in
    ``SCALAR_NAMES`` order, K&K normalisation, at centre distance ``r`` [a];
    the isolated-sphere resistance is added separately by the model.
    """

    name: str
    description: str
    derivative_method: str

    def values(self, r: float) -> np.ndarray: ...

    def derivatives(self, r: float) -> np.ndarray: ...


def _gap(r: float) -> float:
    xi = float(r) - 2.0
    if not xi > 0.0:
        raise ValueError(
            f"centre distance r = {r!r} is at or inside contact; the layer model needs r > 2 "
            "(choose phi_a < pi/4 so that R0 = (pi/phi_a)^0.5 > 2)"
        )
    return xi


def _coefficient_array(index: int) -> np.ndarray:
    return np.array([float(SINGULAR_COEFFICIENTS[k][index]) for k in SCALAR_NAMES])


@dataclass(frozen=True)
class SingularProvider:
    """Reading (a): the singular terms ``g1/ξ + g2 ln(1/ξ)`` of each function.

    Coefficients: ``two_sphere.SINGULAR_COEFFICIENTS`` (Jeffrey & Onishi 1984
    eqs. 3.19, 4.16, 5.6, 7.10; Jeffrey 1992; equal spheres). The derivative
    ``−g1/ξ² − g2/ξ`` is analytic.
    """

    name: str = "singular"
    description: str = "leading singular terms g1/xi + g2 ln(1/xi) only"
    derivative_method: str = "analytic"
    g1: np.ndarray = field(default_factory=lambda: _coefficient_array(0), repr=False)
    g2: np.ndarray = field(default_factory=lambda: _coefficient_array(1), repr=False)

    def values(self, r: float) -> np.ndarray:
        xi = _gap(r)
        return self.g1 / xi + self.g2 * math.log(1.0 / xi)

    def derivatives(self, r: float) -> np.ndarray:
        xi = _gap(r)
        return -self.g1 / xi**2 - self.g2 / xi


@dataclass(frozen=True)
class NearFieldProvider:
    """Reading (b), the default: the near-field forms minus the isolated sphere.

    Values: ``two_sphere.resistance_scalars(r, form="lubrication")`` (Jeffrey &
    Onishi 1984 / Jeffrey 1992 near-field forms
    ``g1/ξ + g2 ln(1/ξ) + F0 + g3 ξ ln(1/ξ)``) minus :data:`ISOLATED_SCALARS`.
    Derivative: analytic, ``−g1/ξ² − g2/ξ + g3 (ln(1/ξ) − 1)`` with the public
    coefficients (the constant F0 drops out); a test checks it against a
    numerical derivative of ``resistance_scalars`` so that a change of the form
    is caught.
    """

    name: str = "near_field"
    description: str = (
        "near-field forms g1/xi + g2 ln(1/xi) + F0 + g3 xi ln(1/xi) minus the isolated sphere"
    )
    derivative_method: str = "analytic"
    g1: np.ndarray = field(default_factory=lambda: _coefficient_array(0), repr=False)
    g2: np.ndarray = field(default_factory=lambda: _coefficient_array(1), repr=False)
    g3: np.ndarray = field(default_factory=lambda: _coefficient_array(2), repr=False)

    def values(self, r: float) -> np.ndarray:
        _gap(r)
        from sdrepro.hydro.two_sphere import scalar_table

        return scalar_table(np.array([float(r)]), "lubrication")[0] - ISOLATED_SCALARS

    def derivatives(self, r: float) -> np.ndarray:
        xi = _gap(r)
        log_inv = math.log(1.0 / xi)
        return -self.g1 / xi**2 - self.g2 / xi + self.g3 * (log_inv - 1.0)


def richardson_derivative(fn: Callable[[float], np.ndarray], r: float, step: float,
                          levels: int = 4) -> np.ndarray:
    """Derivative of a vector function of one variable by Richardson extrapolation.

    Central differences with steps ``step, step/2, …`` combined in a Neville
    tableau (error O(step^(2·levels)) for smooth functions). Used only for
    scalar functions that offer no analytic derivative (the exact two-sphere
    series and R2B∞); the resulting Jacobian is labelled accordingly.

    Args:
        fn: function ``r -> (n,)``.
        r: evaluation point.
        step: largest half-step (keep well below the distance to a singularity).
        levels: number of step halvings.
    """
    table = []
    h = step
    for _ in range(levels):
        table.append((np.asarray(fn(r + h)) - np.asarray(fn(r - h))) / (2.0 * h))
        h /= 2.0
    for k in range(1, levels):
        factor = 4.0**k
        table = [(factor * table[i + 1] - table[i]) / (factor - 1.0) for i in range(len(table) - 1)]
    return table[0]


@dataclass(frozen=True)
class FunctionProvider:
    """A pair part built as ``minuend(r) − subtrahend(r)`` from black-box scalars.

    Args:
        name, description: labels.
        minuend: ``r -> (22,)`` scalars (e.g. the exact two-sphere functions).
        subtrahend: ``r -> (22,)`` scalars removed (isolated sphere, R2B∞).
    The derivative is numerical (:func:`richardson_derivative`, step ξ/8),
    since the underlying functions offer none; ``derivative_method`` says so.
    """

    name: str
    description: str
    minuend: Callable[[float], np.ndarray]
    subtrahend: Callable[[float], np.ndarray]
    derivative_method: str = "richardson (numerical, ~1e-10 relative)"

    def values(self, r: float) -> np.ndarray:
        _gap(r)
        return np.asarray(self.minuend(r), dtype=float) - np.asarray(self.subtrahend(r), dtype=float)

    def derivatives(self, r: float) -> np.ndarray:
        xi = _gap(r)
        return richardson_derivative(self.values, float(r), step=min(xi / 8.0, 0.05))


def _exact_scalars(r: float) -> np.ndarray:
    from sdrepro.hydro.two_sphere import scalar_table

    return scalar_table(np.array([float(r)]), "exact")[0]


def _isolated_scalars(r: float) -> np.ndarray:
    return ISOLATED_SCALARS


def _r2b_inf_scalars(r: float) -> np.ndarray:
    from sdrepro.hydro.two_body_far import r2b_inf_scalars

    values = r2b_inf_scalars(float(r))
    return np.array([float(values[k]) for k in SCALAR_NAMES])


def _make_exact_minus_r2binf() -> ScalarProvider:
    return FunctionProvider(
        name="exact_minus_r2binf",
        description="exact two-sphere functions minus the two-body far field (R2B - R2Binf)",
        minuend=_exact_scalars,
        subtrahend=_r2b_inf_scalars,
    )


def _make_exact_minus_isolated() -> ScalarProvider:
    return FunctionProvider(
        name="exact_minus_isolated",
        description="exact two-sphere functions minus the isolated sphere (pairwise additive)",
        minuend=_exact_scalars,
        subtrahend=_isolated_scalars,
    )


#: The readings of "lubrication interactions with the two nearest neighbours"
#: (section 3.3): name -> factory of a :class:`ScalarProvider`.
LUBRICATION_MODELS: dict[str, Callable[[], ScalarProvider]] = {
    "singular": SingularProvider,
    "near_field": NearFieldProvider,
    "exact_minus_r2binf": _make_exact_minus_r2binf,
    "exact_minus_isolated": _make_exact_minus_isolated,
}

#: The reading that follows the paper's text most closely (module docstring).
DEFAULT_LUBRICATION = "near_field"

#: The two readings of the particles' rotation in eqs. (15)-(17) (section 3.3):
#: name -> description. See the module docstring, "Rotation readings".
ROTATION_READINGS: dict[str, str] = {
    "torque_free": "rotations solved for and eliminated (6 x 6 per pair: U and Omega, torque-free)",
    "translational": "literal 4 x 4 of eqs. (15)-(17): translational blocks of R and B only, "
                     "omega = omega_inf (rotation not solved for)",
}

#: The rotation reading of the default model (module docstring, "Which reading").
DEFAULT_ROTATION = "translational"


def lubrication_provider(model: str | ScalarProvider = DEFAULT_LUBRICATION) -> ScalarProvider:
    """A :class:`ScalarProvider` from a name of :data:`LUBRICATION_MODELS` (or itself)."""
    if isinstance(model, str):
        if model not in LUBRICATION_MODELS:
            raise ValueError(
                f"lubrication model {model!r} is not known; use one of {sorted(LUBRICATION_MODELS)}"
            )
        return LUBRICATION_MODELS[model]()
    for attr in ("values", "derivatives", "name"):
        if not hasattr(model, attr):
            raise ValueError(f"lubrication model must be a name or a ScalarProvider (missing {attr!r})")
    return model


# --------------------------------------------------------------------------
# Electrostatics: eq. (6) first term and the adjacent layers, eqs. (12)-(14).
# --------------------------------------------------------------------------
def _adjacent_integrand_dy(x: float, tau: float, R0: float) -> float:
    """``g_y(x, 0)``: the y'-derivative of the integrand g of eq. (12) at y' = 0.

    With ``ρ = (x² + (y' − R0)²)^½``, ``h = ρ − 2``, ``f = tau/(1 + e^{tau h})``
    and ``g = f(h) (y' − R0)/ρ``: ``g_y(x, 0) = f'(h) R0²/ρ² + f(h) x²/ρ³``.
    """
    rho = math.hypot(x, R0)
    f, fp = _derjaguin(rho - 2.0, tau)
    return float(fp * R0**2 / rho**2 + f * x**2 / rho**3)


def _check_positive(name: str, value: float) -> float:
    if not (isinstance(value, (int, float, np.floating)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    return float(value)


def adjacent_layer_integral(tau: float, R0: float) -> float:
    """The integral of eq. (14), ``I = ∫_{−R0/2}^{R0/2} g_y(x, 0) dx``.

    ``I/R0`` is the paper's number; ``2 I/(R0 gdot*)`` is the y-force per unit
    y-displacement [6 pi eta a gdot] exerted by both adjacent layers.

    Evaluated with ``scipy.integrate.quad`` on the analytic derivative of the
    integrand (relative tolerance 1e-13). The paper's value for tau = 47.656,
    R0 = (pi/0.74)^½ is ``−29.653358 R0`` (section 3.3). The limits ±R0/2 are
    the paper's (one period of the adjacent row); the neglected tails change
    ``I/R0`` by about 1.4e-6 relative at the paper's parameters.

    Args:
        tau: dimensionless inverse Debye length ``a κ`` [-].
        R0: layer spacing [a].
    """
    tau = _check_positive("tau", tau)
    R0 = _check_positive("R0", R0)
    value, _ = quad(_adjacent_integrand_dy, 0.0, R0 / 2.0, args=(tau, R0),
                    epsabs=0.0, epsrel=1e-13, limit=200)
    return 2.0 * value  # the integrand is even in x


def adjacent_layer_integral_check(tau: float, R0: float, dy: float = 1e-3) -> float:
    """A second, independent evaluation of the eq. (14) integral.

    Differentiates the combined force of eqs. (12) + (13) with respect to y'
    instead of differentiating the integrand: ``∫[g(x, y') − g(x, −y')] dx``
    (each integral by adaptive quad over the whole interval, relative
    tolerance 5e-14) is differentiated at ``y' = 0`` by central differences
    with steps ``dy, dy/2, dy/4, dy/8`` combined by Richardson extrapolation
    (:func:`richardson_derivative`), then halved. Agrees with
    :func:`adjacent_layer_integral` to ~1e-11 relative (tested to 1e-9).
    """
    tau = _check_positive("tau", tau)
    R0 = _check_positive("R0", R0)

    def g(x: float, yp: float) -> float:
        dyr = yp - R0
        rho = math.hypot(x, dyr)
        f, _ = _derjaguin(rho - 2.0, tau)
        return float(f * dyr / rho)

    def combined(yp: float) -> np.ndarray:
        # (12) + (13) times gdot* R0: odd in y', derivative 2 I at y' = 0.
        upper, _ = quad(g, -R0 / 2.0, R0 / 2.0, args=(yp,), epsabs=0.0, epsrel=5e-14, limit=400)
        lower, _ = quad(g, -R0 / 2.0, R0 / 2.0, args=(-yp,), epsabs=0.0, epsrel=5e-14, limit=400)
        return np.array([upper - lower])

    return float(richardson_derivative(combined, 0.0, step=dy, levels=4)[0]) / 2.0


# --------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------
def _pair_blocks(values: np.ndarray, d: np.ndarray):
    """(R11, R12, R21, R22) 6 × 6 SD blocks from 22 scalars (linear in them)."""
    return pair_resistance_blocks(values[0::2], values[1::2], d)


def _embed(blocks) -> np.ndarray:
    """12 × 12 matrix [(U,Ω,E)_1, (U,Ω,E)_2] of one pair's four blocks."""
    R11, R12, R21, R22 = blocks
    M = np.empty((12, 12))
    M[:6, :6] = R11
    M[:6, 6:] = R12
    M[6:, :6] = R21
    M[6:, 6:] = R22
    return M


_KIN12 = np.r_[0:3, 6:9]      # kinematic DOF of the 12-vector
_STRAIN12 = np.r_[3:6, 9:12]  # strain DOF of the 12-vector
_TRANS = np.array([0, 1, 3, 4])  # translational entries of the 6-vector V


@dataclass(frozen=True)
class SlidingLayer:
    """The two-particle layer model of section 3.3 (eqs. 10-17).

    Attributes:
        tau: inverse Debye length ``a κ`` [-] (paper: 47.656).
        phi_a: areal fraction [-]; sets ``R0 = (pi/phi_a)^½`` [a] (paper: 0.74).
        lubrication: a name of :data:`LUBRICATION_MODELS` or a provider.
        include_in_layer_force: eq. (6) first term between neighbours (paper: yes).
        include_adjacent_layers: eqs. (12)-(14) (paper: yes).
        rotation: a name of :data:`ROTATION_READINGS`: ``"torque_free"``
            (rotations solved for and eliminated, 6 unknowns) or
            ``"translational"`` (the literal 4 × 4 reading of eqs. 15-17,
            ω = ω∞, translational blocks only).

    Derived (set at construction): ``R0``, ``provider``, ``integral``
    (eq. 14, [a]) and ``adjacent_stiffness = 2 I/R0`` (the y-force per unit
    displacement times gdot*, eq. 14).
    """

    tau: float = paper_values().tau
    phi_a: float = paper_values().phi_a
    lubrication: str | ScalarProvider = DEFAULT_LUBRICATION
    include_in_layer_force: bool = True
    include_adjacent_layers: bool = True
    rotation: str = DEFAULT_ROTATION
    R0: float = field(init=False)
    provider: ScalarProvider = field(init=False, repr=False)
    integral: float = field(init=False)
    adjacent_stiffness: float = field(init=False)

    def __post_init__(self):
        _check_positive("tau", self.tau)
        if not (isinstance(self.phi_a, (int, float)) and 0.0 < self.phi_a < math.pi / 4.0):
            raise ValueError(
                f"phi_a must be in (0, pi/4) so that neighbours in the layer do not touch "
                f"(R0 = (pi/phi_a)^0.5 > 2); got {self.phi_a!r}"
            )
        if self.rotation not in ROTATION_READINGS:
            raise ValueError(f"rotation reading {self.rotation!r} is not known; use one of "
                             f"{sorted(ROTATION_READINGS)}")
        R0 = lattice_spacing(self.phi_a)
        object.__setattr__(self, "R0", R0)
        object.__setattr__(self, "provider", lubrication_provider(self.lubrication))
        integral = adjacent_layer_integral(self.tau, R0)
        object.__setattr__(self, "integral", integral)
        object.__setattr__(self, "adjacent_stiffness", 2.0 * integral / R0)

    # -- geometry ----------------------------------------------------------
    @property
    def base_state(self) -> np.ndarray:
        """``x̂_b = (0, 0, R0, 0)`` [a] (section 3.3)."""
        return np.array([0.0, 0.0, self.R0, 0.0])

    def pair_separations(self, xhat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``Δ_A = p2 − p1`` and ``Δ_B = p2 − p1 − (2 R0, 0)`` [a]."""
        x = np.asarray(xhat, dtype=float)
        delta = np.array([x[2] - x[0], x[3] - x[1]])
        return delta, delta - np.array([2.0 * self.R0, 0.0])

    # -- assembly ----------------------------------------------------------
    def _pair_terms(self, delta: np.ndarray, with_derivatives: bool):
        """12 × 12 pair resistance (pair part only) and, optionally, d/dΔ (2, 12, 12)."""
        r = math.hypot(delta[0], delta[1])
        d = delta / r
        vals = self.provider.values(r)
        blocks = _embed(_pair_blocks(vals, d))
        if not with_derivatives:
            return blocks, None
        dr_blocks = _embed(_pair_blocks(self.provider.derivatives(r), d))
        K = np.kron(np.eye(2), ROTATION_GENERATOR)
        dtheta_blocks = K @ blocks - blocks @ K
        c, s = d
        # r = |Δ|, θ = atan2(Δy, Δx): ∂r/∂Δ = (c, s), ∂θ/∂Δ = (−s, c)/r.
        dM = np.empty((2, 12, 12))
        dM[0] = c * dr_blocks - (s / r) * dtheta_blocks
        dM[1] = s * dr_blocks + (c / r) * dtheta_blocks
        return blocks, dM

    def _electrostatic_pair(self, delta: np.ndarray, with_derivatives: bool):
        """Unit-strength in-layer force on particle 2 of a pair (= −force on 1) and d/dΔ."""
        r = math.hypot(delta[0], delta[1])
        d = delta / r
        f, fp = _derjaguin(r - 2.0, self.tau)
        force = float(f) * d
        if not with_derivatives:
            return force, None
        dd = np.outer(d, d)
        jac = float(fp) * dd + (float(f) / r) * (np.eye(2) - dd)  # jac[i, k] = ∂F_i/∂Δ_k
        return force, jac

    def _system(self, xhat: np.ndarray, with_derivatives: bool = False):
        """R_VV (6 × 6), b_h = R_VE ℰ (6), b_f (6, unit-strength forces) and derivatives.

        Derivatives (if requested) are with respect to x̂ = (x1, y1, x2, y2):
        dR (4, 6, 6), db_h (4, 6), db_f (4, 6).
        """
        # Isolated spheres: the "11" blocks of the isolated scalars, zero "12" block.
        R_full = _embed(_pair_blocks(ISOLATED_SCALARS, np.array([1.0, 0.0])))
        dR_full = np.zeros((4, 12, 12))
        force = np.zeros(6)
        dforce = np.zeros((4, 6))
        # ∂Δ/∂x̂: Δ = (x2 − x1, y2 − y1) for both pairs.
        ddelta = np.array([[-1.0, 0.0], [0.0, -1.0], [1.0, 0.0], [0.0, 1.0]])  # [j, k] = ∂Δ_k/∂x̂_j
        for delta in self.pair_separations(xhat):
            M, dM = self._pair_terms(delta, with_derivatives)
            R_full += M
            if with_derivatives:
                dR_full += np.einsum("jk,kab->jab", ddelta, dM)
            if self.include_in_layer_force:
                f2, jac = self._electrostatic_pair(delta, with_derivatives)
                force[3:5] += f2
                force[0:2] -= f2
                if with_derivatives:
                    dF2 = ddelta @ jac.T  # [j, i] = ∂F2_i/∂x̂_j
                    dforce[:, 3:5] += dF2
                    dforce[:, 0:2] -= dF2
        if self.include_adjacent_layers:
            x = np.asarray(xhat, dtype=float)
            force[1] += self.adjacent_stiffness * x[1]
            force[4] += self.adjacent_stiffness * x[3]
            if with_derivatives:
                dforce[1, 1] += self.adjacent_stiffness
                dforce[3, 4] += self.adjacent_stiffness
        strain = np.concatenate([STRAIN_VECTOR, STRAIN_VECTOR])
        # Unknowns: (U, Ω) of both particles (torque-free), or U only with
        # Ω − Ω∞ = 0 (translational reading: the Ω columns multiply zero and the
        # torque rows are not imposed, so both are dropped).
        kin = _KIN12 if self.rotation == "torque_free" else _KIN12[_TRANS]
        R_vv = R_full[np.ix_(kin, kin)]
        b_h = R_full[np.ix_(kin, _STRAIN12)] @ strain
        if self.rotation != "torque_free":
            force = force[_TRANS]
            dforce = dforce[:, _TRANS]
        if not with_derivatives:
            return R_vv, b_h, force, None
        dR_vv = dR_full[:, kin][:, :, kin]
        db_h = dR_full[:, kin][:, :, _STRAIN12] @ strain
        return R_vv, b_h, force, (dR_vv, db_h, dforce)

    @property
    def _out(self) -> np.ndarray:
        """Indices of (U1x, U1y, U2x, U2y) in the unknown vector of :meth:`_system`."""
        return _TRANS if self.rotation == "torque_free" else np.arange(4)

    def velocities(self, xhat: np.ndarray, gdot_star: float) -> np.ndarray:
        """``û = û∞ + R⁻¹(B + F̂_p)`` (eq. 17): translational velocities (4,) [gdot a].

        Args:
            xhat: ``(x1, y1, x2, y2)`` [a].
            gdot_star: dimensionless shear rate of eq. (6) [-].
        """
        gdot_star = _check_positive("gdot_star", gdot_star)
        xhat = np.asarray(xhat, dtype=float)
        R_vv, b_h, force, _ = self._system(xhat)
        V = np.linalg.solve(R_vv, b_h + force / gdot_star)
        return np.array([xhat[1], 0.0, xhat[3], 0.0]) + V[self._out]

    def jacobian(self, xhat: np.ndarray | None = None) -> "LayerJacobian":
        """Exact coefficient matrix of eq. (18), split as ``J_h + J_f/gdot*``.

        Differentiates eq. (17) analytically, ``dV = R⁻¹(db − dR V)``; the
        resistance is differentiated through its scalar functions (derivative
        from the provider: analytic for the default) and the exact rotation
        generator of the pair blocks. Electrostatic terms are analytic.

        Args:
            xhat: state to linearise about (default: the base state).
        """
        xhat = self.base_state if xhat is None else np.asarray(xhat, dtype=float)
        R_vv, b_h, force, (dR, db_h, dforce) = self._system(xhat, with_derivatives=True)
        V_h = np.linalg.solve(R_vv, b_h)
        V_f = np.linalg.solve(R_vv, force)
        J_h = np.zeros((4, 4))
        J_f = np.zeros((4, 4))
        for j in range(4):
            J_h[:, j] = np.linalg.solve(R_vv, db_h[j] - dR[j] @ V_h)[self._out]
            J_f[:, j] = np.linalg.solve(R_vv, dforce[j] - dR[j] @ V_f)[self._out]
        J_h[0, 1] += 1.0  # û∞ = (y1, 0, y2, 0)
        J_h[2, 3] += 1.0
        return LayerJacobian(hydro=J_h, force=J_f, method=f"analytic ({self.rotation}); scalar "
                             f"derivatives: {self.provider.derivative_method}")


@dataclass(frozen=True)
class LayerJacobian:
    """``J(gdot*) = hydro + force/gdot*`` [gdot] (eq. 18); both parts (4, 4)."""

    hydro: np.ndarray
    force: np.ndarray
    method: str = ""

    def at(self, gdot_star: float) -> np.ndarray:
        """The coefficient matrix at dimensionless shear rate ``gdot_star``."""
        return self.hydro + self.force / _check_positive("gdot_star", gdot_star)


def fd_jacobian(layer: SlidingLayer, gdot_star: float, step: float = 1e-4,
                xhat: np.ndarray | None = None) -> np.ndarray:
    """Fourth-order central finite-difference coefficient matrix (the paper's check).

    ``∂û/∂x̂_j ≈ [−û(x + 2h e_j) + 8 û(x + h e_j) − 8 û(x − h e_j) + û(x − 2h e_j)]/(12 h)``
    with ``h = step`` [a] (paper: Δx_j = 1e-4).
    """
    xhat = layer.base_state if xhat is None else np.asarray(xhat, dtype=float)
    step = _check_positive("step", step)
    J = np.empty((4, 4))
    for j in range(4):
        e = np.zeros(4)
        e[j] = step
        u = [layer.velocities(xhat + k * e, gdot_star) for k in (2, 1, -1, -2)]
        J[:, j] = (-u[0] + 8.0 * u[1] - 8.0 * u[2] + u[3]) / (12.0 * step)
    return J


# --------------------------------------------------------------------------
# Modes
# --------------------------------------------------------------------------
#: Symmetry-adapted basis (columns): x-translation, y-translation, pair-x, pair-y.
SYMMETRY_BASIS = np.array([
    [1.0, 0.0, 1.0, 0.0],
    [0.0, 1.0, 0.0, 1.0],
    [1.0, 0.0, -1.0, 0.0],
    [0.0, 1.0, 0.0, -1.0],
]).T / math.sqrt(2.0)

#: Mode labels, in the order of :attr:`Modes.eigenvalues`.
MODE_LABELS = ("neutral (x translation)", "y translation", "pair, least stable", "pair, most stable")


@dataclass(frozen=True)
class Modes:
    """Eigenpairs of the 4 × 4 coefficient matrix, labelled by symmetry.

    Attributes:
        eigenvalues: (4,) real growth rates σ [gdot] in :data:`MODE_LABELS` order.
        eigenvectors: (4, 4) columns, unit norm, sign fixed so that the
            largest-magnitude component is positive.
        max_imag: largest |Im σ| of the raw eigenvalues (0 for real ones).
        min_separation: smallest |σ_i − σ_j| (simple eigenvalues: > 0).
        block_leak: largest coupling between the translation and pair
            subspaces (0 by symmetry; a consistency measure).
    """

    eigenvalues: np.ndarray
    eigenvectors: np.ndarray
    max_imag: float
    min_separation: float
    block_leak: float

    @property
    def least_stable(self) -> float:
        """Largest σ among the three non-neutral modes [gdot]."""
        return float(max(self.eigenvalues[1:]))

    @property
    def neutral(self) -> float:
        return float(self.eigenvalues[0])


def _fix_sign(v: np.ndarray) -> np.ndarray:
    v = v / np.linalg.norm(v)
    return v if v[np.argmax(np.abs(v))] > 0 else -v


def modes(J: np.ndarray) -> Modes:
    """Eigenpairs of ``J``, labelled: the two translation modes, the two pair modes.

    ``J`` is transformed to :data:`SYMMETRY_BASIS`, where it is block diagonal
    (translation block, pair block); each 2 × 2 block is diagonalised. In the
    translation block the neutral mode is the one of smaller |σ|; the pair
    modes are ordered by decreasing σ.
    """
    J = np.asarray(J, dtype=float)
    if J.shape != (4, 4) or not np.all(np.isfinite(J)):
        raise ValueError(f"J must be a finite 4 x 4 matrix, got shape {J.shape}")
    T = SYMMETRY_BASIS.T @ J @ SYMMETRY_BASIS
    scale = max(np.max(np.abs(T)), 1e-300)
    leak = float(max(np.max(np.abs(T[0:2, 2:4])), np.max(np.abs(T[2:4, 0:2]))) / scale)
    values = []
    vectors = []
    max_imag = 0.0
    for blk, order in ((slice(0, 2), "neutral"), (slice(2, 4), "desc")):
        w, v = np.linalg.eig(T[blk, blk])
        max_imag = max(max_imag, float(np.max(np.abs(w.imag))))
        w = w.real
        v = v.real
        idx = np.argsort(np.abs(w)) if order == "neutral" else np.argsort(-w)
        for i in idx:
            full = np.zeros(4)
            full[blk] = v[:, i]
            values.append(w[i])
            vectors.append(_fix_sign(SYMMETRY_BASIS @ full))
    values = np.array(values)
    seps = [abs(values[i] - values[j]) for i in range(4) for j in range(i + 1, 4)]
    return Modes(values, np.array(vectors).T, max_imag, float(min(seps)), leak)


def compare_jacobians(J_exact: np.ndarray, J_fd: np.ndarray) -> dict:
    """Relative differences of matrices, eigenvalues and eigenvectors (claim S5).

    * matrix: ``max |ΔJ_ij| / max |J_ij|``;
    * eigenvalues: ``max |Δσ_k| / max |σ_k|`` (the neutral σ is ~0, so an
      entrywise relative difference would be meaningless for it);
    * eigenvectors: ``max |Δb|`` of the unit-norm, sign-fixed eigenvectors
      (unit norm: absolute = relative).
    """
    m1, m2 = modes(J_exact), modes(J_fd)
    return {
        "matrix": float(np.max(np.abs(J_exact - J_fd)) / np.max(np.abs(J_exact))),
        "eigenvalues": float(np.max(np.abs(m1.eigenvalues - m2.eigenvalues))
                             / np.max(np.abs(m1.eigenvalues))),
        "eigenvectors": float(np.max(np.abs(m1.eigenvectors - m2.eigenvectors))),
    }


#: Status codes of :func:`critical_gdot_star` (``return_status=True``).
CRITICAL_STATUS = ("ok", "unstable_below_range", "stable_in_range")


def critical_gdot_star(jac: LayerJacobian, lo: float = 1e-3, hi: float = 1e5,
                       n_scan: int = 97, return_status: bool = False):
    """The gdot* where the least stable non-neutral σ crosses zero.

    Scans a log grid on ``[lo, hi]`` for the first sign change of
    :attr:`Modes.least_stable` (from stable to unstable), then refines with
    ``brentq`` (rtol 1e-12): the rate is found by root finding, not read off
    the grid.

    Returns:
        gdot_c* (NaN if there is no crossing in ``[lo, hi]``); with
        ``return_status`` the tuple ``(gdot_c*, status)`` where status is one
        of :data:`CRITICAL_STATUS`: ``"unstable_below_range"`` when the layer
        is already unstable at ``lo`` (gdot_c* < lo), ``"stable_in_range"``
        when it is stable up to ``hi``.
    """
    def sigma(gs: float) -> float:
        return modes(jac.at(gs)).least_stable

    grid = np.geomspace(lo, hi, n_scan)
    values = [sigma(g) for g in grid]
    value, status = float("nan"), "stable_in_range"
    if values[0] >= 0.0:
        status = "unstable_below_range"
    else:
        for k in range(len(grid) - 1):
            if values[k] < 0.0 <= values[k + 1]:
                value = float(brentq(sigma, grid[k], grid[k + 1], xtol=1e-14, rtol=1e-12))
                status = "ok"
                break
    return (value, status) if return_status else value


@dataclass(frozen=True)
class SweepResult:
    """Eigenvalues over a shear-rate sweep (figure 12)."""

    shear_rates: np.ndarray          # (n,) [1/s]
    gdot_star: np.ndarray            # (n,) [-]
    eigenvalues: np.ndarray          # (n, 4) [gdot], MODE_LABELS order
    max_imag: float
    min_separation: float
    neutral_max_abs: float
    critical_gdot_star: float
    critical_shear_rate: float       # [1/s]


def sweep(layer: SlidingLayer, shear_rates: np.ndarray, gdot_star_per_gdot: float | None = None,
          jac: LayerJacobian | None = None) -> SweepResult:
    """Eigenvalues at each shear rate [1/s] and the critical rate (root-found).

    Args:
        layer: the model.
        shear_rates: dimensional shear rates [1/s].
        gdot_star_per_gdot: gdot*/gdot [s] (default: the paper's 0.6575).
        jac: precomputed :meth:`SlidingLayer.jacobian` (optional).
    """
    ratio = paper_values().gdot_star_per_gdot if gdot_star_per_gdot is None else \
        _check_positive("gdot_star_per_gdot", gdot_star_per_gdot)
    rates = np.asarray(shear_rates, dtype=float)
    if rates.ndim != 1 or rates.size == 0 or np.any(~np.isfinite(rates)) or np.any(rates <= 0):
        raise ValueError("shear_rates must be a non-empty 1-D array of positive rates [1/s]")
    jac = layer.jacobian() if jac is None else jac
    ms = [modes(jac.at(ratio * g)) for g in rates]
    gc_star = critical_gdot_star(jac)
    return SweepResult(
        shear_rates=rates,
        gdot_star=ratio * rates,
        eigenvalues=np.array([m.eigenvalues for m in ms]),
        max_imag=max(m.max_imag for m in ms),
        min_separation=min(m.min_separation for m in ms),
        neutral_max_abs=max(abs(m.neutral) for m in ms),
        critical_gdot_star=gc_star,
        critical_shear_rate=gc_star / ratio,
    )


# --------------------------------------------------------------------------
# Critical-shear-rate map (beyond the paper, its conclusion's "tool")
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class StabilityMap:
    """``gdot_c*`` over a grid of (tau, phi_a) (NaN where no crossing is found)."""

    tau: np.ndarray                  # (n_tau,)
    phi_a: np.ndarray                # (n_phi,)
    critical_gdot_star: np.ndarray   # (n_tau, n_phi)
    status: np.ndarray               # (n_tau, n_phi) strings of CRITICAL_STATUS
    lubrication: str


def stability_map(taus: np.ndarray, phis: np.ndarray,
                  lubrication: str | ScalarProvider = DEFAULT_LUBRICATION,
                  rotation: str = DEFAULT_ROTATION) -> StabilityMap:
    """Critical dimensionless shear rate ``gdot_c*(tau, phi_a)``.

    The paper (section 3.3) notes that the problem depends on tau, phi_a and
    gdot* only, so ``gdot_c*`` is a function of (tau, phi_a); a dimensional
    critical rate follows as ``gdot_c = gdot_c* / (gdot*/gdot)`` with
    ``gdot*/gdot = 6 pi eta_s a² / (2 pi eps eps0 psi0²)``
    (:class:`sdrepro.parameters.SuspensionParameters`).
    """
    taus = np.atleast_1d(np.asarray(taus, dtype=float))
    phis = np.atleast_1d(np.asarray(phis, dtype=float))
    provider = lubrication_provider(lubrication)
    if taus.size == 0 or np.any(~np.isfinite(taus)) or np.any(taus <= 0):
        raise ValueError("taus must be positive finite values of a*kappa")
    if phis.size == 0 or np.any(~(phis > 0)) or np.any(phis >= math.pi / 4):
        raise ValueError("phis must be areal fractions in (0, pi/4)")
    out = np.full((taus.size, phis.size), np.nan)
    status = np.empty((taus.size, phis.size), dtype=object)
    for i, tau in enumerate(taus):
        for j, phi in enumerate(phis):
            layer = SlidingLayer(tau=float(tau), phi_a=float(phi), lubrication=provider,
                                 rotation=rotation)
            out[i, j], status[i, j] = critical_gdot_star(layer.jacobian(), return_status=True)
    return StabilityMap(taus, phis, out, status, provider.name)


def critical_shear_rate_si(params, lubrication: str | ScalarProvider = DEFAULT_LUBRICATION,
                           use_table_tau: bool = True, rotation: str = DEFAULT_ROTATION) -> dict:
    """Critical shear rate [1/s] of a suspension given in SI units (Table-1 style).

    Args:
        params: :class:`sdrepro.parameters.SuspensionParameters`.
        lubrication: lubrication model.
        use_table_tau: tau = a/debye_length from ``params`` (True) — the
            paper's rounded 47.656 is used only through :func:`paper_values`.

    Returns:
        dict with tau, phi_a, gdot_star_per_gdot [s], critical_gdot_star,
        critical_shear_rate [1/s], status.
    """
    layer = SlidingLayer(tau=params.tau, phi_a=params.phi_a, lubrication=lubrication,
                         rotation=rotation)
    gc, status = critical_gdot_star(layer.jacobian(), return_status=True)
    ratio = params.gdot_star_per_gdot
    return {"tau": params.tau, "phi_a": params.phi_a, "gdot_star_per_gdot": ratio,
            "critical_gdot_star": gc, "critical_shear_rate": gc / ratio, "status": status}


# --------------------------------------------------------------------------
# Summaries (used by the CLI and reproductions/stability.py)
# --------------------------------------------------------------------------
#: The paper's critical shear rate, section 3.3 ("gdot ~ 40 s^-1 (gdot* ~ 26.3)").
PAPER_CRITICAL_SHEAR_RATE = 40.0

#: Shear rates of the paper's sweep, 1 <= gdot <= 100 s^-1 (section 3.3, fig. 12).
PAPER_SHEAR_RATES = np.arange(1.0, 101.0)

#: Shear rate of figure 13 [1/s].
FIGURE13_SHEAR_RATE = 100.0


def pair_block(jac: LayerJacobian) -> dict:
    """The (pair-x, pair-y) block of the coefficient matrix and the closed-form gdot_c*.

    Returns ``c1`` (hydrodynamic ∂u_x/∂y), ``c2`` (∂u_y/∂x), ``f`` and ``k``
    (force parts, multiplied by gdot*), the entries that should vanish by the
    mirror symmetry (``symmetry_residual``), and
    ``critical_gdot_star_closed_form = (f k/(c1 c2))^½`` (NaN if the product
    is not positive). See the module docstring.
    """
    T = SYMMETRY_BASIS.T
    H = (T @ jac.hydro @ T.T)[2:4, 2:4]
    F = (T @ jac.force @ T.T)[2:4, 2:4]
    product = F[0, 0] * F[1, 1] / (H[0, 1] * H[1, 0]) if H[0, 1] * H[1, 0] != 0 else float("nan")
    return {
        "c1_dux_dy": float(H[0, 1]), "c2_duy_dx": float(H[1, 0]),
        "f_x_force": float(F[0, 0]), "k_y_force": float(F[1, 1]),
        "symmetry_residual": float(max(abs(H[0, 0]), abs(H[1, 1]), abs(F[0, 1]), abs(F[1, 0]))),
        "critical_gdot_star_closed_form": math.sqrt(product) if product > 0 else float("nan"),
    }


def sensitivity_table(models=None, tau: float | None = None, phi_a: float | None = None,
                      gdot_star_per_gdot: float | None = None, rotations=None) -> list[dict]:
    """Critical shear rate for each reading of the lubrication model and of the rotation.

    Returns one row per (rotation reading, lubrication model): ``rotation``,
    ``model``, ``description``, ``status`` (``"ok"`` or why it could not be
    computed), ``critical_gdot_star``, ``critical_shear_rate`` [1/s] and
    ``default`` (bool: both defaults), then the paper's row. A model whose scalar
    functions are not available yet (e.g. the exact two-sphere series) is
    reported with its reason rather than dropped.
    """
    pv = paper_values()
    tau = pv.tau if tau is None else tau
    phi_a = pv.phi_a if phi_a is None else phi_a
    ratio = pv.gdot_star_per_gdot if gdot_star_per_gdot is None else gdot_star_per_gdot
    rows = []
    for rotation in (ROTATION_READINGS if rotations is None else rotations):
        for name in (LUBRICATION_MODELS if models is None else models):
            provider = lubrication_provider(name)
            row = {"rotation": rotation, "model": provider.name, "description": provider.description,
                   "default": provider.name == DEFAULT_LUBRICATION and rotation == DEFAULT_ROTATION,
                   "derivative_method": provider.derivative_method}
            try:
                layer = SlidingLayer(tau=tau, phi_a=phi_a, lubrication=provider, rotation=rotation)
                jac = layer.jacobian()
                gc = critical_gdot_star(jac)
                row.update(status="ok", critical_gdot_star=gc, critical_shear_rate=gc / ratio,
                           pair_block=pair_block(jac))
            except (NotImplementedError, ImportError, OSError) as exc:
                row.update(status=f"unavailable: {type(exc).__name__}: {exc}",
                           critical_gdot_star=float("nan"), critical_shear_rate=float("nan"))
            rows.append(row)
    rows.append({"rotation": "", "model": "paper", "description": "Dratler et al. (1997) section 3.3",
                 "default": False, "derivative_method": "", "status": "paper",
                 "critical_gdot_star": 26.3, "critical_shear_rate": PAPER_CRITICAL_SHEAR_RATE})
    return rows


def _reading_summary(layer: SlidingLayer, rates: np.ndarray, ratio: float) -> dict:
    """Sweep, critical rate and figure-13 modes of one model (rotation + lubrication reading)."""
    jac = layer.jacobian()
    result = sweep(layer, rates, ratio, jac=jac)
    m100 = modes(jac.at(ratio * FIGURE13_SHEAR_RATE))
    return {
        "rotation": layer.rotation,
        "lubrication": layer.provider.name,
        "critical_shear_rate": result.critical_shear_rate,
        "critical_gdot_star": result.critical_gdot_star,
        "eigenvalues": result.eigenvalues.tolist(),
        "max_imag": result.max_imag,
        "min_separation": result.min_separation,
        "neutral_mode_max_abs": result.neutral_max_abs,
        "neutral_mode_vector": m100.eigenvectors[:, 0].tolist(),
        "most_unstable_eigenvector_at_100": m100.eigenvectors[:, 2].tolist(),
        "most_unstable_eigenvalue_at_100": float(m100.eigenvalues[2]),
        "jacobian_method": jac.method,
        "pair_block": pair_block(jac),
        "_jac": jac,
    }


def stability_summary(lubrication: str | ScalarProvider = DEFAULT_LUBRICATION,
                      with_sensitivity: bool = True, rotation: str = DEFAULT_ROTATION) -> dict:
    """Everything the CLI prints and ``make stability`` writes.

    Top-level keys describe the chosen model (``rotation`` and
    ``lubrication``): ``integral_over_R0``, ``integral_over_R0_check``,
    ``critical_shear_rate`` [1/s], ``critical_gdot_star``, ``shear_rates``
    [1/s], ``gdot_star``, ``eigenvalues`` (list of 4 per rate, in
    ``mode_labels`` order) [gdot], ``max_imag``, ``min_separation``,
    ``neutral_mode_max_abs``, ``neutral_mode_vector``,
    ``most_unstable_eigenvector_at_100`` (x1, y1, x2, y2; unit norm),
    ``most_unstable_eigenvalue_at_100``, ``jacobian_check`` (S5),
    ``rotation_reading``, ``lubrication_model``, ``sensitivity``, parameters.
    ``readings`` holds the same sweep keys for every rotation reading (same
    lubrication, same rate grid), so that figure 12 can show both.
    """
    pv = paper_values()
    ratio = pv.gdot_star_per_gdot
    if rotation not in ROTATION_READINGS:
        raise ValueError(f"rotation reading {rotation!r} is not known; use one of "
                         f"{sorted(ROTATION_READINGS)}")
    layers = {rot: SlidingLayer(tau=pv.tau, phi_a=pv.phi_a, lubrication=lubrication, rotation=rot)
              for rot in ROTATION_READINGS}
    layer = layers[rotation]
    rates = PAPER_SHEAR_RATES
    crit = [critical_gdot_star(lay.jacobian()) / ratio for lay in layers.values()]
    top = max([c for c in crit if math.isfinite(c)], default=0.0)
    if top > rates[-1]:
        beyond = np.linspace(rates[-1], 1.25 * top, 41)[1:]
        rates = np.concatenate([rates, beyond])
    readings = {rot: _reading_summary(lay, rates, ratio) for rot, lay in layers.items()}
    chosen = readings[rotation]
    jac = chosen.pop("_jac")
    for r in readings.values():
        r.pop("_jac", None)
    checks = {}
    for rate in (1.0, 40.0, FIGURE13_SHEAR_RATE):
        gs = ratio * rate
        checks[f"{rate:g}"] = compare_jacobians(jac.at(gs), fd_jacobian(layer, gs, 1e-4))
    worst = {k: max(c[k] for c in checks.values()) for k in ("matrix", "eigenvalues", "eigenvectors")}
    out = {
        "parameters": {"tau": pv.tau, "phi_a": pv.phi_a, "R0": layer.R0,
                       "gdot_star_per_gdot": ratio},
        "integral_over_R0": layer.integral / layer.R0,
        "integral_over_R0_check": adjacent_layer_integral_check(pv.tau, layer.R0) / layer.R0,
        "mode_labels": list(MODE_LABELS),
        "shear_rates": rates.tolist(),
        "gdot_star": (ratio * rates).tolist(),
        **{k: v for k, v in chosen.items() if k not in ("rotation", "lubrication")},
        "jacobian_check": {"step": 1e-4, "per_rate": checks, "max": worst},
        "rotation_reading": {"name": rotation, "description": ROTATION_READINGS[rotation],
                             "default": DEFAULT_ROTATION},
        "lubrication_model": {"name": layer.provider.name, "description": layer.provider.description},
        "readings": readings,
    }
    if with_sensitivity:
        out["sensitivity"] = sensitivity_table(tau=pv.tau, phi_a=pv.phi_a, gdot_star_per_gdot=ratio)
    return out


def paper_summary(lubrication: str | ScalarProvider = DEFAULT_LUBRICATION,
                  rotation: str = DEFAULT_ROTATION) -> dict:
    """What ``make stability`` writes to ``summary.json``: :func:`stability_summary`
    (with the sensitivity table) and the paper's parameters (``paper_parameters``,
    :func:`sdrepro.parameters.paper_values`) it was computed with."""
    summary = stability_summary(lubrication, rotation=rotation)
    summary["paper_parameters"] = vars(paper_values())
    return summary


def sign_pattern_ok(vector: np.ndarray, tol: float = 1e-12) -> bool:
    """Claim S4: upstream particle +x, +y; downstream −x, −y, by equal amounts.

    ``vector = (x1, y1, x2, y2)`` with particle 1 upstream (x = 0) and 2
    downstream (x = R0); the eigenvector's overall sign is arbitrary, so the
    pattern is: ``x1, y1`` of one sign, ``x2 = −x1``, ``y2 = −y1`` (to ``tol``),
    with both components non-negligible.
    """
    v = np.asarray(vector, dtype=float)
    v = v if v[0] >= 0 else -v
    return bool(v[0] > 1e-3 and v[1] > 1e-3 and abs(v[2] + v[0]) <= tol and abs(v[3] + v[1]) <= tol)
