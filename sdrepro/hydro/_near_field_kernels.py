"""Jitted SD near-field correction kernel ``R2B − R2B∞`` (private).

Kept apart from :mod:`sdrepro.hydro.two_body_far` because it needs the
two-sphere kernel ``sdrepro.hydro.two_sphere.scalars_into`` at import time.
Scalars: the 22 names of ``two_sphere.SCALAR_NAMES``, K&K normalisation;
``r`` in sphere radii.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from sdrepro.hydro.two_body_far import CHEB_COEFFS, CHEB_EDGES, r2b_inf_cheb_into
from sdrepro.hydro.two_sphere import MIN_GAP, scalars_into

__all__ = ["d_scalars_into_nb"]


# cache=False on purpose: numba's on-disk cache is not invalidated when a jitted
# callee in ANOTHER module changes (here two_sphere.scalars_into and its frozen
# constant tables), so a cached copy could silently keep stale coefficients.
@njit(cache=False)
def d_scalars_into_nb(r, form_code, out):
    """``out[:] = R2B(r) − R2B∞(r)`` (22,), form_code 0 exact / 1 lubrication.

    R2B∞ (Chebyshev interpolant, ``two_body_far.r2b_inf_cheb_into``) is evaluated
    at the same (floored) distance as R2B. Returns 1 if the
    gap was floored at ``two_sphere.MIN_GAP``, else 0.
    """
    inf = np.empty(22)
    floored = scalars_into(r, form_code, out)
    r_eff = r if floored == 0 else 2.0 + MIN_GAP
    r2b_inf_cheb_into(r_eff, CHEB_EDGES, CHEB_COEFFS, inf)
    for k in range(22):
        out[k] -= inf[k]
    return floored
