"""The Stokesian Dynamics step: forces, resistance solve, stresslets, time integration.

Dratler, Schowalter & Hoffman (1997), section 2. N spheres in the z = 0 plane of
a sheared periodic cell (Lees–Edwards), force- and torque-free, moved by the
velocities solving eq. (5), R_FU (U - U_inf) = F_p + R_FE : E_inf.

Conventions (SD units: lengths a, time 1/gdot = strain, velocities gdot a,
forces 6 pi eta a^2 gdot, torques/stresslets 6 pi eta a^3 gdot). Per particle
the resistance matrix R (6N x 6N, ``sdrepro.hydro.resistance.assemble_resistance``)
is ordered (U_x, U_y, Omega_z, E1, E2, E3) <-> (F_x, F_y, T_z, S1, S2, S3), with
loads exerted *on the fluid* (docs/theory.md section 1.2). The solve (docs/theory.md
section 5, "Solve, per time step"):

* unknowns V_a = (U_x - y_a, U_y, Omega_z + 1/2) (velocities relative to
  u_inf = (y, 0, 0), Omega_inf_z = -1/2), strain vector E_a = (0, 1/sqrt 2, 0);
* R_VV V = R_VE E + F_p, by Cholesky (SPD checked; a failure raises
  :class:`ResistanceError` with a diagnosis); the system is built by
  :mod:`sdrepro.hydro.system` from the pair corrections of
  :mod:`sdrepro.hydro.pair_correction`;
* stresslets (eq. 8) S = -R_SV V + R_SE E, only when sampled;
* eq. (7) viscosity (:mod:`sdrepro.rheology`), hydrodynamic and interparticle
  parts apart.

U_inf is evaluated at the particle's own y: positions are continuous during a
step; after each step they are wrapped into the primary cell (Lees–Edwards,
docs/theory.md section 6) and every stored velocity of the integrator history is
re-imaged with them (U_x <- U_x + (y_new - y_old), exact because U - U_inf is
image invariant), so multistep histories survive boundary crossings.

The far-field part (M_inf)^-1 is rebuilt every ``T_inv`` strain units (paper
section 2) at an *anchor* configuration stored in :class:`SDState`; between
rebuilds the same matrix is reused and only the pair terms follow the
particles. Because the anchor is part of the state, a resumed run rebuilds the
identical matrix and continues bitwise.

Nothing a scene does not declare is computed: no M_inf without
``scene.far_field``, no pair search for forces without an active force term,
no stresslets between samples (:class:`EngineCache` counts each).

Between the stops of a run (samples, checkpoints, the end, far-field refreshes) the
AB4 steps of a far field + exact lubrication scene are taken by one compiled loop
(:func:`_ab4_loop_nb`, LAPACK through :mod:`sdrepro.hydro.lapack_nb`), bitwise the
steps one at a time; so are the adaptive (Bogacki–Shampine) steps, gap controls included
(:func:`_bs_loop_nb`).

The engine never prints or writes files: :class:`Simulation` reports through
callbacks.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable, Iterable

import numpy as np
from numba import njit
from scipy.linalg.blas import dsymv as _dsymv
from scipy.linalg.lapack import dpotrs as _dpotrs

from sdrepro import integrate
from sdrepro import rheology
from sdrepro.box import offset_nb, wrap_nb
from sdrepro.forces import ForceResult, PairForceParams, interparticle_forces, pair_forces, pair_forces_kernel
from sdrepro.hydro.pair_blocks import KK_TO_SD
from sdrepro.hydro.lapack_nb import dpotrf_lower, dpotrs_lower
from sdrepro.hydro.pair_correction import far_field_correction_table, kinematic_tables, pair_correction_table
from sdrepro.hydro.system import (
    ResistanceError,
    add_pairs_dense_nb,
    add_pairs_kinematic_exact_nb,
    cholesky,
    diagnose,
    kinematic_system_nb,
    pair_triplets_nb,
    solve_cholesky,
    sparse_stresslets_nb,
    stresslets_nb,
)
from sdrepro.hydro.two_sphere import MIN_GAP
from sdrepro.integrate import History, get_integrator
from sdrepro.neighbors import CELL_MIN_N, all_pairs_nb, pairs_within, pairs_within_unchecked

SQRT2 = math.sqrt(2.0)

#: gap [a] below which the adaptive gap control uses this floor instead of the gap itself
GAP_FLOOR = 1.0e-6
#: pairs closer than this centre distance [a] are watched by the adaptive gap control
GAP_WATCH = 3.0
#: the a-priori gap step (from the current approach rates) is this fraction of the allowance
GAP_SAFETY = 0.7


# ResistanceError (imported above) is the one error type of a non-SPD resistance,
# sdrepro.hydro.system.ResistanceError; ``sdrepro.engine.ResistanceError`` stays importable.


# ---------------------------------------------------------------------------
# state
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SDState:
    """Everything needed to continue a run bitwise (engine-io checkpoints it).

    Attributes:
        positions: (N, 2) centres [a], wrapped into the primary cell.
        strain: accumulated strain gamma [-] (= time in SD units).
        step: accepted integrator steps so far.
        history: integrator memory (multistep derivatives / FSAL), velocities [gdot a].
        dt: size of the last step [strain] (nan before the first).
        dt_next: step to try next [strain] (the scene's dt at the start).
        far_positions: (N, 2) anchor configuration of the cached (M_inf)^-1, or None.
        far_strain: strain of that anchor, or None.
        next_sample: index k of the next sampling strain k * sample_every.
        next_checkpoint: index k of the next checkpoint strain k * checkpoint_every.
        n_evals: right-hand-side evaluations (resistance solves) so far.
        n_rejected: rejected adaptive tries so far.
        n_forced: adaptive steps accepted at dt_min despite a failed control.
        seed: the seed of the random initial configuration, if any.
    """

    positions: np.ndarray
    strain: float = 0.0
    step: int = 0
    history: History = field(default_factory=History)
    dt: float = math.nan
    dt_next: float = math.nan
    far_positions: np.ndarray | None = None
    far_strain: float | None = None
    next_sample: int = 0
    next_checkpoint: int = 1
    n_evals: int = 0
    n_rejected: int = 0
    n_forced: int = 0
    seed: int | None = None

    def to_arrays(self) -> dict[str, np.ndarray]:
        """Flat dict of numpy arrays (for ``np.savez``); :meth:`from_arrays` inverts it bitwise."""
        out = {
            "positions": np.array(self.positions, dtype=np.float64),
            "strain": np.float64(self.strain),
            "step": np.int64(self.step),
            "history_dt": np.float64(self.history.dt),
            "history": (np.stack(self.history.derivs) if self.history.derivs
                        else np.zeros((0,) + np.shape(self.positions))),
            "dt": np.float64(self.dt),
            "dt_next": np.float64(self.dt_next),
            "has_far": np.bool_(self.far_positions is not None),
            "far_positions": (np.array(self.far_positions, dtype=np.float64) if self.far_positions is not None
                              else np.zeros((0, 2))),
            "far_strain": np.float64(self.far_strain if self.far_strain is not None else math.nan),
            "next_sample": np.int64(self.next_sample),
            "next_checkpoint": np.int64(self.next_checkpoint),
            "n_evals": np.int64(self.n_evals),
            "n_rejected": np.int64(self.n_rejected),
            "n_forced": np.int64(self.n_forced),
            "seed": np.int64(-1 if self.seed is None else self.seed),
        }
        return out

    @classmethod
    def from_arrays(cls, d) -> "SDState":
        """Inverse of :meth:`to_arrays`."""
        has_far = bool(d["has_far"])
        seed = int(d["seed"])
        hist = np.asarray(d["history"], dtype=np.float64)
        return cls(
            positions=np.array(d["positions"], dtype=np.float64),
            strain=float(d["strain"]),
            step=int(d["step"]),
            history=History(float(d["history_dt"]), tuple(np.array(h) for h in hist)),
            dt=float(d["dt"]),
            dt_next=float(d["dt_next"]),
            far_positions=np.array(d["far_positions"], dtype=np.float64) if has_far else None,
            far_strain=float(d["far_strain"]) if has_far else None,
            next_sample=int(d["next_sample"]),
            next_checkpoint=int(d["next_checkpoint"]),
            n_evals=int(d["n_evals"]),
            n_rejected=int(d["n_rejected"]),
            n_forced=int(d["n_forced"]),
            seed=None if seed < 0 else seed,
        )


@dataclass(frozen=True)
class Kinematics:
    """Velocities (and, when sampled, stresslets and viscosity) of one configuration.

    Attributes:
        U: (N, 2) translational velocities [gdot a], absolute: U = V + (y, 0)
            with y the particle's own coordinate.
        omega: (N,) angular velocities about z [gdot] (-1/2 for a free sphere).
        V: (N, 3) velocities relative to the imposed flow (U_x - y, U_y, Omega_z + 1/2).
        forces: (N, 2) interparticle forces F_p [6 pi eta a^2 gdot].
        virial: pair sum of eq. (7), sum_{a<b} F^{ab}_x (y_b - y_a).
        stresslets: (N, 3) hydrodynamic stresslets S_h (S1, S2, S3) [6 pi eta a^3 gdot], or None.
        eta, eta_hydro, eta_interparticle: eq. (7) (nan when stresslets were not computed).
    """

    U: np.ndarray
    omega: np.ndarray
    V: np.ndarray
    forces: np.ndarray
    virial: float
    stresslets: np.ndarray | None = None
    eta: float = math.nan
    eta_hydro: float = math.nan
    eta_interparticle: float = math.nan


@dataclass
class EngineCache:
    """Reusable work between evaluations, with counters of what was computed.

    Attributes:
        r_inf: cached (M_inf)^-1 for the anchor (far_strain, far_key): the 6N x 6N matrix,
            or from FACTORED_FAR_MIN_N particles on its factored form
            (``far_field.KinematicFarField``, :func:`far_field_anchor`).
        n_far_builds: (M_inf)^-1 builds.
        n_assemblies: resistance assemblies.
        n_force_evals: interparticle-force evaluations (pair searches).
        n_stresslets: stresslet evaluations.
        n_floored: pair evaluations at the gap floor (``scene.lubrication.gap_floor``:
            touching or overlapping pairs), summed over the resistance assemblies.
        kin_inf: ``(r_inf, R_VV_inf, (R_VE.E)_inf)``: the kinematic part of the cached
            far field (3N x 3N and 3N), taken out of ``r_inf`` once per anchor.
    """

    r_inf: object = field(default=None, repr=False)
    far_strain: float | None = None
    far_key: bytes | None = field(default=None, repr=False)
    far_obj: object = field(default=None, repr=False)
    n_far_builds: int = 0
    n_assemblies: int = 0
    n_force_evals: int = 0
    n_stresslets: int = 0
    n_floored: int = 0
    force_params: PairForceParams | None = None
    box: object = field(default=None, repr=False)
    kin_inf: tuple | None = field(default=None, repr=False)
    pcg: object = field(default=None, repr=False)


# ---------------------------------------------------------------------------
# scene -> physics
# ---------------------------------------------------------------------------


def force_params(scene) -> PairForceParams:
    """The eq. (6) terms the scene declares (a term left out is off)."""
    tau = gs = 0.0
    gs = math.inf
    if scene.electrostatic is not None and not math.isinf(scene.flow.gdot_star):
        tau, gs = scene.electrostatic.tau, scene.flow.gdot_star
    tau1, g1 = 0.0, 1.0
    if scene.overlap_repulsion is not None:
        tau1, g1 = scene.overlap_repulsion.tau1, scene.overlap_repulsion.gdot1_star
    return PairForceParams(tau=float(tau), gdot_star=float(gs), tau1=float(tau1), gdot1_star=float(g1))


def far_field_resistance(scene, positions, strain):
    """(M_inf)^-1 at the given configuration (``sdrepro.hydro.far_field.resistance``)."""
    from sdrepro.hydro import far_field

    box = scene.box
    ff = scene.far_field
    return far_field.resistance(np.asarray(positions, dtype=float), (box.hx, box.hy), strain=float(strain),
                                z_cell=ff.z_cell_factor * box.hy, tol=ff.tol, xi=ff.splitting(box.hx, box.hy))


#: From this N on the engine keeps the far field factored (``far_field.kinematic_resistance``):
#: a rebuild forms only R_VV_inf and (R_VE.E)_inf; a stresslet sample takes one solve with the
#: factor; the 6N x 6N inverse is formed only when an assembly asks for it (the Rosenbrock
#: solver, a non-exact lubrication form, a diagnosis). One rebuild, tol 1e-10, one BLAS thread (the benchmark baseline,
#: ``test_bench_kinematic_resistance`` against ``test_bench_resistance``): N = 100 21.6 ->
#: 16.2 ms, N = 400 0.53 -> 0.30 s. Below it the full inverse is kept, so runs at N <= 100 stay
#: bitwise those of earlier releases (the factored form agrees to ~1e-13, not bitwise).
FACTORED_FAR_MIN_N = 200


def far_field_anchor(scene, positions, strain):
    """The far field as the engine caches it: :func:`far_field_resistance` below
    FACTORED_FAR_MIN_N particles, its factored form (``far_field.KinematicFarField``) from it."""
    if len(positions) < FACTORED_FAR_MIN_N:
        return far_field_resistance(scene, positions, strain)
    from sdrepro.hydro import far_field

    box = scene.box
    ff = scene.far_field
    return far_field.kinematic_resistance(np.asarray(positions, dtype=float), (box.hx, box.hy),
                                          strain=float(strain), z_cell=ff.z_cell_factor * box.hy, tol=ff.tol,
                                          xi=ff.splitting(box.hx, box.hy))


def dense_far_field(r_inf):
    """The 6N x 6N (M_inf)^-1 of a cached far field (formed from the factor if it is factored)."""
    return r_inf if r_inf is None or isinstance(r_inf, np.ndarray) else r_inf.matrix()


def assemble(scene, positions, strain, r_inf, box=None, cache: EngineCache | None = None):
    """Full 6N x 6N resistance and its pair list (``sdrepro.hydro.resistance.build_resistance``).

    Pairs are floored at ``scene.lubrication.gap_floor``; their number is added to
    ``cache.n_floored`` when a cache is given.

    Returns:
        (R, (i, j, dr)): the matrix and the minimum-image pairs within the lubrication
        cutoff (None without lubrication), reused for the interparticle forces.
    """
    from sdrepro.hydro.resistance import build_resistance

    r_inf = dense_far_field(r_inf)
    lub = scene.lubrication
    if (r_inf is not None and scene.far_field is not None and lub is not None and lub.form == "exact"
            and len(positions) > 1):
        return assemble_ewald_exact(positions, scene.box if box is None else box, strain, r_inf, lub.cutoff,
                                    lub.gap_floor, cache)
    kw = {} if lub is None else {"min_gap": lub.gap_floor}
    res = build_resistance(
        positions, scene.box if box is None else box, strain,
        far_field="ewald" if scene.far_field is not None else "none",
        lubrication=lub.form if lub is not None else "none",
        cutoff=lub.cutoff if lub is not None else 4.0,
        r_inf=r_inf, **kw,
    )
    if cache is not None:
        cache.n_floored += res.n_floored
    pairs = (res.i, res.j, res.dr) if lub is not None and len(positions) > 1 else None
    return res.matrix, pairs


def assemble_ewald_exact(positions, box, strain, r_inf, cutoff, min_gap=None, cache=None):
    """The hot path of :func:`assemble`: (M_inf)^-1 + sum over pairs of (R2B_exact - R2B_inf).

    The same matrix as ``build_resistance(far_field="ewald", lubrication="exact")``
    (tested equal), without its argument checks (the engine's r_inf is the checked
    cached far field): ``pair_correction.far_field_correction_table`` lifted by
    ``system.add_pairs_dense_nb``. Gap floor ``min_gap`` [a] (None: ``two_sphere.MIN_GAP``);
    the floored pairs are added to ``cache.n_floored`` when a cache is given.
    """
    i, j, dr = pairs_within(positions, box, strain, cutoff)
    R = r_inf.copy()
    if len(i):
        r = np.sqrt(dr[:, 0] * dr[:, 0] + dr[:, 1] * dr[:, 1])
        kw = {} if min_gap is None else {"min_gap": min_gap}
        table, n_floored = far_field_correction_table(r, "exact", return_floored=True, **kw)
        if cache is not None:
            cache.n_floored += n_floored
        add_pairs_dense_nb(R, i, j, dr, np.ascontiguousarray(table[:, 0::2]),
                           np.ascontiguousarray(table[:, 1::2]), KK_TO_SD)
    return R, (i, j, dr)


def _spd_diagnosis(positions, box, strain, rebuild):
    """``(reason, pivot) -> message`` for ``system.cholesky``: the matrix from ``rebuild()``."""
    def diagnosis(reason, pivot):
        if positions is None:
            return f"the kinematic resistance block R_VV is not SPD ({reason})"
        return diagnose(rebuild(), reason, positions=positions, box=box, strain=strain, pivot=pivot)

    return diagnosis


def solve_kinematics(R: np.ndarray, forces: np.ndarray, want_stresslets: bool = False,
                     positions=None, box=None, strain=0.0):
    """Solve R_VV V = R_VE E + F_p by Cholesky; optionally S = -R_SV V + R_SE E.

    Args:
        R: (6N, 6N) resistance, per particle (U_x, U_y, Omega_z, E1, E2, E3), SD units.
        forces: (N, 2) interparticle forces F_p [6 pi eta a^2 gdot] (torques are zero).
        want_stresslets: also return the (N, 3) stresslets of eq. (8).
        positions, box, strain: only for the diagnosis if R_VV is not SPD.

    Returns:
        (V (N, 3), S (N, 3) or None), V = (U_x - y, U_y, Omega_z + 1/2).

    Raises:
        ResistanceError: R_VV is not symmetric positive definite (with a diagnosis).
    """
    n = forces.shape[0]
    fp = np.zeros((n, 3))
    fp[:, :2] = forces
    rvv = np.empty((3 * n, 3 * n), order="F")
    rhs = np.empty(3 * n)
    kinematic_system_nb(R, fp, rvv, rhs)

    def rebuild():  # the factorisation overwrote rvv
        a = np.empty((3 * n, 3 * n))
        kinematic_system_nb(R, fp, a, np.empty(3 * n))
        return a

    c = cholesky(rvv, overwrite=True, diagnosis=_spd_diagnosis(positions, box, strain, rebuild))
    v = solve_cholesky(c, rhs, strain=strain)
    stress = None
    if want_stresslets:
        stress = np.empty((n, 3))
        stresslets_nb(R, v, stress)
    return v.reshape(n, 3), stress


# ---------------------------------------------------------------------------
# sparse path (no far field): R = R_iso + sum over pairs, as
# sdrepro.hydro.resistance.build_resistance(far_field="none") builds it densely
# ---------------------------------------------------------------------------

#: scenes without a far field use the sparse solve from this many particles on
SPARSE_MIN_N = 64


def sparse_tables(scene, positions, strain, box, cache: EngineCache | None = None):
    """Pairs and their scalar tables over the isolated spheres, ``(i, j, dr, t11, t12)``
    (``pair_correction.pair_correction_table(..., far_field="none", ...)``, (P, 11) each;
    gap floor ``scene.lubrication.gap_floor``, the floored pairs added to ``cache.n_floored``)."""
    lub = scene.lubrication
    i, j, dr = pairs_within(positions, box, strain, lub.cutoff)
    if len(i) == 0:
        z = np.zeros((0, 11))
        return i, j, dr, z, z
    r = np.hypot(dr[:, 0], dr[:, 1])
    table, n_floored = pair_correction_table(r, "none", lub.form, lub.cutoff, lub.gap_floor)
    if cache is not None:
        cache.n_floored += n_floored
    t11 = np.ascontiguousarray(table[:, 0::2])
    t12 = np.ascontiguousarray(table[:, 1::2])
    return i, j, dr, t11, t12


def solve_kinematics_sparse(scene, positions, strain, forces, box, want_stresslets=False, tables=None):
    """The solve of :func:`solve_kinematics` for a scene without far field, in sparse form.

    R = R_iso + sum over pairs within the lubrication cutoff of the two-sphere terms,
    the matrix ``build_resistance(far_field="none")`` builds densely (tested equal),
    as triplets of ``system.pair_triplets_nb``.
    R_VV (3N x 3N, ~9(1 + 2 z) non-zeros a row for z neighbours) is factorised by
    SuperLU in symmetric mode (minimum degree on A^T + A, no pivoting); by
    Sylvester's law of inertia a positive-definite R_VV has all pivots > 0, which is
    the SPD check.

    Returns:
        (V (N, 3), S (N, 3) or None, (i, j, dr) pairs).
    """
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    n = len(positions)
    i, j, dr, t11, t12 = sparse_tables(scene, positions, strain, box) if tables is None else tables
    fp = np.zeros((n, 3))
    fp[:, :2] = forces
    nnz = 3 * n + 36 * len(i)
    rows = np.empty(nnz, np.int64)
    cols = np.empty(nnz, np.int64)
    vals = np.empty(nnz)
    rhs = np.empty(3 * n)
    pair_triplets_nb(n, i, j, dr, t11, t12, KK_TO_SD, fp, rows, cols, vals, rhs)
    A = sp.csc_matrix((vals, (rows, cols)), shape=(3 * n, 3 * n))
    try:
        lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                  options={"SymmetricMode": True})
    except RuntimeError as exc:  # exactly singular
        raise ResistanceError(diagnose(A.toarray(), str(exc), positions=positions, box=box,
                                       strain=strain)) from None
    piv = lu.U.diagonal()
    if not (np.array_equal(lu.perm_r, lu.perm_c) and np.all(piv > 0) and np.all(np.isfinite(piv))):
        raise ResistanceError(diagnose(A.toarray(), f"{int(np.count_nonzero(~(piv > 0)))} non-positive pivots",
                                       positions=positions, box=box, strain=strain))
    v = lu.solve(rhs)
    if not np.all(np.isfinite(v)):
        raise ResistanceError(f"the sparse kinematic solve gave non-finite velocities at strain {strain}")
    stress = None
    if want_stresslets:
        stress = np.empty((n, 3))
        sparse_stresslets_nb(n, i, j, dr, t11, t12, KK_TO_SD, v, stress)
    return v.reshape(n, 3), stress, (i, j, dr)


@njit(cache=True)
def _kinematic_system_nb(pos, hx, hy, strain, cutoff, fc, forces_on, rvv0, rhs0, rvv, rhs, forces,
                         min_gap, g, near, panels, far, edges, coef, fused, factors):
    """The stepping system of :func:`kinematics_ewald_exact` in one call (N < CELL_MIN_N).

    The same operations in the same order as its composed path (``pairs_within_unchecked``'s
    all-pairs search, ``forces.pair_forces_kernel`` on that pair list when ``forces_on``,
    ``rvv = rvv0``, ``rhs = rhs0 + F_p``, ``system.add_pairs_kinematic_exact_nb``), so the
    result is bitwise that of the composed path (tested), without five Python-level calls
    per evaluation. ``fc``: ``PairForceParams.kernel_constants``; ``min_gap``: the gap floor
    [a]. Writes ``rvv`` (3N x 3N, Fortran order), ``rhs`` (3N) and ``forces`` (N, 2); returns
    ``(virial, n_pairs, n_floored)``.
    """
    n = pos.shape[0]
    delta = offset_nb(strain, hx, hy)
    wrapped = np.empty_like(pos)
    wrap_nb(pos, hx, hy, delta, wrapped)
    ii, jj, dr = all_pairs_nb(wrapped, hx, hy, delta, cutoff)
    virial = 0.0
    if forces_on:
        virial = pair_forces_kernel(n, ii, jj, dr, fc[0], fc[1], fc[2], fc[3], fc[4], fc[5], forces)
    else:
        for a in range(n):
            forces[a, 0] = 0.0
            forces[a, 1] = 0.0
    for b in range(3 * n):
        for a in range(3 * n):
            rvv[a, b] = rvv0[a, b]
    for a in range(n):
        rhs[3 * a] = rhs0[3 * a] + forces[a, 0]
        rhs[3 * a + 1] = rhs0[3 * a + 1] + forces[a, 1]
        rhs[3 * a + 2] = rhs0[3 * a + 2]
    n_floored = 0
    if ii.shape[0]:
        n_floored = add_pairs_kinematic_exact_nb(rvv, rhs, ii, jj, dr, min_gap, g, near, panels, far, edges,
                                                 coef, fused, factors)
    return virial, ii.shape[0], n_floored


@njit(cache=True)
def _ab4_finish_nb(pos, v, p0, p1, p2, dt, hx, hy, t_new, U, x_new, wrapped):
    """The rest of an AB4 step after the solve, in one call (:meth:`Simulation.step`'s fast path).

    The same operations in the same order as the composed path (``_evaluate``'s
    ``U = V[:, :2] + (y, 0)``, ``integrate.AdamsBashforth.step``'s
    ``x + dt/24 (55 U - 59 p0 + 37 p1 - 9 p2)``, ``box.wrap_nb`` at ``t_new``), so bitwise equal
    (tested). ``v``: the (3N,) solution (U_x - y, U_y, Omega_z + 1/2); ``p0..p2``: the history,
    newest first. Writes ``U``, ``x_new`` and ``wrapped`` (N, 2); returns -1 if ``x_new`` is not
    finite, -2 (nothing written) if ``v`` is not, else 1 if a particle crossed a y boundary (the
    history must be re-imaged), else 0.
    """
    n = pos.shape[0]
    for m in range(v.shape[0]):
        if not math.isfinite(v[m]):
            return -2
    c0, c1, c2, c3 = _AB4_C
    h = dt / 24.0
    finite = True
    for a in range(n):
        U[a, 0] = v[3 * a] + pos[a, 1]
        U[a, 1] = v[3 * a + 1]
        for k in range(2):
            x = pos[a, k] + h * (((c0 * U[a, k] + c1 * p0[a, k]) + c2 * p1[a, k]) + c3 * p2[a, k])
            x_new[a, k] = x
            if not math.isfinite(x):
                finite = False
    if not finite:
        return -1
    wrap_nb(x_new, hx, hy, offset_nb(t_new, hx, hy), wrapped)
    for a in range(n):
        if wrapped[a, 1] != x_new[a, 1]:
            return 1
    return 0


_AB4_C = tuple(float(c) for c in integrate.AB4_COEFFS)
#: :func:`_ab4_loop_nb`'s stops for one step of :meth:`Simulation.step` (no run targets)
_SINGLE_STEP_STOPS = np.array([math.inf, 0.0, 0.0, math.inf, 0.0, math.inf, math.inf, 0.0, math.inf])

#: :func:`_ab4_loop_nb`'s status: it took ``max_steps`` steps
LOOP_DONE = 0
#: the run reached one of its targets (a sample, checkpoint or end strain: Python acts there)
LOOP_TARGET = 1
#: the far-field anchor is due for its T_inv refresh before the next step
LOOP_ANCHOR = 2
#: the next step would have to be shortened to land on the target (the composed path takes it)
LOOP_SHORT = 3
#: R_VV not SPD, or dpotrs failed, or non-finite velocities: the next step was not taken
LOOP_NOT_SPD = -1
#: the next step's positions are not finite (not taken)
LOOP_NONFINITE = -2


@njit(cache=True)
def _reimage_nb(hist, x_new, wrapped):
    """``History.shifted`` in place: U_x += y_wrapped - y_unwrapped in every stored derivative
    (and U_y += 0, the same operations as adding the composed path's ``add`` array)."""
    n = x_new.shape[0]
    for d in range(hist.shape[0]):
        for a in range(n):
            hist[d, a, 0] = hist[d, a, 0] + (wrapped[a, 1] - x_new[a, 1])
            hist[d, a, 1] = hist[d, a, 1] + 0.0


@njit(cache=True)
def _ab4_loop_nb(pos, hist, t, dt, max_steps, stops, counts, hx, hy, cutoff, fc, forces_on, rvv0, rhs0,
                 rvv, rhs, forces, U, x_new, wrapped, min_gap, g, near, panels, far, edges, coef, fused,
                 factors):
    """Up to ``max_steps`` fast-path AB4 steps in one call (:meth:`Simulation.run`'s loop).

    Each step (one step: :meth:`Simulation.step`'s fast path): :func:`_kinematic_system_nb`,
    LAPACK dpotrf/dpotrs on R_VV (``lapack_nb``, the routines of scipy's wrappers), the SPD check of
    ``system.cholesky`` (info 0 and a finite last pivot), :func:`_ab4_finish_nb`, then the
    history rotated (newest first) and re-imaged on a y-boundary crossing, so the trajectory
    is bitwise that of one step at a time (tested). At N = 25 a step costs ~2.2x the
    dpotrf of R_VV (issue 17 item 3; ``tools/profile_step_loop.py`` splits it; editing
    this file also refreshes numba's on-disk cache of the loop after its callees change). Before every step but the first it
    stops if the far-field anchor is due (``t - far_strain >= far_thresh``, the rule of
    :func:`_with_anchor`), and before every step if it would have to be shortened
    (``target - t < cap_min``, the rule of :meth:`Simulation.step`). After each step it does
    what :meth:`Simulation.run` does after one: the strain snaps to ``target`` within
    ``tol``, and it stops where the run has work (a sample, checkpoint or the end).

    Args:
        pos: (N, 2) positions [a] (updated in place).
        hist: (3, N, 2) AB4 history, newest first [gdot a] (updated in place).
        t, dt: strain and step [strain].
        stops: (9,) ``target, cap_min, tol, t_sample, sample_live, t_checkpoint, until,
            far_strain, far_thresh`` (``sample_live`` 1.0 when the sample falls inside the run).
        counts: (3,) int64, ``n_assemblies`` (= steps = evaluations), ``n_force_evals``,
            ``n_floored`` added here.
        the rest: :func:`_kinematic_system_nb`'s arguments and work arrays (N, 2) for
            :func:`_ab4_finish_nb`; ``rhs`` holds the last solution.

    Returns:
        ``(steps, status, t)``: steps taken, why it stopped (``LOOP_*``), the new strain.
    """
    target, cap_min, tol = stops[0], stops[1], stops[2]
    t_sample, sample_live, t_ck, until = stops[3], stops[4] != 0.0, stops[5], stops[6]
    far_strain, far_thresh = stops[7], stops[8]
    k = 0
    while k < max_steps:
        if k > 0 and t - far_strain >= far_thresh:
            return k, LOOP_ANCHOR, t
        if target - t < cap_min:
            return k, LOOP_SHORT, t
        _, _, n_floored = _kinematic_system_nb(pos, hx, hy, t, cutoff, fc, forces_on, rvv0, rhs0, rvv, rhs,
                                               forces, min_gap, g, near, panels, far, edges, coef, fused,
                                               factors)
        info = dpotrf_lower(rvv)
        if info != 0 or not math.isfinite(rvv[-1, -1]):
            return k, LOOP_NOT_SPD, t
        if dpotrs_lower(rvv, rhs) != 0:
            return k, LOOP_NOT_SPD, t
        t_new = t + dt
        code = _ab4_finish_nb(pos, rhs, hist[0], hist[1], hist[2], dt, hx, hy, t_new, U, x_new, wrapped)
        if code == -2:
            return k, LOOP_NOT_SPD, t
        if code == -1:
            return k, LOOP_NONFINITE, t
        for a in range(pos.shape[0]):
            for c in range(2):
                hist[2, a, c] = hist[1, a, c]
                hist[1, a, c] = hist[0, a, c]
                hist[0, a, c] = U[a, c]
                pos[a, c] = wrapped[a, c]
        if code == 1:
            _reimage_nb(hist, x_new, wrapped)
        counts[0] += 1
        if forces_on:
            counts[1] += 1
        counts[2] += n_floored
        k += 1
        t = t_new
        if abs(t - target) <= tol:
            t = target
        if (sample_live and t >= t_sample - tol) or t >= t_ck - tol or t >= until - tol:
            return k, LOOP_TARGET, t
    return k, LOOP_DONE, t



def factor_and_solve(rvv: np.ndarray, rhs: np.ndarray):
    """``(factor, solution)`` of R_VV v = rhs by the unchecked Cholesky of the hot path
    (``rvv`` is overwritten), or None when R_VV is not SPD or the solve fails (the
    caller then takes the diagnosing path)."""
    c = cholesky(rvv, overwrite=True, check=False)
    if c is None:
        return None
    v = solve_cholesky(c, rhs, check=False)
    return None if v is None else (c, v)

def kinematics_ewald_exact(positions, box, strain, r_inf, cutoff, params, cache: EngineCache, min_gap=None):
    """Velocities for far field + exact lubrication without the 6N x 6N matrix (the
    stepping evaluations, which need no stresslets).

    Solves the system of :func:`solve_kinematics` for the matrix of
    :func:`assemble_ewald_exact` (tested equal): R_VV = (R_VV)_inf + sum over pairs
    of the kinematic blocks of (R2B_exact - R2B_inf), the (R_VV)_inf part taken out of
    the cached far field once per anchor (``cache.kin_inf``). Below CELL_MIN_N particles,
    with the forces' range inside the pair cutoff, the system is made by one numba call
    (:func:`_kinematic_system_nb`), else step by step (:func:`_composed_system`); the two
    are bitwise equal (tested). Gap floor ``min_gap`` [a] (None: ``two_sphere.MIN_GAP``),
    floored pairs counted in ``cache.n_floored``. Returns ``(v (N, 3), ForceResult)``, or
    None when R_VV is not SPD (the caller's full path then raises its diagnosis).
    """
    n = len(positions)
    min_gap = MIN_GAP if min_gap is None else float(min_gap)
    rvv0, rhs0 = _kin_inf(cache, r_inf, n)
    if n < CELL_MIN_N and (not params.active or cutoff >= params.range_cutoff):
        # one numba call: search, forces, system (bitwise the composed path below)
        rvv = np.empty((3 * n, 3 * n), order="F")
        rhs = np.empty(3 * n)
        forces = np.empty((n, 2))
        virial, npairs, n_floored = _kinematic_system_nb(
            np.ascontiguousarray(positions), box.hx, box.hy, float(strain), float(cutoff),
            params.kernel_constants, params.active, rvv0, rhs0, rvv, rhs, forces, min_gap,
            *kinematic_tables(), KK_TO_SD)
        cache.n_floored += n_floored
        if params.active:
            cache.n_force_evals += 1
            fres = ForceResult(forces, float(virial), int(npairs))
        else:
            fres = ForceResult(forces, 0.0, 0)
    else:
        rvv, rhs, fres = _composed_system(positions, box, strain, cutoff, params, cache, rvv0, rhs0, min_gap)
    if cache.pcg is not None:
        v = cache.pcg.solve(rvv, rhs, r_inf)
        return None if v is None else (v.reshape(n, 3), fres)
    solved = factor_and_solve(rvv, rhs)
    return None if solved is None else (solved[1].reshape(n, 3), fres)


class PCGSolver:
    """R_VV V = b by conjugate gradients preconditioned by the Cholesky factor of an earlier R_VV.

    The opt-in stepping solve of :class:`Simulation` (``solver="pcg"``) for large N, where
    the 3N x 3N Cholesky is most of a step (N = 400: dpotrf 38 ms against 0.84 ms for one
    dpotrs and 0.24 ms for one R_VV product, one BLAS thread, best times on a busy 2-core
    machine). The factor is refreshed
    (the matrix of this evaluation factorised, this solve then direct) when there is none,
    when the far-field anchor changed, when CG needs more than ``max_iter`` iterations, or
    when the iterations since the last refresh reach ``refresh_iterations`` (the
    rent-or-buy rule: the iterations cost as much as one factorisation then, so the
    amortised cost stays within 2x of the best refresh interval; default 3N/36, the
    measured dpotrf / (dpotrs + R_VV product) time ratio at N = 400 with numpy's product,
    floored at ``max_iter``; with dsymv the ratio is ~16, and at N = 400 after the layers
    break the cost per evaluation is flat over budgets 20-60, docs/findings.md); otherwise CG (Hestenes & Stiefel 1952; preconditioned form, Saad 2003,
    Iterative Methods for Sparse Linear Systems, alg. 9.1) starts from the previous solve's V
    (``warm_start``, default; V = 0 without it or for the first solve) and stops at
    ``||b - R_VV V||_2 <= rtol ||b||_2``. The product R_VV p is scipy's dsymv on the lower
    triangle, not numpy's ``@``: numpy and scipy each bring their own OpenBLAS with its own
    thread pool, and alternating the two pools in every iteration (numpy's product, scipy's
    dpotrs) made an evaluation at N = 400 with two BLAS threads 2.4-2.7x slower (43 against
    18 ms and 36 against 13 ms in two runs of ``tools/pcg_product_probe.py``; docs/findings.md,
    "Large N: what N = 400 costs"). With the factor of the same matrix it stops after
    exactly one iteration (the preconditioned system is the identity).

    Not bitwise the direct solve (it agrees to ``rtol`` times the condition number's effect,
    tested against it), and a resumed run starts without the factor, so it is not bitwise
    the uninterrupted run either: use it for production runs at large N, not for the
    bitwise-resume guarantee.

    Counters: ``n_factor`` (refreshes), ``n_pcg`` (CG solves that converged),
    ``iterations`` (their total), ``last`` (iterations of the last solve, 0 after a refresh),
    ``since`` (iterations since the last refresh), ``n_failed`` (CG tries that did not
    converge within ``max_iter``, each followed by a refresh), ``log`` (per try: its
    iterations, 0 for a refresh, -1 for a failed try).
    """

    def __init__(self, rtol: float = 1e-10, max_iter: int = 20, refresh_iterations: int | None = None,
                 warm_start: bool = True):
        if not (0 < rtol < 1) or int(max_iter) < 1 or (refresh_iterations is not None
                                                         and int(refresh_iterations) < 1):
            raise ValueError(f"PCGSolver: need 0 < rtol < 1, max_iter >= 1 and refresh_iterations >= 1, "
                             f"got rtol={rtol}, max_iter={max_iter}, refresh_iterations={refresh_iterations}")
        self.rtol = float(rtol)
        self.max_iter = int(max_iter)
        self.refresh_iterations = None if refresh_iterations is None else int(refresh_iterations)
        self.warm_start = bool(warm_start)
        self.factor = None
        self._anchor = None
        self._x = None
        self.n_factor = 0
        self.n_pcg = 0
        self.iterations = 0
        self.last = 0
        self.since = 0
        self.n_failed = 0
        self.log: list[int] = []

    def budget(self, m: int) -> int:
        """Iterations after which the factor of an m x m R_VV is refreshed."""
        if self.refresh_iterations is not None:
            return self.refresh_iterations
        return max(self.max_iter, m // 36)

    def _cg(self, A, b):
        c = self.factor
        bn = float(np.linalg.norm(b))
        if bn == 0.0:
            return np.zeros_like(b), 0
        x0 = self._x
        if self.warm_start and x0 is not None and x0.shape == b.shape:
            x = x0.copy()
            r = b - _dsymv(1.0, A, x, lower=1)
        else:
            x = np.zeros_like(b)
            r = b.copy()
        z = _dpotrs(c, r, lower=1)[0]
        p = z.copy()
        rz = float(r @ z)
        for k in range(1, self.max_iter + 1):
            Ap = _dsymv(1.0, A, p, lower=1)
            pAp = float(p @ Ap)
            if not (pAp > 0.0 and math.isfinite(pAp)):
                return None, k  # not SPD (or broken down): refresh
            alpha = rz / pAp
            x += alpha * p
            r -= alpha * Ap
            if float(np.linalg.norm(r)) <= self.rtol * bn:
                return x, k
            z = _dpotrs(c, r, lower=1)[0]
            rz_new = float(r @ z)
            p = z + (rz_new / rz) * p
            rz = rz_new
        return None, self.max_iter

    def solve(self, rvv, rhs, anchor=None):
        """V with R_VV V = rhs (``rvv`` (3N, 3N) full symmetric, Fortran order; overwritten on a
        refresh); None when R_VV is not SPD. ``anchor``: the far field the matrix was built on
        (a new one refreshes the factor)."""
        if self.factor is not None and anchor is self._anchor and self.since < self.budget(len(rhs)):
            x, k = self._cg(rvv, rhs)
            if x is not None and np.all(np.isfinite(x)):
                self.n_pcg += 1
                self.iterations += k
                self.since += k
                self.last = k
                self.log.append(k)
                self._x = x
                return x
            self.n_failed += 1
            self.log.append(-1)
        solved = factor_and_solve(rvv, rhs)
        if solved is None:
            return None
        c, v = solved
        self.factor, self._anchor = c, anchor
        self.n_factor += 1
        self.last = self.since = 0
        self.log.append(0)
        self._x = v
        return v


def _kin_inf(cache: EngineCache, r_inf, n):
    """``((R_VV)_inf, (R_VE.E)_inf)`` of the cached far field, taken out of ``r_inf`` once per anchor."""
    if cache.kin_inf is None or cache.kin_inf[0] is not r_inf:
        if not isinstance(r_inf, np.ndarray):  # factored: formed with it
            cache.kin_inf = (r_inf, r_inf.rvv, r_inf.rhs)
            return r_inf.rvv, r_inf.rhs
        rvv0 = np.empty((3 * n, 3 * n), order="F")
        rhs0 = np.empty(3 * n)
        kinematic_system_nb(r_inf, np.zeros((n, 3)), rvv0, rhs0)
        cache.kin_inf = (r_inf, rvv0, rhs0)
    return cache.kin_inf[1], cache.kin_inf[2]


def _composed_system(positions, box, strain, cutoff, params, cache, rvv0, rhs0, min_gap):
    """R_VV, R_VE.E + F_p and the forces of :func:`kinematics_ewald_exact`, step by step
    (any N, any force range; :func:`_kinematic_system_nb` is the same in one call)."""
    n = len(positions)
    i, j, dr = pairs_within_unchecked(positions, box, strain, float(cutoff))
    fres = _interparticle(positions, box, strain, params, (i, j, dr), cutoff, cache)
    rvv = rvv0.copy(order="F")
    rhs = rhs0.copy()
    rhs.reshape(n, 3)[:, :2] += fres.forces
    if len(i):
        cache.n_floored += add_pairs_kinematic_exact_nb(rvv, rhs, i, j, dr, min_gap, *kinematic_tables(),
                                                        KK_TO_SD)
    return rvv, rhs, fres


def _interparticle(positions, box, strain, params, pairs, pairs_cutoff, cache: EngineCache) -> ForceResult:
    """The eq. (6) forces; from ``pairs`` (the lubrication pair list, None: none) when it
    covers the force range, else from a pair search of their own."""
    n = len(positions)
    if not params.active:
        return ForceResult(np.zeros((n, 2)), 0.0, 0)
    cache.n_force_evals += 1
    if pairs is not None and pairs_cutoff >= params.range_cutoff:
        return pair_forces(n, pairs[0], pairs[1], pairs[2], params)
    return interparticle_forces(positions, box, strain, params)


def _cached_params(scene, cache: EngineCache):
    """The scene's pair-force parameters and box, made once per cache."""
    if cache.force_params is None:
        cache.force_params = force_params(scene)
    if cache.box is None:
        cache.box = scene.box
    return cache.force_params, cache.box


def _evaluate(scene, positions, strain, cache: EngineCache, r_inf, want_stresslets=False) -> Kinematics:
    positions = np.asarray(positions, dtype=float)
    n = len(positions)
    params, box = _cached_params(scene, cache)
    lub = scene.lubrication
    fast = None
    factored = r_inf is not None and not isinstance(r_inf, np.ndarray)
    if ((not want_stresslets or factored) and r_inf is not None and scene.far_field is not None
            and lub is not None and lub.form == "exact" and n > 1):
        # None when R_VV is not SPD: the full path below then raises its diagnosis
        fast = kinematics_ewald_exact(positions, box, strain, r_inf, lub.cutoff, params, cache, lub.gap_floor)
    if fast is not None:
        (v, fres), stress = fast, None
        if want_stresslets:
            stress = _factored_stresslets(r_inf, v, positions, box, strain, lub, cache)
    else:
        sparse = scene.far_field is None and lub is not None and n >= SPARSE_MIN_N
        if sparse:
            tables = sparse_tables(scene, positions, strain, box, cache)
            R, pairs = None, tables[:3]
        else:
            R, pairs = assemble(scene, positions, strain, r_inf, box, cache)
        fres = _interparticle(positions, box, strain, params, pairs,
                              lub.cutoff if lub is not None else 0.0, cache)
        if sparse:
            v, stress, _ = solve_kinematics_sparse(scene, positions, strain, fres.forces, box,
                                                   want_stresslets, tables)
        else:
            v, stress = solve_kinematics(R, fres.forces, want_stresslets, positions, box, strain)
    cache.n_assemblies += 1
    U = v[:, :2].copy()
    U[:, 0] += positions[:, 1]
    omega = v[:, 2] - 0.5
    if stress is None:
        return Kinematics(U, omega, v, fres.forces, fres.virial)
    cache.n_stresslets += 1
    vis = rheology.viscosity(stress, fres.virial, scene.particles.phi_a, n)
    return Kinematics(U, omega, v, fres.forces, fres.virial, stress, vis.eta, vis.eta_hydro,
                      vis.eta_interparticle)


def _factored_stresslets(r_inf, v, positions, box, strain, lub, cache: EngineCache):
    """Eq. (8) stresslets with a factored far field (no 6N x 6N matrix): the far field's part
    by one solve with its factor (``KinematicFarField.stresslets``) plus the pairs' part of
    R2B_exact - R2B_inf within the lubrication cutoff (``system.pair_stresslets_nb``, the
    blocks ``assemble_ewald_exact`` adds). The same S as ``solve_kinematics`` on the
    assembled matrix for the same V (tested)."""
    from sdrepro.hydro.system import pair_stresslets_nb

    stress = r_inf.stresslets(v)
    i, j, dr = pairs_within(positions, box, strain, lub.cutoff)
    if len(i):
        r = np.sqrt(dr[:, 0] * dr[:, 0] + dr[:, 1] * dr[:, 1])
        table, n_floored = far_field_correction_table(r, "exact", return_floored=True, min_gap=lub.gap_floor)
        cache.n_floored += n_floored
        pair_stresslets_nb(i, j, dr, np.ascontiguousarray(table[:, 0::2]), np.ascontiguousarray(table[:, 1::2]),
                           KK_TO_SD, np.ascontiguousarray(v).ravel(), stress)
    return stress


class _WSolver:
    """(I - gh J)^-1 for the Rosenbrock W-method, J = P R_VV^-1 P^T J_F (resistance frozen).

    P picks the translational velocities out of (U_x, U_y, Omega_z); J_F (2N x 2N) is the
    symmetric Jacobian of the interparticle forces. With w solving
    (R_VV - gh P^T J_F P) w = P^T J_F rhs, the solution is k = rhs + gh P w (exact algebra:
    substitute and use R_VV w - ... = 0). The modified matrix is symmetric; it is factorised
    by Cholesky, or by LU when it is not positive definite (the tangential part
    (f/r)(I - n n^T) of J_F is positive), once per distinct gh.
    """

    def __init__(self, rvv, jac_f):
        self.rvv = rvv
        self.jf = jac_f
        n = jac_f.shape[0] // 2
        kin = (3 * np.arange(n)[:, None] + np.arange(2)[None, :]).ravel()
        self.kin = kin
        self.j3 = np.zeros_like(rvv)
        self.j3[np.ix_(kin, kin)] = jac_f
        self.active = bool(np.any(jac_f != 0.0))
        self._gh = None
        self._fac = None
        self.n_lu = 0

    def _factor(self, gh):
        if gh == self._gh:
            return self._fac
        from scipy.linalg import lu_factor

        m = np.asfortranarray(self.rvv - gh * self.j3)
        c = cholesky(m, check=False)
        if c is not None:
            fac = ("chol", c)
        else:
            fac = ("lu", lu_factor(m, check_finite=True))
            self.n_lu += 1
        self._gh, self._fac = gh, fac
        return fac

    def __call__(self, gh, rhs):
        if not self.active or gh == 0.0:
            return rhs
        from scipy.linalg import lu_solve

        kind, fac = self._factor(gh)
        b = np.zeros(self.rvv.shape[0])
        b[self.kin] = self.jf @ rhs.ravel()
        if kind == "chol":
            w = solve_cholesky(fac, b, what="the Rosenbrock stage solve")
        else:
            w = lu_solve(fac, b)
        if not np.all(np.isfinite(w)):
            raise ResistanceError("the Rosenbrock stage solve gave non-finite values; "
                                  "check the forces and the resistance for nan/inf")
        return rhs + gh * w[self.kin].reshape(rhs.shape)


def _w_system(scene, positions, strain, cache: EngineCache, r_inf):
    """f(t, x), the W-method solver and df/dt at fixed x, from one assembly (``"rosenbrock"``).

    Returns:
        (U (N, 2), solve, ft (N, 2) or None): the velocities of :func:`_evaluate`;
        ``solve(gh, rhs)`` = (I - gh J)^-1 rhs (:class:`_WSolver`); ``ft`` = P R_VV^-1 P^T dF/dt,
        the explicit time dependence of f through the Lees–Edwards image offset (pairs across
        the y boundary), with the resistance frozen.
    """
    from sdrepro.forces import pair_force_jacobian_kernel, pair_force_shift_rate_kernel

    positions = np.asarray(positions, dtype=float)
    n = len(positions)
    params, box = _cached_params(scene, cache)
    sparse = scene.far_field is None and scene.lubrication is not None and n >= SPARSE_MIN_N
    if sparse:  # dense W-solve on the sparse scene's matrix (correct; cost O(N^3))
        from sdrepro.hydro.resistance import build_resistance

        lub = scene.lubrication
        res = build_resistance(positions, box, strain, far_field="none", lubrication=lub.form,
                               cutoff=lub.cutoff, min_gap=lub.gap_floor)
        cache.n_floored += res.n_floored
        R, pairs = res.matrix, (res.i, res.j, res.dr)
    else:
        R, pairs = assemble(scene, positions, strain, r_inf, box, cache)
    cache.n_assemblies += 1
    fp = np.zeros((n, 3))
    jf = np.zeros((2 * n, 2 * n))
    dfdt = None
    if params.active:
        if pairs is not None and scene.lubrication.cutoff >= params.range_cutoff:
            fi, fj, fdr = pairs
        else:
            fi, fj, fdr = pairs_within(positions, box, strain, params.range_cutoff)
        fres = pair_forces(n, fi, fj, fdr, params)
        cache.n_force_evals += 1
        fp[:, :2] = fres.forces
        if len(fi):
            fi = np.ascontiguousarray(fi, dtype=np.int64)
            fj = np.ascontiguousarray(fj, dtype=np.int64)
            fdr = np.ascontiguousarray(fdr, dtype=np.float64)
            consts = params.kernel_constants
            pair_force_jacobian_kernel(n, fi, fj, fdr, *consts, jf)
            shift = fdr[:, 1] - (positions[fj, 1] - positions[fi, 1])  # image x-shift per strain
            if np.any(shift != 0.0):
                dfdt = np.empty((n, 2))
                pair_force_shift_rate_kernel(n, fi, fj, fdr, shift, *consts, dfdt)
    rvv = np.empty((3 * n, 3 * n), order="F")
    rhs = np.empty(3 * n)
    kinematic_system_nb(R, fp, rvv, rhs)
    c = cholesky(rvv, diagnosis=_spd_diagnosis(positions, box, strain, lambda: np.array(rvv)))
    v = solve_cholesky(c, rhs, strain=strain).reshape(n, 3)
    U = v[:, :2].copy()
    U[:, 0] += positions[:, 1]
    ft = None
    if dfdt is not None:
        b = np.zeros((n, 3))
        b[:, :2] = dfdt
        ft = solve_cholesky(c, b.ravel(), strain=strain).reshape(n, 3)[:, :2].copy()
    return U, _WSolver(np.array(rvv), jf), ft


def r_inf_for(scene, state: SDState, cache: EngineCache):
    """The cached (M_inf)^-1 for the state's anchor (built if the anchor changed); None without far field."""
    if scene.far_field is None:
        return None
    if state.far_positions is None:
        raise ValueError("state.far_positions: the scene has a far field but the state has no anchor; "
                         "build states with initial_state() or Simulation")
    if cache.r_inf is not None and cache.far_obj is state.far_positions and cache.far_strain == state.far_strain:
        return cache.r_inf  # same anchor object: no comparison needed
    key = np.ascontiguousarray(state.far_positions).tobytes()
    cache.far_obj = state.far_positions
    if cache.r_inf is None or cache.far_strain != state.far_strain or cache.far_key != key:
        cache.r_inf = far_field_anchor(scene, state.far_positions, state.far_strain)
        cache.far_strain, cache.far_key = state.far_strain, key
        cache.n_far_builds += 1
    return cache.r_inf


def _with_anchor(scene, state: SDState) -> SDState:
    """Move the far-field anchor to the current configuration if T_inv has elapsed (or none yet)."""
    if scene.far_field is None:
        return state
    t_inv = scene.far_field.t_inv
    if state.far_positions is None or state.strain - state.far_strain >= t_inv * (1 - 1e-9):
        return replace(state, far_positions=np.array(state.positions, copy=True), far_strain=float(state.strain))
    return state


def velocities(scene, state: SDState, cache: EngineCache | None = None, stresslets: bool | None = None) -> Kinematics:
    """Kinematics of ``state`` (velocities; stresslets and eq. (7) if asked).

    Args:
        scene: the :class:`sdrepro.scene.Scene`.
        state: positions and strain (and the far-field anchor if the scene has a far field).
        cache: reused between calls (far-field matrix, counters); a fresh one if None.
        stresslets: compute stresslets and viscosity; default ``scene.stresslets``.
    """
    cache = EngineCache() if cache is None else cache
    want = scene.stresslets if stresslets is None else bool(stresslets)
    state = _with_anchor(scene, state)
    r_inf = r_inf_for(scene, state, cache)
    return _evaluate(scene, state.positions, state.strain, cache, r_inf, want)


# ---------------------------------------------------------------------------
# initial configurations
# ---------------------------------------------------------------------------


def lattice_positions(n: int, h: float) -> np.ndarray:
    """Square lattice of m x m = n sites, spacing h/m [a] (= R0 = (pi/phi_a)^1/2), offset by half a spacing."""
    m = math.isqrt(n)
    if m * m != n:
        raise ValueError(f"particles.n: a square lattice needs a perfect square, got {n}")
    s = h / m
    g = (np.arange(m) + 0.5) * s
    xx, yy = np.meshgrid(g, g, indexing="xy")
    return np.column_stack([xx.ravel(), yy.ravel()])


def random_positions(n: int, box, rng: np.random.Generator, min_gap: float = 1e-3,
                     max_sweeps: int = 20000) -> np.ndarray:
    """Random non-overlapping configuration: uniform random centres, then overlap relaxation.

    Random sequential addition jams near phi_a = 0.55, below the paper's 0.74, so
    centres are drawn uniformly and then relaxed (Jacobi sweeps of a harmonic
    overlap repulsion): every pair closer than 2 + 5 ``min_gap`` is pushed apart
    along its line of centres by a quarter of its deficit, until every gap is at
    least ``min_gap`` [a]. (A half-deficit push oscillates once a sphere has many
    contacts.) About 300 sweeps for N = 25 at phi_a = 0.74. Deterministic for a
    given generator state.

    Raises:
        ValueError: if no configuration is found within ``max_sweeps`` sweeps.
    """
    x = np.column_stack([rng.uniform(0, box.hx, n), rng.uniform(0, box.hy, n)])
    accept, target = 2.0 + min_gap, 2.0 + 5.0 * min_gap
    for _ in range(max_sweeps):
        i, j, dr = pairs_within(x, box, 0.0, target)
        r = np.hypot(dr[:, 0], dr[:, 1])
        if len(i) == 0 or r.min() >= accept:
            return box.wrap(x, 0.0)
        r = np.where(r == 0, 1e-12, r)
        push = (0.25 * (target - r) / r)[:, None] * dr
        disp = np.zeros_like(x)
        np.add.at(disp, j, push)
        np.add.at(disp, i, -push)
        x = box.wrap(x + disp, 0.0)
    raise ValueError(f"particles.phi_a: no non-overlapping random configuration of {n} spheres found "
                     f"in {max_sweeps} sweeps; lower phi_a or use init = \"lattice\"")


def initial_state(scene, rng: np.random.Generator | None = None) -> SDState:
    """The initial state declared by ``scene.particles``.

    "lattice": :func:`lattice_positions`; "random": :func:`random_positions` with
    ``numpy.random.default_rng(seed)`` (or ``rng`` if given); "file"/"run":
    ``sdrepro.io.load_positions`` (a positions file, at strain 0) or
    ``load_final_positions`` (the last sample of another run). Lattice, random and
    file starts are at strain 0; a run continuation starts at the source's final
    strain modulo the Lees–Edwards period h_x/h_y (= 1 for the square cell), so
    its image lattice is the one it was saved with.
    """
    p = scene.particles
    box = scene.box
    seed = None
    if p.init == "lattice":
        x = lattice_positions(p.n, box.hx)
    elif p.init == "random":
        seed = p.seed
        rng = np.random.default_rng(p.seed) if rng is None else rng
        x = random_positions(p.n, box, rng)
    elif p.init in ("file", "run"):
        from sdrepro import io as sdio

        if p.init == "file":
            x, saved_strain = sdio.load_positions(p.path, p.n), 0.0
        else:
            x, saved_strain = sdio.load_final_positions(p.path, p.n), sdio.load_final_strain(p.path)
        x = np.asarray(x, dtype=float)
        if x.shape != (p.n, 2):
            raise ValueError(f"particles.path: {p.path} holds positions of shape {x.shape}, "
                             f"the scene declares n = {p.n}; fix particles.n or the file")
        # The Lees–Edwards lattice (offset delta = gamma h_y mod h_x) is periodic in strain
        # with period h_x/h_y; starting at the saved strain modulo that period keeps the
        # saved configuration's image lattice, with strain counted afresh from [0, h_x/h_y).
        period = box.hx / box.hy
        strain0 = _grid(float(saved_strain) % period)
        if strain0 >= period:
            strain0 = 0.0
        x = box.wrap(x, strain0)
        se, ce = scene.sample_every, scene.checkpoint_every
        state = SDState(positions=x, strain=strain0, dt_next=scene.integrator.dt,
                        next_sample=int(math.ceil(strain0 / se - 1e-9)),
                        next_checkpoint=int(math.floor(strain0 / ce + 1e-9)) + 1)
        return _with_anchor(scene, state)
    else:  # pragma: no cover - the scene validates init
        raise ValueError(f"particles.init: unknown kind {p.init!r}")
    state = SDState(positions=x, strain=0.0, dt_next=scene.integrator.dt, seed=seed)
    return _with_anchor(scene, state)


# ---------------------------------------------------------------------------
# the run
# ---------------------------------------------------------------------------


@njit(cache=True)
def gap_dt_nb(x, v, ii, jj, dr0, r0, allow):
    """min over near pairs of allow / |d gap / dt| (inf when none approaches or recedes).

    The approach rate of pair (i, j) is d0 . (v_j - v_i + (dr0_y - (y_j - y_i)) e_x),
    the relative velocity of the minimum image of j (Lees-Edwards), along d0 = dr0 / r0.
    """
    best = math.inf
    for m in range(ii.shape[0]):
        a = ii[m]
        b = jj[m]
        dvx = (v[b, 0] - v[a, 0]) + (dr0[m, 1] - (x[b, 1] - x[a, 1]))
        dvy = v[b, 1] - v[a, 1]
        rate = abs((dr0[m, 0] * dvx + dr0[m, 1] * dvy) / r0[m])
        if rate > 0.0:
            q = allow[m] / rate
            if q < best:
                best = q
    return best


@njit(cache=True)
def gap_ratio_nb(xa, xb, dt, ii, jj, dr0, image_shift, h0, allow):
    """max over near pairs of |h(xb) - h0| / allow, the pair separation moved from dr0 by
    the displacement xa -> xb (and the image's shift over dt)."""
    worst = 0.0
    for m in range(ii.shape[0]):
        a = ii[m]
        b = jj[m]
        dx = dr0[m, 0] + (xb[b, 0] - xb[a, 0]) - (xa[b, 0] - xa[a, 0]) + image_shift[m] * dt
        dy = dr0[m, 1] + (xb[b, 1] - xb[a, 1]) - (xa[b, 1] - xa[a, 1])
        q = abs((math.hypot(dx, dy) - 2.0) - h0[m]) / allow[m]
        if q > worst:
            worst = q
    return worst


def _gap_watch_cutoff(box) -> float:
    """Centre distance [a] within which the adaptive gap controls watch a pair: GAP_WATCH,
    at most half the smaller cell side."""
    return float(min(GAP_WATCH, 0.5 * min(box.hx, box.hy)))


def _near_pairs(scene, positions, strain, box=None):
    box = scene.box if box is None else box
    pos = np.asarray(positions, dtype=float)
    return pairs_within_unchecked(pos, box, strain, _gap_watch_cutoff(box))


_judge_core_nb = njit(cache=True)(integrate.judge_core)
_next_step_nb = njit(cache=True)(integrate.next_step)
_BS_C, _BS_B3, _BS_B2 = integrate._BS_C, integrate._BS_B3, integrate._BS_B2
_JUDGE_FORCED, _JUDGE_RETRY = integrate.JUDGE_FORCED, integrate.JUDGE_RETRY
#: :func:`_bs_loop_nb`'s status: more than ``max_tries`` rejections (the composed path raises)
LOOP_TRIES = -3


@njit(cache=True)
def _bs_eval_nb(x, t, U, hx, hy, cutoff, fc, forces_on, rvv0, rhs0, rvv, rhs, forces, min_gap, g, near,
                panels, far, edges, coef, fused, factors):
    """One right-hand side f(t, x) of the adaptive step, the composed path's ``_evaluate`` ->
    ``kinematics_ewald_exact`` (its one-call branch, :func:`_kinematic_system_nb`, LAPACK
    dpotrf/dpotrs and ``system.cholesky``'s SPD check, ``U = V[:, :2] + (y, 0)``) in the same
    operations. Writes ``U`` (N, 2); returns the floored pairs, or -1 (nothing usable written)
    when ``x`` or the solution is not finite or R_VV is not SPD (the composed path decides)."""
    n = x.shape[0]
    for a in range(n):
        if not (math.isfinite(x[a, 0]) and math.isfinite(x[a, 1])):
            return -1
    _, _, n_floored = _kinematic_system_nb(x, hx, hy, t, cutoff, fc, forces_on, rvv0, rhs0, rvv, rhs, forces,
                                           min_gap, g, near, panels, far, edges, coef, fused, factors)
    info = dpotrf_lower(rvv)
    if info != 0 or not math.isfinite(rvv[-1, -1]):
        return -1
    if dpotrs_lower(rvv, rhs) != 0:
        return -1
    for m in range(rhs.shape[0]):
        if not math.isfinite(rhs[m]):
            return -1
    for a in range(n):
        U[a, 0] = rhs[3 * a] + x[a, 1]
        U[a, 1] = rhs[3 * a + 1]
    return n_floored


@njit(cache=True)
def _bs_loop_nb(pos, hist, t, dt_try, max_steps, stops, ctrl, counts, out, hx, hy, gap_cut, cutoff, fc,
                forces_on, rvv0, rhs0, rvv, rhs, forces, xs, k2, k3, k4, x3, wrapped, min_gap, g, near, panels,
                far, edges, coef, fused, factors):
    """Up to ``max_steps`` adaptive (Bogacki–Shampine 3(2)) steps of :meth:`Simulation.run` in one call.

    Each step is :meth:`Simulation.step` with ``integrate.BogackiShampine.step`` in the same
    floating-point operations in the same order, so the trajectory is bitwise the composed
    path's (tested): the gap controls of ``Simulation._controls`` (near pairs of
    ``_near_pairs`` at the step's start, :func:`gap_dt_nb` before the tries,
    :func:`gap_ratio_nb` after each), FSAL ``k1`` from the history, three evaluations per try
    (:func:`_bs_eval_nb`), the error ``max |x3 - x2| / atol``, ``integrate.judge_core`` and
    ``integrate.next_step`` compiled from their own source, ``dt_cap = target - t``; then the
    wrap at ``t + h``, the history (k4) re-imaged on a y-boundary crossing, and what
    :meth:`Simulation.run` does after a step (the strain snapped to ``target`` within ``tol``,
    a stop where the run has work). Before every step but the first it stops when the
    far-field anchor is due (the rule of :func:`_with_anchor`). A step it cannot finish (a
    solve that fails, anything non-finite, more than ``max_tries`` rejections) is not taken:
    it returns, and the composed path takes that step and raises its usual error.

    Args:
        pos: (N, 2) positions [a] (updated in place).
        hist: (1, N, 2) FSAL history f(t, x) [gdot a] (updated in place).
        t, dt_try: strain and the step to try first (the state's ``dt_next``) [strain].
        stops: (8,) ``target, tol, t_sample, sample_live, t_checkpoint, until, far_strain,
            far_thresh``.
        ctrl: (5,) ``atol, dt_min, dt_max, gap_fraction, max_tries`` (the scene's integrator).
        counts: (6,) int64, ``n_assemblies``, ``n_force_evals``, ``n_floored``, ``n_evals``,
            ``n_rejected``, ``n_forced`` of the steps taken, added here.
        out: (2,) float, the last step and the proposed next step (written when a step was taken).
        gap_cut: ``_gap_watch_cutoff(box)``.
        the rest: :func:`_kinematic_system_nb`'s arguments, work arrays ``xs, k2, k3, k4, x3,
            wrapped`` (N, 2).

    Returns:
        ``(steps, status, t)``: steps taken, why it stopped (``LOOP_*``), the new strain.
    """
    target, tol, t_sample, sample_live = stops[0], stops[1], stops[2], stops[3] != 0.0
    t_ck, until, far_strain, far_thresh = stops[4], stops[5], stops[6], stops[7]
    atol, dt_min, dt_max, frac, max_tries = ctrl[0], ctrl[1], ctrl[2], ctrl[3], int(ctrl[4])
    b30, b31, b32 = _BS_B3
    b20, b21, b22, b23 = _BS_B2
    c1, c2 = _BS_C[1], _BS_C[2]
    n = pos.shape[0]
    k1 = hist[0]
    k = 0
    while k < max_steps:
        if k > 0 and t - far_strain >= far_thresh:
            return k, LOOP_ANCHOR, t
        # Simulation._controls: the near pairs at the step's start
        delta = offset_nb(t, hx, hy)
        wrap_nb(pos, hx, hy, delta, wrapped)
        ii, jj, dr0 = all_pairs_nb(wrapped, hx, hy, delta, gap_cut)
        npairs = ii.shape[0]
        # the array expressions of Simulation._controls (np.hypot, not math.hypot: with the
        # JIT off CPython's math.hypot is not libm's hypot, which np.hypot is)
        r0 = np.hypot(dr0[:, 0], dr0[:, 1])
        h0 = r0 - 2.0
        allow = frac * np.maximum(h0, GAP_FLOOR)
        image_shift = dr0[:, 1] - (pos[jj, 1] - pos[ii, 1])
        # BogackiShampine.step
        proposal = min(max(dt_try, dt_min), dt_max)
        gdt = math.inf if npairs == 0 else GAP_SAFETY * gap_dt_nb(pos, k1, ii, jj, dr0, r0, allow)
        proposal = min(proposal, max(gdt, dt_min))
        dt_cap = target - t
        rejected = 0
        evals = 0
        floored = 0
        while True:
            h = min(proposal, dt_cap)
            for a in range(n):
                for c in range(2):
                    xs[a, c] = pos[a, c] + (h * 0.5) * k1[a, c]
            nf = _bs_eval_nb(xs, t + c1 * h, k2, hx, hy, cutoff, fc, forces_on, rvv0, rhs0, rvv, rhs, forces,
                             min_gap, g, near, panels, far, edges, coef, fused, factors)
            if nf < 0:
                return k, LOOP_NOT_SPD, t
            floored += nf
            for a in range(n):
                for c in range(2):
                    xs[a, c] = pos[a, c] + (h * 0.75) * k2[a, c]
            nf = _bs_eval_nb(xs, t + c2 * h, k3, hx, hy, cutoff, fc, forces_on, rvv0, rhs0, rvv, rhs, forces,
                             min_gap, g, near, panels, far, edges, coef, fused, factors)
            if nf < 0:
                return k, LOOP_NOT_SPD, t
            floored += nf
            for a in range(n):
                for c in range(2):
                    x3[a, c] = pos[a, c] + h * ((b30 * k1[a, c] + b31 * k2[a, c]) + b32 * k3[a, c])
            nf = _bs_eval_nb(x3, t + h, k4, hx, hy, cutoff, fc, forces_on, rvv0, rhs0, rvv, rhs, forces,
                             min_gap, g, near, panels, far, edges, coef, fused, factors)
            if nf < 0:
                return k, LOOP_NOT_SPD, t
            floored += nf
            evals += 3
            err = 0.0
            for a in range(n):
                for c in range(2):
                    x2 = pos[a, c] + h * (((b20 * k1[a, c] + b21 * k2[a, c]) + b22 * k3[a, c]) + b23 * k4[a, c])
                    d = abs(x3[a, c] - x2)
                    if not math.isfinite(d):
                        return k, LOOP_NONFINITE, t
                    if d > err:
                        err = d
            err = err / atol
            gr = 0.0 if npairs == 0 else gap_ratio_nb(pos, x3, h, ii, jj, dr0, image_shift, h0, allow)
            if not (math.isfinite(err) and math.isfinite(gr)):
                return k, LOOP_NONFINITE, t
            verdict, fac, retry = _judge_core_nb(err, gr, 1.0 / 3.0, h, dt_min)
            if verdict != _JUDGE_RETRY:
                forced = verdict == _JUDGE_FORCED
                break
            rejected += 1
            if rejected > max_tries:
                return k, LOOP_TRIES, t
            proposal = retry
        dt_next = _next_step_nb(h, proposal, fac, dt_min, dt_max)
        # Simulation.step: wrap at t + h, the history re-imaged on a y-boundary crossing
        t_new = t + h
        wrap_nb(x3, hx, hy, offset_nb(t_new, hx, hy), wrapped)
        crossed = False
        for a in range(n):
            if wrapped[a, 1] != x3[a, 1]:
                crossed = True
            for c in range(2):
                pos[a, c] = wrapped[a, c]
                k1[a, c] = k4[a, c]
        if crossed:
            _reimage_nb(hist, x3, wrapped)
        counts[0] += evals
        if forces_on:
            counts[1] += evals
        counts[2] += floored
        counts[3] += evals
        counts[4] += rejected
        if forced:
            counts[5] += 1
        out[0] = h
        out[1] = dt_next
        dt_try = dt_next
        k += 1
        t = t_new
        if abs(t - target) <= tol:
            t = target
        if (sample_live and t >= t_sample - tol) or t >= t_ck - tol or t >= until - tol:
            return k, LOOP_TARGET, t
    return k, LOOP_DONE, t


@dataclass(frozen=True)
class RunInfo:
    """Progress report passed to ``progress_cb`` after every sample.

    Attributes:
        strain, step: where the run is.
        until: the strain the run goes to.
        wall_s: seconds since :meth:`Simulation.run` started.
        eta: last sampled viscosity (nan if not sampled).
        min_gap: minimum surface gap at the last sample [a].
        dt: last step [strain].
    """

    strain: float
    step: int
    until: float
    wall_s: float
    eta: float
    min_gap: float
    dt: float


class Simulation:
    """A run of one scene: the only stateful object of the engine.

    ``Simulation(scene, state).run(until_strain, observers, checkpoint_cb,
    progress_cb)`` advances ``self.state`` to ``until_strain``; ``self.state`` is
    always the last completed step (safe to checkpoint after Ctrl-C).
    """

    def __init__(self, scene, state: SDState | None = None, integrator: str | None = None,
                 solver: str = "direct", pcg_rtol: float = 1e-10, pcg_max_iter: int = 20,
                 pcg_refresh_iterations: int | None = None, pcg_warm_start: bool = True):
        """``integrator`` overrides ``scene.integrator.name`` (same controls), e.g. "rosenbrock".

        ``solver``: the stepping solve of a far field + exact lubrication scene: "direct"
        (Cholesky every evaluation; bitwise resumable) or "pcg" (:class:`PCGSolver` with
        ``pcg_rtol``, ``pcg_max_iter``, ``pcg_refresh_iterations``, ``pcg_warm_start``: for
        large N, not bitwise).
        """
        if solver not in ("direct", "pcg"):
            raise ValueError(f"solver: {solver!r}; choose 'direct' or 'pcg'")
        self.scene = scene
        self.state = initial_state(scene) if state is None else state
        self.cache = EngineCache(force_params=force_params(scene), box=scene.box)
        self.integrator = get_integrator(scene.integrator.name if integrator is None else integrator)
        if solver == "pcg":
            self.cache.pcg = PCGSolver(pcg_rtol, pcg_max_iter, pcg_refresh_iterations, pcg_warm_start)
        self._fast_ab4 = (solver == "direct"
                          and _fast_ab4_eligible(scene, self.integrator, len(self.state.positions), self.cache))
        self._fast_bs = (solver == "direct"
                         and _fast_bs_eligible(scene, self.integrator, len(self.state.positions), self.cache))
        self._work = None
        self._bs_work = None

    #: most steps one call of the compiled loop takes (then Python looks in: Ctrl-C, callbacks)
    loop_max_steps = 1000

    def _ab4_fast(self, state: SDState, dt: float):
        """One AB4 step past the start-up (the fast path of :meth:`step`): :meth:`_ab4_steps`
        with one step and no run targets. Returns the new state, or None when R_VV is not SPD
        or the velocities are not finite (the composed path then raises its diagnosis)."""
        new, status = self._ab4_steps(state, dt, 1, _SINGLE_STEP_STOPS)
        if new is None and status == LOOP_NONFINITE:
            raise FloatingPointError(f"non-finite positions after the step at strain {state.strain}")
        return new

    def _ab4_steps(self, state: SDState, dt: float, max_steps: int, stops: np.ndarray):
        """Up to ``max_steps`` AB4 steps past the start-up in one numba call (:func:`_ab4_loop_nb`).

        Each step is the system of :func:`kinematics_ewald_exact`'s one-call branch, LAPACK
        dpotrf/dpotrs on it (:mod:`sdrepro.hydro.lapack_nb`, the routines scipy's wrappers
        call) and :func:`_ab4_finish_nb` (velocities, the AB4 combination, the wrap), with
        the history rotated and re-imaged in place: the same operations in the same order as
        the composed path (``integrator.step`` calling ``_evaluate``), so the trajectory is
        bitwise the same (tested), without its ~15 Python-level calls per step. ``state``
        carries the current far-field anchor; ``stops``: :func:`_ab4_loop_nb`'s. The counters
        (steps, evaluations, assemblies, force evaluations, floored pairs) grow by what the
        steps did. Returns ``(new state or None when no step was taken, status)``.
        """
        scene, cache = self.scene, self.cache
        r_inf = r_inf_for(scene, state, cache)
        params, box = cache.force_params, cache.box
        n = len(state.positions)
        rvv0, rhs0 = _kin_inf(cache, r_inf, n)
        if self._work is None:  # work arrays and the constant arguments, made once
            self._work = ((np.empty((3 * n, 3 * n), order="F"), np.empty(3 * n), np.empty((n, 2)),
                           np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 2))),
                          params.kernel_constants,
                          (float(scene.lubrication.gap_floor),) + tuple(kinematic_tables()) + (KK_TO_SD,),
                          float(scene.lubrication.cutoff))
        work, fc, tables, cutoff = self._work
        pos = np.array(state.positions, dtype=np.float64)  # fresh: the loop writes them in place
        hist = np.array(state.history.derivs[:3], dtype=np.float64)
        counts = np.zeros(3, np.int64)
        k, status, t = _ab4_loop_nb(pos, hist, float(state.strain), float(dt), int(max_steps), stops, counts,
                                    box.hx, box.hy, cutoff, fc, params.active, rvv0, rhs0, *work, *tables)
        if k == 0:
            return None, status
        cache.n_assemblies += int(counts[0])
        cache.n_force_evals += int(counts[1])
        cache.n_floored += int(counts[2])
        new = _evolve(state, positions=pos, strain=float(t), step=state.step + k,
                      history=History(dt, (hist[0], hist[1], hist[2])), dt=dt, dt_next=scene.integrator.dt,
                      n_evals=state.n_evals + k)
        return new, status

    def _ab4_run(self, target: float, t_sample: float, t_checkpoint: float, until: float, tol: float) -> int:
        """As many fast-path AB4 steps of :meth:`run` as come before its next stop, in compiled
        calls of :meth:`_ab4_steps` (``loop_max_steps`` each); returns how many (0: none, the
        caller takes :meth:`step`: a shortened step, the start-up, or a failing solve, which
        raises its diagnosis there). The stops are :meth:`run`'s: the step that lands on
        ``target`` (the strain snapped to it), a sample, checkpoint or the end; and the T_inv
        refresh of the far-field anchor, made here between calls as :meth:`step` makes it."""
        scene = self.scene
        dt_scene = scene.integrator.dt
        taken = 0
        while True:
            state = _with_anchor(scene, self.state)
            dt = state.dt_next if math.isfinite(state.dt_next) else dt_scene
            hist = state.history
            if not (hist.dt == dt and len(hist.derivs) >= 3):
                return taken
            stops = np.array([target, dt * (1 - 1e-9), tol, t_sample, float(t_sample <= until + tol),
                              t_checkpoint, until, state.far_strain, scene.far_field.t_inv * (1 - 1e-9)])
            # after a step of another size the next one restarts AB4 (hist.dt != dt): one step
            new, status = self._ab4_steps(state, dt, self.loop_max_steps if dt == dt_scene else 1, stops)
            if new is None:
                self.state = state
                return taken
            self.state = new
            taken += new.step - state.step
            if status != LOOP_DONE and status != LOOP_ANCHOR:
                return taken

    def _bs_steps(self, state: SDState, max_steps: int, stops: np.ndarray):
        """Up to ``max_steps`` adaptive steps in one numba call (:func:`_bs_loop_nb`), bitwise
        :meth:`step` with ``integrate.BogackiShampine`` (tested). ``state`` carries the current
        far-field anchor and an FSAL history; ``stops``: :func:`_bs_loop_nb`'s. The counters
        (steps, evaluations, rejections, forced steps, assemblies, force evaluations, floored
        pairs) grow by what the steps did. Returns ``(new state or None when no step was
        taken, status)``."""
        scene, cache = self.scene, self.cache
        r_inf = r_inf_for(scene, state, cache)
        params, box = cache.force_params, cache.box
        n = len(state.positions)
        rvv0, rhs0 = _kin_inf(cache, r_inf, n)
        if self._bs_work is None:  # work arrays and the constant arguments, made once
            integ = scene.integrator
            self._bs_work = ((np.empty((3 * n, 3 * n), order="F"), np.empty(3 * n))
                             + tuple(np.empty((n, 2)) for _ in range(7)),
                             params.kernel_constants,
                             (float(scene.lubrication.gap_floor),) + tuple(kinematic_tables()) + (KK_TO_SD,),
                             float(scene.lubrication.cutoff), _gap_watch_cutoff(box),
                             np.array([integ.atol, integ.dt_min, integ.dt_max, integ.gap_fraction, 0.0]))
        work, fc, tables, cutoff, gap_cut, ctrl = self._bs_work
        ctrl[4] = integrate.MAX_TRIES  # read at call time, as BogackiShampine.step reads it
        pos = np.array(state.positions, dtype=np.float64)  # fresh: the loop writes them in place
        hist = np.array(state.history.derivs[:1], dtype=np.float64)
        dt_try = state.dt_next if math.isfinite(state.dt_next) else scene.integrator.dt
        counts = np.zeros(6, np.int64)
        out = np.empty(2)
        k, status, t = _bs_loop_nb(pos, hist, float(state.strain), float(dt_try), int(max_steps), stops, ctrl,
                                   counts, out, box.hx, box.hy, gap_cut, cutoff, fc, params.active, rvv0, rhs0,
                                   *work, *tables)
        if k == 0:
            return None, status
        cache.n_assemblies += int(counts[0])
        cache.n_force_evals += int(counts[1])
        cache.n_floored += int(counts[2])
        h = float(out[0])
        new = _evolve(state, positions=pos, strain=float(t), step=state.step + k, history=History(h, (hist[0],)),
                      dt=h, dt_next=float(out[1]), n_evals=state.n_evals + int(counts[3]),
                      n_rejected=state.n_rejected + int(counts[4]), n_forced=state.n_forced + int(counts[5]))
        return new, status

    def _bs_run(self, target: float, t_sample: float, t_checkpoint: float, until: float, tol: float) -> int:
        """The adaptive steps of :meth:`run` up to its next stop, in compiled calls of
        :meth:`_bs_steps` (``loop_max_steps`` each, then Python looks in: Ctrl-C); the
        counterpart of :meth:`_ab4_run` (the same stops, the T_inv anchor refresh made here
        between calls). Returns how many steps it took (0: none; the caller takes
        :meth:`step`: the first step, which has no FSAL history, or a step the loop cannot
        finish, where the composed path raises its error)."""
        scene = self.scene
        taken = 0
        while True:
            state = _with_anchor(scene, self.state)
            if not state.history.derivs:
                return taken
            stops = np.array([target, tol, t_sample, float(t_sample <= until + tol), t_checkpoint, until,
                              state.far_strain, scene.far_field.t_inv * (1 - 1e-9)])
            new, status = self._bs_steps(state, self.loop_max_steps, stops)
            if new is None:  # self.state stays the last completed step, as the composed path leaves it
                return taken
            self.state = new
            taken += new.step - state.step
            if status != LOOP_DONE and status != LOOP_ANCHOR:
                return taken

    # -- pieces -------------------------------------------------------------

    def _rhs(self, state: SDState):
        scene, cache = self.scene, self.cache
        r_inf = r_inf_for(scene, state, cache)

        def f(t, x):
            return _evaluate(scene, x, t, cache, r_inf, False).U

        return f

    def _controls(self, state: SDState, x0):
        integ = self.scene.integrator
        if not self.integrator.adaptive:
            return {}
        i, j, dr0 = _near_pairs(self.scene, x0, state.strain, self.cache.box)
        frac = integ.gap_fraction
        r0 = np.hypot(dr0[:, 0], dr0[:, 1])
        h0 = r0 - 2.0
        allow = frac * np.maximum(h0, GAP_FLOOR)

        def gap_dt(x, v):
            if len(i) == 0:
                return math.inf
            return GAP_SAFETY * gap_dt_nb(x, v, i, j, dr0, r0, allow)

        # x-shift per unit strain of the image of j used by the pair (Lees–Edwards: the image
        # n cells up moves with u_inf + n h_y, so its offset grows by n h_y per unit strain)
        image_shift = dr0[:, 1] - (x0[j, 1] - x0[i, 1])

        def gap_ratio(xa, xb, dt):
            if len(i) == 0:
                return 0.0
            return gap_ratio_nb(xa, xb, dt, i, j, dr0, image_shift, h0, allow)

        out = dict(atol=integ.atol, dt_min=integ.dt_min, dt_max=integ.dt_max, gap_dt=gap_dt,
                   gap_ratio=gap_ratio)
        if self.integrator.name == "rosenbrock":
            def gap_err(xa, xb, dt):
                if len(i) == 0:
                    return 0.0
                base = dr0 - (x0[j] - x0[i])
                base[:, 0] += image_shift * dt
                da = base + (xa[j] - xa[i])
                db = base + (xb[j] - xb[i])
                ha = np.hypot(da[:, 0], da[:, 1])
                hb = np.hypot(db[:, 0], db[:, 1])
                return float(np.max(np.abs(ha - hb) / np.maximum(h0, GAP_FLOOR)))

            out["gap_err"] = gap_err
            out["gap_rtol"] = integrate.ROS2_GAP_RTOL  # read at call time (tunable)
            scene, cache = self.scene, self.cache
            r_inf = r_inf_for(scene, state, cache)
            out["jac_f"] = lambda t, x: _w_system(scene, x, t, cache, r_inf)
        return out

    def step(self, dt_cap: float = math.inf, f0=None) -> SDState:
        """Take one integrator step (no sampling); returns and stores the new state."""
        scene = self.scene
        state = _with_anchor(scene, self.state)
        if self._fast_ab4 and f0 is None:
            dt = state.dt_next if math.isfinite(state.dt_next) else scene.integrator.dt
            hist = state.history
            if dt_cap >= dt * (1 - 1e-9) and hist.dt == dt and len(hist.derivs) >= 3:
                new = self._ab4_fast(state, dt)
                if new is not None:
                    self.state = new
                    return new
        x0 = state.positions
        f = self._rhs(state)
        controls = self._controls(state, x0)
        dt = state.dt_next if math.isfinite(state.dt_next) else scene.integrator.dt
        if self.integrator.adaptive:
            controls["dt_cap"] = dt_cap
        elif dt_cap < dt * (1 - 1e-9):
            dt = dt_cap  # a shortened step (AB restarts its history)
        res = self.integrator.step(f, state.strain, x0, dt, state.history, f0=f0, **controls)
        x_new = res.x
        if not np.all(np.isfinite(x_new)):
            raise FloatingPointError(f"non-finite positions after the step at strain {state.strain}")
        box = self.cache.box  # box.wrap(x_new, res.t) without its argument checks (same kernel)
        wrapped = np.empty_like(x_new)
        wrap_nb(np.ascontiguousarray(x_new), box.hx, box.hy, offset_nb(float(res.t), box.hx, box.hy), wrapped)
        shift = wrapped[:, 1] - x_new[:, 1]
        hist = res.history
        if np.any(shift != 0.0):
            add = np.zeros_like(x_new)
            add[:, 0] = shift
            hist = hist.shifted(add)
        new = replace(state, positions=wrapped, strain=res.t, step=state.step + 1, history=hist,
                      dt=res.dt, dt_next=res.dt_next if self.integrator.adaptive else scene.integrator.dt,
                      n_evals=state.n_evals + res.n_evals, n_rejected=state.n_rejected + res.n_rejected,
                      n_forced=state.n_forced + res.n_forced)
        self.state = new
        return new

    def run(self, until_strain: float | None = None, observers: Iterable = (),
            checkpoint_cb: Callable[[SDState], None] | None = None,
            progress_cb: Callable[[RunInfo], None] | None = None) -> SDState:
        """Advance to ``until_strain`` (default ``scene.duration``), sampling and checkpointing on the way.

        Sampling strains are k * scene.sample_every (k = state.next_sample, ...):
        at each, kinematics with stresslets (if ``scene.stresslets``) are computed
        and every observer's ``sample(scene, state, kin)`` is called; the same
        velocities start the next step (no extra solve). ``checkpoint_cb(state)``
        is called at k * scene.checkpoint_every and at the end. Steps are
        shortened to land exactly on these strains (the adaptive scheme caps its
        step; AB4 restarts its history after a shortened step, so choose
        sample_every as a multiple of dt).
        """
        scene = self.scene
        until = _grid(float(scene.duration if until_strain is None else until_strain))
        observers = list(observers)
        se, ce = scene.sample_every, scene.checkpoint_every
        t_start = time.perf_counter()
        eta_last, gap_last = math.nan, math.nan
        tol = 1e-9 * max(scene.integrator.dt, 1e-12)
        last_ck = None
        while True:
            state = self.state
            f0 = None
            t_sample = _grid(state.next_sample * se)
            if state.strain >= t_sample - tol and t_sample <= until + tol:
                st = _with_anchor(scene, state)
                self.state = st
                kin = _evaluate(scene, st.positions, st.strain, self.cache, r_inf_for(scene, st, self.cache),
                                scene.stresslets)
                for ob in observers:
                    ob.sample(scene, st, kin)
                f0 = kin.U
                eta_last = kin.eta
                gap_last = _min_gap(scene, st.positions, st.strain)
                self.state = replace(st, next_sample=st.next_sample + 1)
                if progress_cb is not None:
                    progress_cb(RunInfo(st.strain, st.step, until, time.perf_counter() - t_start,
                                        eta_last, gap_last, st.dt))
            state = self.state
            t_ck = _grid(state.next_checkpoint * ce)
            if state.strain >= t_ck - tol:
                self.state = state = replace(state, next_checkpoint=state.next_checkpoint + 1)
                if checkpoint_cb is not None:
                    checkpoint_cb(state)
                    last_ck = state
            if state.strain >= until - tol:
                break
            targets = [until, _grid(state.next_sample * se), _grid(state.next_checkpoint * ce)]
            target = min(t for t in targets if t > state.strain + tol)
            if f0 is None and self._fast_ab4 and self._ab4_run(target, targets[1], targets[2], until, tol):
                continue  # the compiled loop took the steps up to the next stop
            # (the adaptive step takes f from its FSAL history, so a sample's f0 is not needed)
            if self._fast_bs and self._bs_run(target, targets[1], targets[2], until, tol):
                continue
            new = self.step(dt_cap=target - state.strain, f0=f0)
            if abs(new.strain - target) <= tol:
                self.state = replace(new, strain=float(target)) if new.strain != target else new
        if checkpoint_cb is not None and last_ck is not self.state:
            checkpoint_cb(self.state)
        return self.state


def _fast_ab4_eligible(scene, integrator, n: int, cache: EngineCache) -> bool:
    """Whether :meth:`Simulation.step` may take its AB4 fast path (``Simulation._ab4_fast``) and
    :meth:`Simulation.run` its compiled loop (``Simulation._ab4_run``):
    AB4, Ewald far field with exact lubrication, 1 < N < CELL_MIN_N (the one-call system of
    :func:`kinematics_ewald_exact`) and the forces' range inside the pair cutoff."""
    if not (isinstance(integrator, integrate.AdamsBashforth) and integrator.order == 4):
        return False
    return _one_call_system_eligible(scene, n, cache)


def _fast_bs_eligible(scene, integrator, n: int, cache: EngineCache) -> bool:
    """Whether :meth:`Simulation.run` may take its adaptive steps in the compiled loop
    (``Simulation._bs_run``): Bogacki–Shampine ("adaptive") on the scenes of
    :func:`_one_call_system_eligible`."""
    return isinstance(integrator, integrate.BogackiShampine) and _one_call_system_eligible(scene, n, cache)


def _one_call_system_eligible(scene, n: int, cache: EngineCache) -> bool:
    """Ewald far field with exact lubrication, 1 < N < CELL_MIN_N and the forces' range inside
    the pair cutoff: the scenes whose stepping system :func:`_kinematic_system_nb` makes in
    one call (the branch of :func:`kinematics_ewald_exact`), so a compiled step loop applies."""
    lub = scene.lubrication
    if scene.far_field is None or lub is None or lub.form != "exact" or not (1 < n < CELL_MIN_N):
        return False
    params, _ = _cached_params(scene, cache)
    return (not params.active) or lub.cutoff >= params.range_cutoff


def _evolve(state: SDState, **changes) -> SDState:
    """``dataclasses.replace(state, **changes)`` without re-running ``SDState.__init__`` (it
    only assigns the fields: no ``__post_init__``), ~10x cheaper; for the per-step state."""
    new = object.__new__(SDState)
    new.__dict__.update(state.__dict__)
    new.__dict__.update(changes)
    return new


def _grid(strain: float) -> float:
    """Canonical double of a scheduled strain (k * interval rounded to 12 decimals).

    So that 3 * 0.05 and 0.15 are the same target, and a run resumed at 0.15 takes
    bitwise the steps of an uninterrupted one.
    """
    return round(strain, 12)


def _min_gap(scene, positions, strain) -> float:
    n = len(positions)
    if n < 2:
        return math.inf
    i, j, dr = _near_pairs(scene, positions, strain)
    if len(i) == 0:
        return GAP_WATCH - 2.0
    return float(np.min(np.hypot(dr[:, 0], dr[:, 1])) - 2.0)
