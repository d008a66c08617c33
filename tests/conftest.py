"""Test-session setup, shared scene factories and tolerance tiers.

Single-threaded BLAS, as `make test`, the CLI and the scripts use. It must be set
before numpy is imported: without it a plain ``pytest`` uses threaded BLAS in-process
while ``python -m sdrepro run`` subprocesses (SIGKILL/resume tests) run
single-threaded, and their bitwise comparisons differ by round-off.

Shared helpers (defined once here; a test module imports them with
``from conftest import make_scene, ROUNDOFF``: pytest puts ``tests/`` on the import
path for its rootdir conftest in its default "prepend" import mode). The package is
imported lazily inside the factories, so collecting a test that needs none of them
costs nothing:

* scenes and runs: :func:`make_scene`, :func:`pair_state`, :func:`run_scene`,
  :func:`dense_hard_sphere_scene`;
* engine stand-ins: :class:`FakeState` / :class:`FakeKin` (what observers read),
  :class:`StubEngine` with the ``stub`` fixture (the run driver on a deterministic
  affine-shear engine), :class:`interrupt_after_checkpoints` (Ctrl-C after the n-th
  checkpoint);
* independent geometry: :func:`le_wrap` (the Lees-Edwards wrap), :func:`traceless_basis5`.

Tolerance tiers — pick the tier by *why* two numbers should agree, and say so:

* :data:`IDENTITY` (1e-14): an algebraic identity evaluated in floating point (an
  isolated sphere's mobility, a symmetry of one matrix);
* :data:`ROUNDOFF` (1e-12): the same quantity by two routes of different summation
  order or factorisation (dense vs sparse assembly, Cholesky vs LU);
* :data:`CONVERGED` (1e-9): a converged series or sum against an independent
  converged one (bispherical series, Ewald sums at two splitting parameters);
* :func:`printed_tolerance`: a published table, to half a unit of its last printed
  digit (or a relative floor, whichever is larger).
"""
import dataclasses
import math
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402 - after the thread settings
import pytest  # noqa: E402

#: Algebraic identity evaluated in floating point (relative).
IDENTITY = 1e-14
#: Same quantity by two floating-point routes (relative).
ROUNDOFF = 1e-12
#: Converged series or sum against an independent converged one (relative).
CONVERGED = 1e-9


def printed_tolerance(text: str, rel_floor: float = 0.0) -> float:
    """Absolute tolerance for comparing with a value printed as ``text`` in a published table.

    Half a unit of the last printed digit, or ``rel_floor`` times the value if that is
    larger (e.g. ``printed_tolerance("0.250598") == 5e-7``).
    """
    value = float(text)
    mantissa = text.lower().split("e")[0]
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    exponent = int(text.lower().split("e")[1]) if "e" in text.lower() else 0
    return max(rel_floor * abs(value), 0.5 * 10.0 ** (exponent - decimals))


# ---------------------------------------------------------------------------
# Scene factories (the engine's and the integrators' tests)
# ---------------------------------------------------------------------------

def make_scene(n=2, phi=0.02, init=None, seed=None, far=False, lub="lubrication", cutoff=2.1,
               gdot_star=math.inf, elec=False, overlap=False, integ="adaptive", dt=1e-3,
               dt_min=1e-10, dt_max=0.05, atol=1e-6, gap_fraction=None, duration=1.0, sample=0.1,
               stresslets=True, checkpoint=10.0, t_inv=0.1, name="test", **kw):
    """A small :class:`sdrepro.scene.Scene` with every effect switched by a keyword.

    Defaults: two spheres at φ_a = 0.02, no far field, near-field lubrication with a
    2.1 a cutoff, no forces, the adaptive integrator. ``init=None`` places a square
    lattice when ``n`` is a square, else a random start with seed 0 (pair tests
    overwrite the positions). ``gap_fraction=None`` keeps the scene's default.
    Remaining keywords go to :class:`~sdrepro.scene.Scene`.
    """
    from sdrepro.scene import (Electrostatic, FarField, Flow, Integrator, Lubrication,
                               OverlapRepulsion, Particles, Scene)

    if init is None:
        init, seed = ("lattice", None) if math.isqrt(n) ** 2 == n else ("random", 0)
    controls = dict(name=integ, dt=dt, dt_min=dt_min, dt_max=dt_max, atol=atol)
    if gap_fraction is not None:
        controls["gap_fraction"] = gap_fraction
    return Scene(
        name=name,
        particles=Particles(n=n, phi_a=phi, init=init, seed=seed),
        flow=Flow(gdot_star=gdot_star),
        far_field=FarField(t_inv=t_inv) if far else None,
        lubrication=Lubrication(form=lub, cutoff=cutoff) if lub else None,
        electrostatic=Electrostatic() if elec else None,
        overlap_repulsion=OverlapRepulsion() if overlap else None,
        stresslets=stresslets,
        integrator=Integrator(**controls),
        duration=duration, sample_every=sample, checkpoint_every=checkpoint,
        observers=("viscosity", "gaps", "steps") if stresslets else ("gaps", "steps"),
        **kw,
    )


