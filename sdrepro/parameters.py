"""Physical parameters of the paper (Table 1) and the dimensionless groups.

Everything in SI units unless stated. The paper (section 2) non-dimensionalises
lengths by the sphere radius ``a`` and time by ``1/gdot``; the three groups that
control the problem are ``tau = a*kappa``, ``phi_a`` and ``gdot_star``.

Where the paper's rounding differs from Table 1:

* ``tau``: Table 1 gives ``a = 0.805 um`` and ``1/kappa = 16.9 nm``, hence
  ``a*kappa = 47.633``; the paper (section 2) uses ``tau = 47.656`` throughout.
  :func:`paper_values` returns the paper's 47.656, :meth:`SuspensionParameters.tau`
  the Table-1 value 47.633.
* ``phi_a``: ``3*sqrt(3)/4 * 0.57 = 0.7405``; the paper rounds to 0.74 and
  uses 0.74 (e.g. ``R0 = (pi/0.74)**0.5`` in section 3.3).
* ``gdot_star / gdot = 6 pi eta_s a^2 / (2 pi eps eps0 psi0^2) = 0.65752 s``;
  the paper states 0.6575.

The temperature is not given in Table 1; the Peclet number uses an assumed
``T = 298.15 K`` (stated wherever it is used).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, asdict

#: Vacuum permittivity [F/m] (CODATA 2018).
EPSILON_0 = 8.8541878128e-12
#: Boltzmann constant [J/K] (exact, SI 2019).
K_BOLTZMANN = 1.380649e-23
#: Assumed temperature [K] for the Peclet number (not in Table 1).
T_ASSUMED = 298.15

#: Ratio of areal to volume fraction at maximum packing (paper section 2,
#: Brady & Bossis 1985): square lattice in 2D vs hexagonal close packing in 3D.
AREAL_PER_VOLUME_FRACTION = 3.0 * math.sqrt(3.0) / 4.0

#: Maximum areal fraction of a monolayer (hexagonal packing), pi/(2 sqrt 3).
PHI_A_MAX = math.pi / (2.0 * math.sqrt(3.0))


@dataclass(frozen=True)
class SuspensionParameters:
    """A charge-stabilized suspension in SI units (Table 1 of the paper by default).

    Attributes:
        phi_v: volume fraction [-].
        radius: particle radius a [m].
        eta_s: solvent viscosity [Pa s].
        debye_length: Debye decay length 1/kappa [m].
        psi0: surface potential [V].
        dielectric: relative dielectric constant of the solvent [-].
        temperature: temperature [K] (only for the Peclet number; assumed).
    """

    phi_v: float = 0.57
    radius: float = 0.805e-6
    eta_s: float = 0.140
    debye_length: float = 16.9e-9
    psi0: float = 31e-3
    dielectric: float = 48.65
    temperature: float = T_ASSUMED

    def __post_init__(self):
        for name in ("radius", "eta_s", "debye_length", "psi0", "dielectric", "temperature"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(
                    f"SuspensionParameters.{name} must be a positive finite number, got {value!r}"
                )
        if not 0.0 < self.phi_v <= PHI_A_MAX / AREAL_PER_VOLUME_FRACTION:
            raise ValueError(
                f"SuspensionParameters.phi_v must be in (0, {PHI_A_MAX / AREAL_PER_VOLUME_FRACTION:.4f}]"
                f" (the monolayer's hexagonal packing), got {self.phi_v!r}"
            )

    @property
    def tau(self) -> float:
        """Dimensionless inverse double-layer thickness tau = a*kappa [-]."""
        return self.radius / self.debye_length

    @property
    def gdot_star_per_gdot(self) -> float:
        """gdot*/gdot = 6 pi eta_s a^2 / (2 pi eps eps0 psi0^2) [s] (paper section 2)."""
        return (6.0 * math.pi * self.eta_s * self.radius**2) / (
            2.0 * math.pi * self.dielectric * EPSILON_0 * self.psi0**2
        )

    @property
    def phi_a(self) -> float:
        """Equivalent monolayer areal fraction (3 sqrt 3 / 4) phi_v [-]."""
        return AREAL_PER_VOLUME_FRACTION * self.phi_v

    def gdot_star(self, gdot: float) -> float:
        """Dimensionless shear rate gdot* for a shear rate gdot [1/s]."""
        return self.gdot_star_per_gdot * gdot

    def gdot_from_star(self, gdot_star: float) -> float:
        """Shear rate [1/s] for a dimensionless shear rate gdot*."""
        return gdot_star / self.gdot_star_per_gdot

    def peclet(self, gdot: float) -> float:
        """Peclet number 6 pi eta_s a^3 gdot / (k T) at shear rate gdot [1/s]."""
        return 6.0 * math.pi * self.eta_s * self.radius**3 * gdot / (K_BOLTZMANN * self.temperature)

    def as_dict(self) -> dict:
        return asdict(self)


#: Table 1 of the paper (Boersma et al. 1990 experiments).
TABLE1 = SuspensionParameters()

#: The paper's rounded values, section 2 ("tau = 47.656 and gdot* = 0.6575 gdot")
#: and section 2 ("this expression gives phi_a = 0.74").
PAPER_TAU = 47.656
PAPER_GDOT_STAR_PER_GDOT = 0.6575
PAPER_PHI_A = 0.74
#: Overlap repulsion of eq. (6), second term (section 2): tau1 = 1e6, gdot1* = 1.
PAPER_TAU1 = 1.0e6
PAPER_GDOT1_STAR = 1.0


def lattice_spacing(phi_a: float) -> float:
    """R0 = (pi/phi_a)^(1/2) [a]: spacing of a square lattice of areal fraction phi_a.

    Paper section 3.3; the particle spacing within a sliding layer.
    """
    _check_phi_a(phi_a)
    return math.sqrt(math.pi / phi_a)


def cell_size(n_particles: int, phi_a: float) -> float:
    """h_cell = (N pi / phi_a)^(1/2) [a]: side of the square cell holding N spheres."""
    if not (isinstance(n_particles, int) and n_particles > 0):
        raise ValueError(f"n_particles must be a positive integer, got {n_particles!r}")
    _check_phi_a(phi_a)
    return math.sqrt(n_particles * math.pi / phi_a)


def _check_phi_a(phi_a: float) -> None:
    if not (isinstance(phi_a, (int, float)) and 0.0 < phi_a <= PHI_A_MAX):
        raise ValueError(
            f"phi_a must be in (0, {PHI_A_MAX:.4f}] (hexagonal packing of a monolayer), got {phi_a!r}"
        )


@dataclass(frozen=True)
class PaperValues:
    """The dimensionless values the paper uses (section 2, 3.3)."""

    tau: float
    gdot_star_per_gdot: float
    phi_a: float
    R0: float
    tau1: float
    gdot1_star: float


def paper_values() -> PaperValues:
    """The paper's rounded dimensionless parameters (tau 47.656, 0.6575, 0.74)."""
    return PaperValues(
        tau=PAPER_TAU,
        gdot_star_per_gdot=PAPER_GDOT_STAR_PER_GDOT,
        phi_a=PAPER_PHI_A,
        R0=lattice_spacing(PAPER_PHI_A),
        tau1=PAPER_TAU1,
        gdot1_star=PAPER_GDOT1_STAR,
    )
