"""Smoke and geometry tests of sdrepro.analysis.plots (Agg backend, no files)."""
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from sdrepro.analysis.microstructure import g_of_y  # noqa: E402
from sdrepro.analysis.plots import plot_configuration, plot_eta, plot_g_of_y  # noqa: E402
from sdrepro.analysis.trajectory import Trajectory  # noqa: E402


def test_configuration_replicated_with_sheared_images_and_shading():
    fig, ax = plt.subplots()
    pos = np.array([[1.0, 1.0], [5.0, 6.0]])
    patches = plot_configuration(ax, pos, (10.0, 10.0), offset=3.0, shaded={1})
    assert len(patches) == 9 * 2
    centres = np.array([p.center for p in patches])
    # image of particle 0 one cell up is shifted by (delta, hy)
    assert np.any(np.all(np.isclose(centres, [1.0 + 3.0, 11.0]), axis=1))
    black = [p for p in patches if p.get_facecolor()[:3] == (0.0, 0.0, 0.0)]
    assert len(black) == 9
    plt.close(fig)
    with pytest.raises(ValueError, match="replicate"):
        plot_configuration(ax, pos, (10.0, 10.0), 0.0, replicate=2)


def test_g_and_eta_panels_draw():
    rng = np.random.default_rng(60)
    tr = Trajectory.from_arrays(np.arange(3.0), rng.uniform(0, 10, (3, 9, 2)), (10.0, 10.0))
    fig, (a, b) = plt.subplots(1, 2)
    plot_g_of_y(a, g_of_y(tr, bin_width=0.5), label="random")
    t = np.linspace(0, 10, 11)
    plot_eta(b, t, 4 + t, onset=5.0)
    assert a.get_xlim()[1] == pytest.approx(5.0) and b.get_yscale() == "log"
    assert math.isclose(b.lines[-1].get_xdata()[0], 5.0)
    plt.close(fig)