def pair_state(scene, gap, axis=(1.0, -1.0)):
    """The scene's initial state with two spheres at surface gap ``gap`` about the cell centre along ``axis``."""
    from dataclasses import replace

    import numpy as np

    from sdrepro.engine import initial_state

    h = scene.box.hx
    c = np.array([h / 2, h / 2])
    d = np.asarray(axis, float) / np.linalg.norm(axis)
    x = np.array([c - d * (1 + gap / 2), c + d * (1 + gap / 2)])
    return replace(initial_state(scene), positions=x)


def run_scene(scene, state=None, until=None, integrator=None):
    """Run ``scene`` (from ``state``, to ``until``); returns ``(simulation, {observer name: observer})``.

    ``integrator`` overrides the scene's integrator name (e.g. ``"rosenbrock"``).
    """
    from sdrepro.engine import Simulation
    from sdrepro.observers import build_observers

    sim = Simulation(scene, state) if integrator is None else Simulation(scene, state, integrator=integrator)
    obs = build_observers(scene.observers)
    sim.run(until, observers=obs)
    return sim, {o.name: o for o in obs}


def dense_hard_sphere_scene(n, cutoff, duration):
    """``scenes/hard-sphere-n25.toml`` (φ_a = 0.74, γ̇* = ∞, overlap repulsion, Ewald + exact lubrication) resized."""
    from pathlib import Path

    from sdrepro.scene import load_scene

    path = Path(__file__).resolve().parents[1] / "scenes" / "hard-sphere-n25.toml"
    return load_scene(path, {"particles.n": n, "duration": duration, "equilibration": 0.0,
                             "sample_every": 0.01, "effects.lubrication.cutoff": cutoff})


# ---------------------------------------------------------------------------
# Lees-Edwards wrap written independently of sdrepro.box (analysis tests)
# ---------------------------------------------------------------------------

def le_wrap(true_pos, strain, hx, hy):
    """Wrap unwrapped trajectories ``(T, N, 2)`` into the sheared cell, one strain per frame.

    Written here, not taken from :mod:`sdrepro.box`, so that the analysis tests feed
    the package positions wrapped by an independent rule: a particle that is
    ``n`` cells up is moved down by ``n h_y`` and back by ``n γ h_y`` in x
    (docs/theory.md §6), then x is wrapped into ``[0, h_x)``.
    """
    import numpy as np

    out = np.array(true_pos, dtype=float)
    n_up = np.floor(out[..., 1] / hy)
    out[..., 1] -= n_up * hy
    out[..., 0] -= n_up * (np.asarray(strain)[:, None] * hy)
    out[..., 0] -= hx * np.floor(out[..., 0] / hx)
    return out


# ---------------------------------------------------------------------------
# Stand-ins for the engine's state and kinematics (observer and run-driver tests)
# ---------------------------------------------------------------------------

@dataclasses.dataclass(frozen=True)
class FakeState:
    """The fields of ``sdrepro.engine.State`` an observer reads: positions (N, 2) [a], strain, step, dt."""

    positions: "np.ndarray"
    strain: float = 0.0
    step: int = 0
    dt: "float | None" = None


@dataclasses.dataclass(frozen=True)
class FakeKin:
    """The fields of ``sdrepro.engine.Kinematics`` the observers read: U, omega, the parts of eq. (7)."""

    U: "np.ndarray"
    omega: "np.ndarray"
    eta_hydro: float = 0.0
    eta_interparticle: float = 0.0


# ---------------------------------------------------------------------------
# A deterministic stand-in engine (interface of sdrepro.engine), routed in through
# sdrepro.driver._engine_module by the `stub` fixture (run-store and script tests)
# ---------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class StubState:
    positions: np.ndarray
    strain: float = 0.0
    step: int = 0
    next_sample: int = 0
    dt: float = math.nan


class StubEngine:
    """Moves particles affinely with the shear; eta depends on strain and positions."""

    calls = 0  # Simulation.run calls (counts computation)

    @staticmethod
    def initial_state(scene, rng):
        from sdrepro import io as sio

        n = scene.particles.n
        if scene.particles.init == "run":
            x = sio.load_final_positions(scene.particles.path, n)
            t0 = sio.load_final_strain(scene.particles.path) % 1.0
            return StubState(positions=x, strain=t0)
        m = math.isqrt(n)
        s = scene.cell_size / m
        g = (np.arange(m) + 0.5) * s
        xx, yy = np.meshgrid(g, g)
        x = np.column_stack([xx.ravel(), yy.ravel()])
        if scene.particles.init == "random":
            x[:, 0] += rng.uniform(-0.02, 0.02, n)  # rows stay rows: no overlap under shear
        return StubState(positions=x)

    class Simulation:
        def __init__(self, scene, state, solver="direct"):
            self.scene, self.state = scene, state

        def run(self, until_strain, observers=(), checkpoint_cb=None, progress_cb=None):
            StubEngine.calls += 1
            se = self.scene.sample_every
            tol = 1e-9
            while True:
                st = self.state
                t_sample = st.next_sample * se
                if st.strain >= t_sample - tol and t_sample <= until_strain + tol:
                    u = np.column_stack([st.positions[:, 1], 0.01 * np.sin(st.positions[:, 0])])
                    wobble = float(np.mean(np.cos(st.positions[:, 0])))
                    eta = 4.0 + 0.1 * math.sin(st.strain) + 0.01 * wobble
                    kin = FakeKin(u, np.full(len(u), -0.5), eta - 1.0, 0.0)
                    for ob in observers:
                        ob.sample(self.scene, st, kin)
                    self.state = st = dataclasses.replace(st, next_sample=st.next_sample + 1)
                if st.strain >= until_strain - tol:
                    return self.state
                target = min(until_strain, st.next_sample * se)
                dt = target - st.strain
                x = st.positions.copy()
                x[:, 0] += dt * x[:, 1]
                x = self.scene.box.wrap(x, target)
                self.state = dataclasses.replace(st, positions=x, strain=float(target),
                                                 step=st.step + 1, dt=dt)


