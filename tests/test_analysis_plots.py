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


def test_plain_log_ticks_read_as_numbers():
    from sdrepro.analysis.plots import plain_log_ticks

    fig, ax = plt.subplots()
    ax.loglog([0.1, 1000.0], [3.0, 25.0])
    ax.set_ylim(3.0, 25.0)
    plain_log_ticks(ax)
    fig.canvas.draw()
    xlabels = {t.get_text() for t in ax.get_xticklabels() if t.get_text()}
    assert {"0.1", "1", "10", "100", "1000"} <= xlabels
    assert not any("10^" in s or "$" in s for s in xlabels)
    # the y axis spans less than a decade: 5 and 20 (minor ticks) are labelled too
    ylabels = {t.get_text() for t in ax.yaxis.get_ticklabels(minor=True) if t.get_text()}
    assert {"5", "20"} <= ylabels
    lin = plt.subplots()[1]
    lin.plot([0, 1], [0, 1])
    before = lin.xaxis.get_major_formatter()
    plain_log_ticks(lin)          # a linear axis is left alone
    assert lin.xaxis.get_major_formatter() is before
    with pytest.raises(ValueError, match="axis"):
        plain_log_ticks(ax, "z")
    plt.close("all")


def test_claim_bands_drawn_where_and_coloured_by_verdict():
    from matplotlib.colors import to_rgb

    from sdrepro.analysis.plots import VERDICT_COLORS, draw_claim_bands
    from sdrepro.validation import VerdictTable, judge, judge_all_in_band, load_claims, not_run

    claims = load_claims()
    t = VerdictTable("figure3")
    t.add(judge("V1_eta_0p1", 9.0, claims=claims, deviations={}))                       # pass
    t.add(judge_all_in_band("V6_eta_high", {"20": 11.0, "50": 18.0}, claims=claims,
                            deviations={}))                                               # miss
    t.add(judge("V4_critical_shear_rate_N25", 12.0, claims=claims, deviations={}))      # pass
    t.add(judge("V5_thickening_ratio", 9.5, claims=claims, deviations={}))              # miss
    t.add(not_run("V7_eta_hard_sphere", "no inf run", claims=claims))
    fig, ax = plt.subplots()
    ax.set_xscale("log")
    drawn = draw_claim_bands(ax, t, {"V1_eta_0p1": 0.1, "V6_eta_high": (20.0, 200.0),
                                     "V4_critical_shear_rate_N25": "x"})
    assert set(drawn) == {"V1_eta_0p1", "V6_eta_high", "V4_critical_shear_rate_N25", "_listed"}
    v6 = drawn["V6_eta_high"]
    assert (v6.get_x(), v6.get_y(), v6.get_x() + v6.get_width(), v6.get_y() + v6.get_height()) == \
        pytest.approx((20.0, 12.0, 200.0, 30.0))                  # the band of claims.toml over 20..200
    assert to_rgb(v6.get_facecolor()) == pytest.approx(to_rgb(VERDICT_COLORS["miss"]))
    v1 = drawn["V1_eta_0p1"]
    assert v1.get_x() == pytest.approx(0.1 / 1.25) and v1.get_height() == pytest.approx(7.0)
    assert to_rgb(v1.get_facecolor()) == pytest.approx(to_rgb(VERDICT_COLORS["pass"]))
    assert [ln.get_xdata()[0] for ln in ax.lines] == [12.0]       # V4's measured rate on its strip
    texts = [x.get_text() for x in ax.texts]
    assert "V6 miss" in texts and "V1 pass" in texts and "V4 pass" in texts
    listed = drawn["_listed"].get_text().splitlines()
    assert listed == ["V5 miss: 9.5 (band 3–8)", "V7 not run"]
    # the same from a verdicts.json dict
    ax2 = plt.subplots()[1]
    assert set(draw_claim_bands(ax2, t.as_dict(), {"V6_eta_high": (20.0, 200.0)})) == {"V6_eta_high", "_listed"}
    with pytest.raises(ValueError, match="x0 < x1"):
        draw_claim_bands(ax2, t, {"V6_eta_high": (200.0, 20.0)})
    plt.close("all")
