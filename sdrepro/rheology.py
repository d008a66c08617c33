"""Instantaneous relative viscosity of the sheared monolayer, the paper's eq. (7).

Dratler, Schowalter & Hoffman (1997), eq. (7) (after Bonnecaze & Brady 1992):

    eta = 1 + 3 phi_a (1/N) sum_alpha S^alpha_{h,xy}
            + 3 phi_a (1/N) sum_alpha sum_{beta<alpha} F^{alpha beta}_{p,x} (y_beta - y_alpha),

relative to the solvent viscosity; S_h in 6 pi eta_s a^3 gdot (eq. 8), F_p in
6 pi eta_s a^2 gdot, y in radii. The factor 3 phi_a is the monolayer treated as a
slab one diameter thick (docs/theory.md section 5). Each pair is counted once;
y_beta - y_alpha is the Lees–Edwards minimum-image separation.

Stresslets are stored in the orthonormal basis of docs/theory.md section 1.6,
(S1, S2, S3) with S_xy = S2/sqrt(2). Dilute limit: an isolated sphere has
S2 = (10/9)(1/sqrt 2), S_xy = 5/9 and eta = 1 + (5/3) phi_a.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class ViscosityParts:
    """Eq. (7) split into its parts (all relative to the solvent viscosity).

    Attributes:
        eta: total relative viscosity, 1 + eta_hydro + eta_interparticle.
        eta_hydro: 3 phi_a <S_h,xy> (stresslet part).
        eta_interparticle: 3 phi_a (1/N) sum_{pairs} F_x (y_beta - y_alpha).
    """

    eta: float
    eta_hydro: float
    eta_interparticle: float


def stresslet_xy(stresslets: np.ndarray) -> np.ndarray:
    """S_xy = S2/sqrt(2) of (N, 3) stresslets in the (e1, e2, e3) basis."""
    s = np.asarray(stresslets, dtype=float)
    if s.ndim != 2 or s.shape[1] != 3:
        raise ValueError(f"stresslets must have shape (N, 3) (S1, S2, S3 of docs/theory.md 1.6), got {s.shape}")
    return s[:, 1] / SQRT2


def viscosity(stresslets: np.ndarray | None, virial: float, phi_a: float, n: int) -> ViscosityParts:
    """Eq. (7) from hydrodynamic stresslets and the interparticle virial.

    Args:
        stresslets: (N, 3) hydrodynamic stresslets S_h (eq. 8), orthonormal basis
            [6 pi eta a^3 gdot]; None gives eta_hydro = nan (not computed).
        virial: sum over pairs (each once) of F^{ab}_x (y_b - y_a)
            (``sdrepro.forces.ForceResult.virial``) [6 pi eta a^3 gdot].
        phi_a: areal fraction N pi / (h_x h_y) [-].
        n: number of particles N.
    """
    if not (0 < phi_a <= 1):
        raise ValueError(f"phi_a must be in (0, 1], got {phi_a!r}")
    if not (isinstance(n, (int, np.integer)) and n > 0):
        raise ValueError(f"n must be a positive integer, got {n!r}")
    hydro = math.nan if stresslets is None else 3.0 * phi_a * float(np.mean(stresslet_xy(stresslets)))
    inter = 3.0 * phi_a * float(virial) / n
    return ViscosityParts(1.0 + hydro + inter, hydro, inter)


def dilute_viscosity(phi_a: float) -> float:
    """1 + (5/3) phi_a: eq. (7) for non-interacting spheres (docs/theory.md section 5 dilute check)."""
    return 1.0 + 5.0 / 3.0 * phi_a
