"""sdrepro: a validated Stokesian Dynamics reproduction suite.

Reproduces Dratler, Schowalter & Hoffman (1997), "Dynamic simulation of shear
thickening in concentrated colloidal suspensions", J. Fluid Mech. 353, 1-30:
a sheared monolayer of charge-stabilized spheres simulated with Stokesian
Dynamics, and the paper's linear stability analysis of a string of particles.

Units (paper section 2, used everywhere unless a docstring says otherwise):
lengths by the sphere radius a, time by 1/gdot (so time = strain), velocities
by gdot*a, forces by 6 pi eta_s a^2 gdot, torques and stresslets by
6 pi eta_s a^3 gdot, viscosity by the solvent viscosity eta_s.
"""

__version__ = "0.1.0"