@pytest.fixture
def stub(monkeypatch):
    """The run driver runs :class:`StubEngine` (fast, deterministic; works with NUMBA_DISABLE_JIT=1)."""
    from sdrepro import driver
    from sdrepro import io as sio

    trusted = sio.TRUSTED_MODULES + (StubState.__module__.split(".")[0],)
    monkeypatch.setattr(driver, "_engine_module", lambda: StubEngine)
    monkeypatch.setattr(sio, "TRUSTED_MODULES", trusted)
    StubEngine.calls = 0
    return StubEngine


class interrupt_after_checkpoints:
    """Ctrl-C in a run right after its ``n``-th checkpoint (of runs in a folder named ``only``).

    A context manager: ``with interrupt_after_checkpoints(3): ...`` patches
    :meth:`sdrepro.driver.RunDriver.save_checkpoint` to save and then raise
    ``KeyboardInterrupt`` once, and restores it on exit.
    """

    def __init__(self, n: int, only: str | None = None):
        self.n, self.only, self.count = n, only, 0

    def __enter__(self):
        from sdrepro import driver

        self._real = real = driver.RunDriver.save_checkpoint
        outer = self

        def flaky(drv):
            real(drv)
            if outer.only is None or drv.out.name == outer.only:
                outer.count += 1
                if outer.count == outer.n:
                    raise KeyboardInterrupt

        driver.RunDriver.save_checkpoint = flaky
        return self

    def __exit__(self, *exc):
        from sdrepro import driver

        driver.RunDriver.save_checkpoint = self._real
        return False


# ---------------------------------------------------------------------------
# The orthonormal symmetric traceless basis (far-field and pair-block tests)
# ---------------------------------------------------------------------------

def traceless_basis5():
    """Orthonormal symmetric traceless basis e1..e5 of 3x3 tensors, (5, 3, 3) (docs/theory.md §1.6).

    e1 = (xx - yy)/sqrt2, e2 = (xy + yx)/sqrt2, e3 = (xx + yy - 2 zz)/sqrt6,
    e4 = (xz + zx)/sqrt2, e5 = (yz + zy)/sqrt2; written here, not taken from the package.
    """
    e = np.zeros((5, 3, 3))
    s2, s6 = math.sqrt(2.0), math.sqrt(6.0)
    e[0, 0, 0], e[0, 1, 1] = 1 / s2, -1 / s2
    e[1, 0, 1] = e[1, 1, 0] = 1 / s2
    e[2, 0, 0] = e[2, 1, 1] = 1 / s6
    e[2, 2, 2] = -2 / s6
    e[3, 0, 2] = e[3, 2, 0] = 1 / s2
    e[4, 1, 2] = e[4, 2, 1] = 1 / s2
    return e


class SampleRecord:
    """An observer that keeps (strain, step, positions, U, eta) of every sample (the step-loop
    tests compare the compiled loops' samples with the composed path's, bitwise)."""

    def __init__(self):
        self.rows = []

    def sample(self, scene, state, kin):
        self.rows.append((state.strain, state.step, state.positions.copy(), kin.U.copy(), kin.eta))


def run_fingerprint(sim):
    """Everything a bitwise-equal continuation must share: the state, its counters, the cache's."""
    st, c = sim.state, sim.cache
    return dict(positions=st.positions, strain=st.strain, step=st.step, dt=st.dt, dt_next=st.dt_next,
                hist_dt=st.history.dt, history=np.stack(st.history.derivs), n_evals=st.n_evals,
                n_rejected=st.n_rejected, n_forced=st.n_forced, next_sample=st.next_sample,
                next_checkpoint=st.next_checkpoint, far_positions=st.far_positions, far_strain=st.far_strain,
                counters=(c.n_assemblies, c.n_force_evals, c.n_floored, c.n_far_builds, c.n_stresslets))


def assert_same_run(a, b):
    """Two :func:`run_fingerprint` dicts equal, arrays bitwise."""
    assert a.keys() == b.keys()
    for k in a:
        if isinstance(a[k], np.ndarray):
            assert a[k].shape == b[k].shape and np.array_equal(a[k], b[k]), k
        else:
            assert a[k] == b[k], k
