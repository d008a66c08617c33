"""Machine-independent cost counters of fixed short scenes, asserted exactly.

Wall times depend on the machine and its load; the number of integrator steps,
right-hand-side evaluations (resistance solves) and far-field builds of a fixed
scene do not. They are read from the engine's own counters: ``SDState.step``,
``SDState.n_evals``, ``SDState.n_rejected`` and ``EngineCache.n_far_builds``
(``sdrepro/engine.py``). A change of any of them is a change of the cost per
strain unit, to be explained in the commit that makes it.

* The ordered AB4 run's counts follow from the scheme itself (derived below,
  not copied from a run): a fixed step, three RK4 start-up steps
  (``integrate.AdamsBashforth``), the velocities of each sample reused as the
  next step's f(t, x), and one far-field build per T_inv.
* The adaptive disordered run's step and rejection counts depend on the
  error control, so they are pinned (measured with this engine; see the
  constants). What is derived: three evaluations per try of the
  Bogacki–Shampine 3(2) pair (FSAL), at least duration / dt_max steps, and
  one far-field build per T_inv. In a chaotic disordered run a different
  BLAS could move a last bit and flip one step's acceptance; the run is kept
  short (0.2 strain) so that this has not happened on the machines used.
"""
import math
from pathlib import Path

from sdrepro.engine import Simulation
from sdrepro.scene import load_scene

SCENES = Path(__file__).resolve().parents[1] / "scenes"


def _run(name, duration, **over):
    ov = {"duration": duration, "equilibration": 0.0, "sample_every": 0.1, "checkpoint_every": 100.0}
    ov.update(over)
    sc = load_scene(SCENES / f"{name}.toml", ov)
    sim = Simulation(sc)
    st = sim.run()
    return sc, sim, st


def test_ordered_ab4_counts_follow_from_the_scheme():
    duration = 0.5
    sc, sim, st = _run("ordered-n25", duration)
    dt, t_inv, every = sc.integrator.dt, sc.far_field.t_inv, sc.sample_every
    assert (dt, t_inv, every) == (1e-3, 0.1, 0.1)  # the scene's paper settings (section 3)
    steps = round(duration / dt)                   # fixed step, sampling strains are multiples of dt
    samples_before_steps = round(duration / every)  # samples at 0, 0.1, ..., 0.4 start a step
    startup = 3                                    # RK4 steps until AB4 has three past derivatives
    # RK4 start-up: 4 evaluations, AB4: 1; a step right after a sample reuses the sample's velocities
    evals = startup * 4 + (steps - startup) * 1 - samples_before_steps
    far_builds = round(duration / t_inv) + 1       # the anchor at 0, 0.1, ..., and at the last sample
    assert (st.step, st.n_evals, st.n_rejected, sim.cache.n_far_builds) == (steps, evals, 0, far_builds)
    assert st.strain == duration
    # per strain unit: 1000 steps, 1008 evaluations (1000 once the start-up is amortised), 10 far-field builds
    assert st.step / duration == 1000 and st.n_evals / duration == 1008


#: The adaptive hard-sphere run (scenes/hard-sphere-n25.toml, random start seed 1997) over
#: 0.2 strain: accepted steps and rejected tries with this engine (pinned, see the docstring;
#: measured at commit 1bdd7e0: 242 steps = 1210 per strain unit, 4 rejected tries, 738 evaluations).
HS_STEPS = 242
HS_REJECTED = 4


def test_adaptive_disordered_counts():
    duration = 0.2
    sc, sim, st = _run("hard-sphere-n25", duration)
    dt_max, t_inv = sc.integrator.dt_max, sc.far_field.t_inv
    # the step cap bounds the count from below; each try costs three evaluations (FSAL: the
    # first step's f(t, x) is the sample's velocities, later ones the last stage of the step before)
    assert st.step >= math.ceil(duration / dt_max - 1e-9)
    assert st.n_evals == 3 * (st.step + st.n_rejected)
    assert sim.cache.n_far_builds == round(duration / t_inv) + 1
    assert st.n_forced == 0
    assert (st.step, st.n_rejected) == (HS_STEPS, HS_REJECTED)
