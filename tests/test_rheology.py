"""Tests of sdrepro.rheology: eq. (7) of Dratler, Schowalter & Hoffman (1997)."""
import math

import numpy as np
import pytest

from sdrepro.rheology import dilute_viscosity, stresslet_xy, viscosity


def test_isolated_sphere_gives_einstein_slab_value():
    # docs/theory.md section 5: S_xy = 5/9 (S2 = (10/9)/sqrt2) gives eta = 1 + (5/3) phi_a
    n, phi = 7, 0.1
    s = np.tile([0.0, 10.0 / 9.0 / math.sqrt(2.0), 0.0], (n, 1))
    v = viscosity(s, 0.0, phi, n)
    assert v.eta == pytest.approx(1 + 5 / 3 * phi, rel=1e-15)
    assert v.eta == pytest.approx(dilute_viscosity(phi), rel=1e-15)
    assert v.eta_interparticle == 0.0


def test_parts_add_up_and_virial_normalisation():
    rng = np.random.default_rng(0)
    s = rng.normal(size=(5, 3))
    v = viscosity(s, 2.5, 0.74, 5)
    assert v.eta_hydro == pytest.approx(3 * 0.74 * np.mean(s[:, 1]) / math.sqrt(2))
    assert v.eta_interparticle == pytest.approx(3 * 0.74 * 2.5 / 5)
    assert v.eta == pytest.approx(1 + v.eta_hydro + v.eta_interparticle)
    # S1 and S3 (normal-stress combinations) do not enter the shear viscosity
    s2 = s.copy()
    s2[:, [0, 2]] = 99.0
    assert viscosity(s2, 2.5, 0.74, 5).eta == pytest.approx(v.eta)


def test_no_stresslets_gives_nan_hydro_part():
    v = viscosity(None, 1.0, 0.5, 2)
    assert math.isnan(v.eta_hydro) and math.isnan(v.eta)
    assert v.eta_interparticle == pytest.approx(0.75)


def test_bad_input():
    with pytest.raises(ValueError, match="stresslets"):
        stresslet_xy(np.zeros((3, 5)))
    with pytest.raises(ValueError, match="phi_a"):
        viscosity(np.zeros((1, 3)), 0.0, 0.0, 1)
    with pytest.raises(ValueError, match="n must"):
        viscosity(np.zeros((1, 3)), 0.0, 0.5, 0)
