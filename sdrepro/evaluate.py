"""Claim evaluators: measured values -> verdicts, one function per claim group.

Each ``evaluate_<group>`` takes what a reproduction script has (trajectories,
eta series, Delta y_D series, time averages), computes the claim's value with
the analysis functions of this package, and returns
:class:`sdrepro.validation.Verdict` objects made by
:func:`sdrepro.validation.judge`; scripts put them in a ``VerdictTable``.
Claims whose inputs are not given are left out (no verdict), so a script can
evaluate what it has run. Where a claim compares several values against one
band (e.g. O1 at four shear rates) the value is a mapping and the verdict
passes only if every value is in the band (checked with
:func:`sdrepro.validation.in_band`).

Every rule parameter (psi thresholds, fit floors, growth decades, g(y) bins, the
critical-rate rule, ...) comes from ``reference_data/rules.toml`` through
:func:`sdrepro.validation.load_rules`; the defaults of these functions are the
values the reproductions use. Claims that assert a structure (growth, saturation,
a transition, layers, clusters, a spectral peak, thinning) miss on noise alone
(tests/test_evaluate.py, "noise alone misses"): D3 and D4 judge only runs that grew
by D1's criterion, V8 asks each step to exceed ``v8_min_step_sigma`` standard
errors, F1 a pronounced maximum (the F2 background floor), G2 a layered 10 s^-1
reference, G4 anisotropic orientations.

Which function computes each claim (see the individual docstrings for rules):

=====================  ======================================================
V1-V8                  :func:`evaluate_viscosity` on the rows of
                       :func:`sdrepro.protocols.sequential.analyse_run`
G1                     :func:`microstructure.between_layer_fraction` at 10 s^-1
G2                     the same at 15 and inf, :func:`microstructure.l1_distance`
G3                     between-layer fractions 10 < 12 < 15 and
                       :func:`microstructure.order_intermittency` at 12
G4                     :func:`microstructure.orientation_histogram` of
                       :func:`microstructure.near_contact_angles` around the
                       eta maximum at 15 s^-1, anisotropic by
                       :func:`rayleigh_axial_p`
O1-O6                  :func:`onset.detect_onset`, :func:`onset.ordered_mean_before`
O7                     :func:`onset.ends_ordered`
O8                     :func:`doublets.find_doublets`, :func:`doublets.rotation_strain`
D1, D2, D3, D4         :func:`growth.growth_window`, :func:`growth.rates_increasing`,
                       :func:`growth.saturation`, :func:`growth.relative_difference`
F1, F2, F3             :func:`fourier.window_spectra`, :func:`fourier.dominant_frequency`,
                       :func:`fourier.growing_peaks`, :func:`fourier.growth_at`
Z1, Z2                 time averages (:func:`timeseries.time_average`) in band;
                       :func:`evaluate_size_study` on the rows of figure 14
Z3                     :func:`critical_shear_rate`
Z4                     run outcomes (disordered or not) from the four history runs
Z5                     :func:`growth.growth_window` on Delta y_D for every N
=====================  ======================================================
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from sdrepro.analysis import doublets as _doub
from sdrepro.analysis import fourier as _four
from sdrepro.analysis import growth as _grow
from sdrepro.analysis import microstructure as _micro
from sdrepro.analysis import onset as _onset
from sdrepro.analysis.trajectory import Trajectory
from sdrepro.validation import (Verdict, in_band, judge, judge_all_in_band, load_claims,
                                load_rules, not_run)

__all__ = [
    "MIN_GROWTH_DECADES",
    "rayleigh_axial_p",
    "critical_shear_rate",
    "critical_rate",
    "evaluate_viscosity",
    "evaluate_size_study",
    "evaluate_microstructure",
    "evaluate_onset",
    "evaluate_doublets",
    "evaluate_fourier",
    "evaluate_system_size",
    "evaluate_doublet_rotation",
    "evaluate_growth",
    "evaluate_doublets_all_n",
]

#: The ``[evaluators]`` table of ``rules.toml`` (:func:`sdrepro.validation.load_rules`).
_RULES = load_rules()["evaluators"]


def _rule(name: str):
    return _RULES[name].value


#: Least growth of Delta y_D over the fitted window for claims D1 and Z5
#: [decades] (``[evaluators.min_growth_decades]``): an exponential fit over less
#: than a factor 10 is not taken as evidence of exponential growth.
MIN_GROWTH_DECADES = float(_rule("min_growth_decades"))

def _onset_rule(name: str):
    """A value of ``reference_data/rules.toml`` ``[onset]`` (its unit, meaning, source there)."""
    return load_rules()["onset"][name].value


#: The onset rule, the doublet rule and the doublet search window of the onset claims
#: (rules.toml ``[onset]``): the defaults of the evaluators below.
ONSET_CRITERION = _onset.OnsetCriterion(*(float(_onset_rule(k)) for k in (
    "onset_high_factor", "onset_low_factor", "onset_min_duration", "onset_reference_duration")))
DOUBLET_CRITERION = _doub.DoubletCriterion(*(float(_onset_rule(k)) for k in (
    "doublet_neighbour_cutoff", "doublet_max_layer_dy", "doublet_break_distance",
    "doublet_min_rotation_deg")))
DOUBLET_WINDOW = tuple(float(x) for x in _onset_rule("doublet_window"))

INF = math.inf


def _claims(claims):
    return load_claims() if claims is None else claims


def _all_in_band(values: Mapping, band) -> bool:
    return bool(values) and all(in_band(float(v), band) for v in values.values())


def critical_shear_rate(disorders: Mapping[float, bool],
                        ordered: Mapping[float, bool] | None = None) -> float:
    """Critical shear rate of the order-disorder transition (V4, Z3) [s^-1]; inf if none.

    Rule: the lowest simulated rate whose run disorders while the next lower
    simulated rate's run stayed ordered, i.e. the first order-to-disorder
    transition met on increasing the shear rate along the sequential protocol
    (section 3.1: "For gdot > 10 s^-1, the suspension exhibited varying
    degrees of disorder"; the shear thickening "is associated with an
    order-disorder transition"). Disorder at the lowest rates, below any
    ordered run (the partially ordered 0.1 s^-1 run from the random start, in
    the shear-thinning regime), is not that transition; see
    :func:`lowest_disordering_rate` for the literal reading.

    ``ordered`` (rate -> the run kept its layers): what "stayed ordered" means for
    the lower rate; by default "did not disorder", which also counts a random
    start that never ordered (excluded from ``disorders``) as ordered -- pass it
    where such runs occur (N = 81's 0.1 s^-1 run is one).
    """
    rates = sorted(disorders)
    for lo, hi in zip(rates, rates[1:]):
        kept = ordered[lo] if ordered is not None and lo in ordered else not disorders[lo]
        if disorders[hi] and kept:
            return float(hi)
    return INF


def lowest_disordering_rate(disorders: Mapping[float, bool]) -> float:
    """Lowest simulated shear rate whose run disorders at all [s^-1]; inf if none."""
    rates = sorted(g for g, d in disorders.items() if d)
    return float(rates[0]) if rates else INF


#: The readings of "critical shear rate" ``[evaluators.critical_rate_rule]`` may name.
CRITICAL_RATE_RULES = {"first_order_to_disorder": "critical_shear_rate",
                       "lowest_disordering_rate": "lowest_disordering_rate"}


def critical_rate(disorders: Mapping[float, bool],
                  ordered: Mapping[float, bool] | None = None) -> float:
    """The critical shear rate [s^-1] by the rule ``[evaluators.critical_rate_rule]``
    (V4, Z3): :func:`critical_shear_rate` or :func:`lowest_disordering_rate`."""
    name = _rule("critical_rate_rule")
    if name == "first_order_to_disorder":
        return critical_shear_rate(disorders, ordered)
    if name == "lowest_disordering_rate":
        return lowest_disordering_rate(disorders)
    raise ValueError(f"rules.toml [evaluators.critical_rate_rule]: unknown rule {name!r}; "
                     f"choose one of {', '.join(CRITICAL_RATE_RULES)}")


def _disorder_rule_text() -> str:
    return (f"a run disorders when psi < {float(_rule('psi_disordered')):g} for >= "
            f"{float(_rule('min_disordered_strain')):g} strain ending after T_e; random starts "
            f"that never order excluded")


# ---------------------------------------------------------------- viscosity (figure 3)
def evaluate_viscosity(rows: Mapping[float, Mapping], *, claims=None,
                       deviations=None) -> tuple[list[Verdict], list[str]]:
    """Claims V1-V8 from the sequential protocol's per-rate rows (figure 3).

    Args:
        rows: shear rate [s^-1] (inf = hard spheres) -> a row of
            :func:`sdrepro.protocols.sequential.analyse_run` (``eta_mean``,
            ``disordered``, ``ordered`` are used).

    Returns:
        (verdicts in claim order, ids of the claims whose rates were not run); a claim
        without its rates is a :func:`sdrepro.validation.not_run` verdict.
    """
    claims = _claims(claims)
    eta = {g: r["eta_mean"] for g, r in rows.items()}
    out: list[Verdict] = []
    missing: list[str] = []

    def have(*gs):
        return all(g in eta for g in gs)

    def skip(cid, need):
        missing.append(cid)
        out.append(not_run(cid, f"needs {need}, not in this run set", claims=claims))

    kw = dict(claims=claims, deviations=deviations)
    if have(0.1):
        out.append(judge("V1_eta_0p1", eta[0.1], reason="eta-bar at 0.1 s^-1", **kw))
    else:
        skip("V1_eta_0p1", "0.1 s^-1")
    if have(1.0):
        out.append(judge("V2_eta_1", eta[1.0], reason="eta-bar at 1 s^-1", **kw))
    else:
        skip("V2_eta_1", "1 s^-1")
    plateau = {g: v for g, v in eta.items() if 1.0 <= g <= 10.0}
    if plateau:
        out.append(judge_all_in_band("V3_eta_plateau", plateau,
                                     reason="every rate in [1, 10] s^-1", **kw))
    else:
        skip("V3_eta_plateau", "a rate in [1, 10] s^-1")
    dis = {g: r["disordered"] for g, r in rows.items() if g != INF}
    kept = {g: r["ordered"] for g, r in rows.items() if g != INF}
    if dis:
        out.append(judge("V4_critical_shear_rate_N25", critical_rate(dis, kept),
                         reason="first order-to-disorder transition on increasing gdot (lowest "
                                "disordering rate above one that kept its layers; "
                                + _disorder_rule_text() + "); disordered: "
                                + ", ".join(f"{g:g}" for g, d in sorted(dis.items()) if d)
                                + f"; lowest disordering rate at all: "
                                  f"{lowest_disordering_rate(dis):g}", **kw))
    else:
        skip("V4_critical_shear_rate_N25", "finite shear rates")
    if have(10.0, 20.0):
        out.append(judge("V5_thickening_ratio", eta[20.0] / eta[10.0],
                         reason="eta-bar(20) / eta-bar(10)", **kw))
    else:
        skip("V5_thickening_ratio", "10 and 20 s^-1")
    high = {g: v for g, v in eta.items() if 20.0 <= g <= 200.0}
    if high:
        out.append(judge_all_in_band("V6_eta_high", high, reason="every rate in [20, 200] s^-1",
                                     **kw))
    else:
        skip("V6_eta_high", "a rate in [20, 200] s^-1")
    if INF in eta and high:
        out.append(judge("V7_eta_hard_sphere", eta[INF] / float(np.mean(list(high.values()))),
                         reason="eta-bar(inf) / mean eta-bar over 20..200 s^-1", **kw))
    else:
        skip("V7_eta_hard_sphere", "gdot* = inf and a rate in [20, 200] s^-1")
    thin = [(g, v) for g, v in sorted(eta.items()) if 0.1 <= g <= 1.0]
    if len(thin) >= 2:
        n_sig = float(_rule("v8_min_step_sigma"))
        err = {g: rows[g].get("eta_err") for g, _ in thin}
        if any(e is None or not math.isfinite(float(e)) for e in err.values()):
            raise ValueError("rows: V8 needs 'eta_err' (the standard error of eta-bar, "
                             "sdrepro.protocols.sequential.analyse_run) for every rate in "
                             f"[0.1, 1] s^-1; got {err}")
        steps = [(a, b) for a, b in zip(thin, thin[1:])]
        ok = all(vb < va - n_sig * math.hypot(float(err[ga]), float(err[gb]))
                 for (ga, va), (gb, vb) in steps)
        out.append(judge("V8_shear_thinning", {f"{g:g}": v for g, v in thin}, passed=ok,
                         reason=f"eta-bar decreasing over 0.1..1 s^-1, every step by more than "
                                f"{n_sig:g} combined standard errors (eta_err: "
                                + ", ".join(f"{g:g}: {float(e):.2g}" for g, e in err.items())
                                + ")", **kw))
    else:
        skip("V8_shear_thinning", "two rates in [0.1, 1] s^-1")
    return out, missing


# ---------------------------------------------------------------- microstructure
def rayleigh_axial_p(alignment: float, n: int) -> float:
    """Probability that ``n`` isotropic axial angles have a mean resultant length of the
    doubled angles of at least ``alignment`` (Rayleigh test, large-n form ``exp(-n R^2)``;
    Mardia & Jupp, Directional Statistics, 2000, section 6.3.1); 1 when ``n = 0``.

    G4's guard against isotropic orientations: a uniform angle's histogram peak and axial
    mean fall within 22.5 degrees of any axis with probability 1/4 each."""
    if n <= 0 or not math.isfinite(alignment):
        return 1.0
    return float(math.exp(-n * alignment * alignment))


def g4_orientation(tr, half_window: float | None = None):
    """G4's sample (claim G4, paper section 3.1, figure 5b): the near-contact pair
    orientations of ``tr`` (a :class:`Trajectory` with ``eta``) within ``half_window``
    strain units of its eta maximum (default ``[evaluators.g4_half_window]``).

    Returns ``(k, half_window, orientation)``: the index of the eta maximum, the half
    window used [strain] and the
    :func:`sdrepro.analysis.microstructure.orientation_histogram` of those samples.
    """
    half = float(_rule("g4_half_window")) if half_window is None else float(half_window)
    k = int(np.argmax(tr.eta))
    idx = tr.index_range(tr.t[k] - half, tr.t[k] + half)
    return k, half, _micro.orientation_histogram(_micro.near_contact_angles(tr, idx))


def evaluate_microstructure(trajectories: Mapping, *, layer_spacing: float, n_layers: int,
                            windows: Mapping | None = None, bin_width: float | None = None,
                            g4_half_window: float | None = None, claims=None,
                            deviations=None) -> list[Verdict]:
    """Claims G1-G4 from trajectories keyed by shear rate (10, 12, 15, math.inf).

    Args:
        trajectories: shear rate [s^-1] -> :class:`Trajectory` (inf = hard spheres).
        layer_spacing: layer spacing [a] (R0 for N = 25).
        n_layers: layers in the cell (5 for N = 25).
        windows: shear rate -> (t_e, t_s) averaging interval; default whole run.
        bin_width: g(y) bin width [a]; default ``[evaluators.g_bin_width]``.
        g4_half_window: G4 uses the samples within this many strain units of
            the eta maximum at 15 s^-1 (the paper's figure 5b is the
            configuration at that maximum; a short window adds statistics);
            default ``[evaluators.g4_half_window]``.

    The between-layer half-width (G1-G3), G2's fraction floor, G3's psi thresholds
    and G4's angular tolerance and anisotropy level (``g4_rayleigh_p``) are
    ``rules.toml [evaluators]`` entries. G2 also needs the 10 s^-1 reference layered
    (G1's band); noise alone (uniform random positions) misses G1-G4.
    """
    claims = _claims(claims)
    windows = windows or {}
    bin_width = float(_rule("g_bin_width")) if bin_width is None else bin_width
    g4_half_window = float(_rule("g4_half_window")) if g4_half_window is None else g4_half_window
    half_width = float(_rule("g1_peak_half_width"))
    min_frac = float(_rule("g2_min_fraction"))
    tol_deg = float(_rule("g4_tolerance_deg"))
    frac, gy = {}, {}
    y_max = min(tr.hy for tr in trajectories.values()) / 2.0
    for key, tr in trajectories.items():
        idx = tr.index_range(*windows.get(key, (None, None)))
        frac[key] = _micro.layer_fraction(tr, layer_spacing, idx, half_width=half_width)
        gy[key] = _micro.g_of_y(tr, idx, bin_width=bin_width, y_max=y_max)
    out = []
    if 10.0 in frac:
        out.append(judge("G1_layers_at_10", frac[10.0], claims=claims, deviations=deviations,
                         reason=f"between-layer fraction of g(y), |y - k R0| > {half_width:g}"))
    if all(k in frac for k in (10.0, 15.0, INF)):
        l1_inf = _micro.l1_distance(gy[15.0], gy[INF])
        l1_10 = _micro.l1_distance(gy[15.0], gy[10.0])
        g1_band = claims["G1_layers_at_10"].band
        layered_10 = in_band(frac[10.0], g1_band)
        ok = (layered_10 and frac[15.0] > min_frac and frac[INF] > min_frac
              and l1_inf < l1_10)
        out.append(judge("G2_disordered_at_15",
                         {"fraction_15": frac[15.0], "fraction_inf": frac[INF],
                          "fraction_10": frac[10.0], "L1_15_inf": l1_inf, "L1_15_10": l1_10},
                         passed=ok, claims=claims, deviations=deviations,
                         reason=f"needs fractions > {min_frac:.2f}, L1(15, inf) < L1(15, 10) and "
                                f"the 10 s^-1 reference layered (its fraction in G1's band "
                                f"{g1_band}: the peaks at 15 are 'smaller and broader' than "
                                f"layers only where there are layers)"))
    if all(k in frac for k in (10.0, 12.0, 15.0)):
        tr = trajectories[12.0]
        inter = _micro.order_intermittency(tr, n_layers, psi_ordered=float(_rule("psi_ordered")),
                                           psi_disordered=float(_rule("psi_disordered")),
                                           min_duration=float(_rule("min_disordered_strain")))
        ok = frac[10.0] < frac[12.0] < frac[15.0] and inter.alternates
        out.append(judge("G3_intermittent_at_12",
                         {"fraction_10": frac[10.0], "fraction_12": frac[12.0], "fraction_15": frac[15.0],
                          "alternates": inter.alternates, "intervals": inter.intervals},
                         passed=ok, claims=claims, deviations=deviations,
                         reason="needs fraction 10 < 12 < 15 and at least one return to order "
                                "(layer order parameter psi); intervals between ordered periods reported"))
    if 15.0 in trajectories and trajectories[15.0].eta is not None:
        tr = trajectories[15.0]
        k, _, ori = g4_orientation(tr, g4_half_window)
        p_max = float(_rule("g4_rayleigh_p"))
        p_iso = rayleigh_axial_p(ori.alignment, ori.n_pairs)
        out.append(judge("G4_clusters",
                         {"t_eta_max": float(tr.t[k]), "peak_deg": ori.peak_deg,
                          "axial_mean_deg": ori.axial_mean_deg, "n_pairs": ori.n_pairs,
                          "alignment": ori.alignment, "p_isotropic": p_iso},
                         passed=ori.peaks_near(tolerance_deg=tol_deg) and p_iso < p_max,
                         claims=claims, deviations=deviations,
                         reason=f"near-contact (gap < {_micro.NEAR_CONTACT_GAP:g}) pair orientation: "
                                f"histogram peak and axial mean within {tol_deg:g} deg of the "
                                f"compressive axis ({_micro.COMPRESSIVE_AXIS_DEG:g} deg), and "
                                f"anisotropic (Rayleigh test of the doubled angles, p < {p_max:g})"))
    return out


# ---------------------------------------------------------------- onset
def evaluate_onset(eta_runs: Mapping[float, tuple], *, o7_runs: Mapping[str, tuple] | None = None,
                   o7_eta_ordered: float | None = None, trajectory_12: Trajectory | None = None,
                   doublet_window: tuple[float, float] = DOUBLET_WINDOW,
                   criterion: _onset.OnsetCriterion = ONSET_CRITERION,
                   eta_ordered: Mapping[float, float] | None = None,
                   o7_not_run: str | None = None,
                   claims=None, deviations=None) -> list[Verdict]:
    """Claims O1-O8.

    Args:
        eta_runs: shear rate (12, 15, 20, 100) -> ``(t, eta)`` of the runs
            started from the ordered 10 s^-1 configuration.
        o7_runs: ``{"ordered_start": (t, eta), "random_start": (t, eta)}`` at 10 s^-1.
        o7_eta_ordered: ordered eta at 10 s^-1 for O7 (default: the median
            eta of the ordered-start run's first ``criterion.reference_duration``
            strain units).
        trajectory_12: the 12 s^-1 trajectory for O8.
        doublet_window: O8 looks for doublets in ``[onset + a, onset + b]``
            (paper: doublets visible at 315, onset ~330, disorder by 344.6).
        criterion: the onset rule.
        o7_not_run: why O7's runs are absent (and how to run them): O7 is then
            reported "not run"; with only one of its two runs, "not run" too.
        eta_ordered: shear rate -> ordered reference eta_0 for the onset rule
            (e.g. the time-averaged eta of the 10 s^-1 run every start was taken
            from); default: the median of each run's first
            ``criterion.reference_duration`` strain units.
    """
    claims = _claims(claims)
    eta_ordered = eta_ordered or {}
    res = {g: _onset.detect_onset(t, e, criterion, eta_ordered=eta_ordered.get(g))
           for g, (t, e) in eta_runs.items()}
    out = []
    if res:
        o1 = {g: _onset.ordered_mean_before(eta_runs[g][0], eta_runs[g][1], r.onset,
                                            margin=float(_onset_rule("o1_margin")))
              for g, r in res.items()}
        band = claims["O1_ordered_eta"].band
        out.append(judge("O1_ordered_eta", o1, passed=_all_in_band(o1, band), claims=claims,
                         deviations=deviations, reason=f"mean eta before onset - 10 at each rate, band {band}"))
        peaks = {g: float(np.max(np.asarray(eta_runs[g][1])[np.asarray(eta_runs[g][0]) >= r.onset]))
                 for g, r in res.items() if r.onset is not None}
        if peaks:
            out.append(judge("O2_disordered_eta_peak", max(peaks.values()), claims=claims, deviations=deviations,
                             reason=f"max instantaneous eta after onset over the runs; per rate {peaks}"))
        else:   # the runs were run and none disordered: no disordered eta to peak
            out.append(judge("O2_disordered_eta_peak", math.nan, claims=claims,
                             deviations=deviations,
                             reason="no onset of disorder in any run (" + ", ".join(
                                 f"{g:g}" for g in sorted(res)) + " 1/s): no disordered eta"))
    onsets = {g: r.onset for g, r in res.items()}
    rule = (f"first sustained eta > {criterion.high_factor} x ordered median "
            f"(min {criterion.min_duration} strain)")
    for cid, g in (("O3_onset_12", 12.0), ("O4_onset_100", 100.0)):
        if g in res:
            val = onsets[g] if onsets[g] is not None else math.nan
            out.append(judge(cid, val, claims=claims, deviations=deviations,
                             reason=rule if onsets[g] is not None else "no onset detected: " + rule))
    if all(g in res for g in (12.0, 15.0, 20.0, 100.0)):
        seq = [onsets[g] for g in (12.0, 15.0, 20.0, 100.0)]
        ok = all(v is not None for v in seq) and all(a > b for a, b in zip(seq, seq[1:]))
        out.append(judge("O5_onset_monotone", dict(zip((12, 15, 20, 100), seq)), passed=ok,
                         claims=claims, deviations=deviations, reason="strictly decreasing onset times"))
    if 12.0 in res:
        r = res[12.0]
        out.append(judge("O6_reorder_12", {"onset": r.onset, "reorder": r.reorder,
                                           "disordered_periods": r.disordered_periods},
                         passed=r.reorder is not None, claims=claims, deviations=deviations,
                         reason=f"eta back below {criterion.low_factor} x ordered median for >= "
                                f"{criterion.min_duration} strain after the onset"))
    if o7_runs and len(o7_runs) < 2:
        out.append(not_run("O7_order_is_preferred_at_10",
                           f"only {', '.join(o7_runs)} was run (both are needed)"
                           + (f"; {o7_not_run}" if o7_not_run else ""), claims=claims))
    elif not o7_runs and o7_not_run:
        out.append(not_run("O7_order_is_preferred_at_10", o7_not_run, claims=claims))
    if o7_runs and len(o7_runs) >= 2:
        if o7_eta_ordered is None:
            t, e = o7_runs["ordered_start"]
            o7_eta_ordered = float(np.median(np.asarray(e)[np.asarray(t) <= t[0] + criterion.reference_duration]))
        ends = {name: _onset.ends_ordered(t, e, o7_eta_ordered, criterion=criterion,
                                          final_window=float(_onset_rule("o7_final_window")))
                for name, (t, e) in o7_runs.items()}
        out.append(judge("O7_order_is_preferred_at_10",
                         {name: {"ends_ordered": ok, **d} for name, (ok, d) in ends.items()},
                         passed=all(ok for ok, _ in ends.values()) and len(ends) == 2,
                         claims=claims, deviations=deviations,
                         reason=f"both runs end in an ordered period >= 50 strain with mean eta < "
                                f"{criterion.low_factor} x {o7_eta_ordered:.3g}"
                                + ("" if len(ends) == 2 else
                                   "; only " + ", ".join(ends) + " was run (both are needed)")))
    if trajectory_12 is not None and onsets.get(12.0) is not None:
        on = onsets[12.0]
        found = _doub.find_doublets(trajectory_12, on + doublet_window[0], on + doublet_window[1],
                                    DOUBLET_CRITERION)
        if found:
            best = _doub.select_doublet(found)
            s90 = _doub.rotation_strain(best, float(_onset_rule("rotation_angle_deg")),
                                        float(_onset_rule("rotation_start_deg")))
            out.append(judge("O8_doublet_rotation", s90, claims=claims, deviations=deviations,
                             reason=f"doublet {best.members}: strain from 10 to 100 deg clockwise; a free "
                                    f"sphere needs {_doub.SINGLE_PARTICLE_90_DEG_STRAIN:.3g}"))
        else:
            out.append(judge("O8_doublet_rotation", math.nan, claims=claims, deviations=deviations,
                             reason="no doublet found in the window around the onset"))
    return out


# ---------------------------------------------------------------- doublets
def _grew(fit) -> bool:
    """D1's growth criterion: a growth window (``min_fit_points``, ``fit_r2_min``) over at
    least ``[evaluators.min_growth_decades]``."""
    return fit is not None and fit.decades >= MIN_GROWTH_DECADES


def evaluate_doublets(delta_y: Mapping[float, tuple], *, dt_check: Mapping[float, tuple] | None = None,
                      r2_min: float | None = None, min_points: int | None = None,
                      n_sigma: float | None = None, claims=None,
                      deviations=None) -> list[Verdict]:
    """Claims D1-D4 (defaults: ``[evaluators] fit_r2_min``, ``min_fit_points``, ``[onset]
    rate_tie_sigma``, the values figure 8 uses through :func:`evaluate_growth`).

    D1's growth criterion (a window of >= ``min_points`` samples with R^2 >= ``r2_min``
    over >= ``[evaluators] min_growth_decades``) is also what D3 and D4 ask of a run
    before they judge it: a saturation level (D3) counts only at a rate that grew by that
    criterion (round-off noise that never grows is not "growth that stops"), and its
    plateau must last ``min_points`` samples after the break; D4 compares rates only
    where the reference run grew (else nan: no growth rate to compare).

    Args:
        min_points: the fewest samples a growth window (and D3's plateau) may have; with
            few samples a fit passes R^2 on round-off noise (rules.toml
            ``[evaluators.min_fit_points]``).
        delta_y: shear rate (12, 15, 20, 30, 100) -> ``(t, Delta y_D)`` of the chosen doublet.
        dt_check: shear rate (30, 100) -> ``((t, y) reference run, (t, y) dt = 1e-3 run)``.
            Both are fitted over the same window: the reference's growth
            window clipped to the span of the check run.
    """
    claims = _claims(claims)
    r2_min = float(_rule("fit_r2_min")) if r2_min is None else r2_min
    min_points = int(_rule("min_fit_points")) if min_points is None else min_points
    n_sigma = float(_onset_rule("rate_tie_sigma")) if n_sigma is None else n_sigma
    out = []
    fits = {g: _fit_or_none(t, y, r2_min, min_points) for g, (t, y) in sorted(delta_y.items())}
    if fits:
        ok = all(_grew(f) for f in fits.values())
        out.append(judge("D1_exponential_growth",
                         {g: (None if f is None else {"rate": f.rate, "stderr": f.stderr, "r2": f.r2,
                                                      "window": [f.t_start, f.t_stop], "decades": f.decades})
                          for g, f in fits.items()},
                         passed=ok, claims=claims, deviations=deviations,
                         reason=f"longest window with R^2 >= {r2_min} before the saturation break, "
                                f">= {MIN_GROWTH_DECADES} decade(s) of growth, at every rate"))
    good = {g: f for g, f in fits.items() if f is not None}
    if len(good) >= 2:
        gs = sorted(good)
        ok, notes = _grow.rates_increasing([good[g].rate for g in gs], [good[g].stderr for g in gs],
                                           n_sigma)
        ok = ok and len(good) == len(fits)
        out.append(judge("D2_rate_increasing", {g: good[g].rate for g in gs}, passed=ok, claims=claims,
                         deviations=deviations, reason="; ".join(notes) or f"non-decreasing within "
                                                       f"{n_sigma:g} combined standard error, last > first"))
    sat = {}
    for g in (20.0, 30.0, 100.0):
        if g in delta_y:
            t, y = delta_y[g]
            if np.size(t) < 2 * min_points:      # too short to hold a window and a plateau
                sat[g] = math.nan
                continue
            s = _grow.saturation(t, y, min_points)
            sat[g] = s.level if (s.saturated and _grew(fits.get(g))) else math.nan
    if sat:
        band = claims["D3_saturation"].band
        out.append(judge("D3_saturation", sat, passed=_all_in_band(sat, band), claims=claims,
                         deviations=deviations,
                         reason=f"two-segment fit of ln Delta y_D; level at the break (nan: no "
                                f"plateau of >= {min_points} samples after the break, or no growth "
                                f"by D1's criterion before it)"))
    if dt_check:
        rel, no_growth = {}, []
        for g, ((t_ref, y_ref), (t_chk, y_chk)) in dt_check.items():
            w = _fit_or_none(t_ref, y_ref, r2_min, min_points)
            if not _grew(w):
                rel[g] = math.nan
                no_growth.append(g)
                continue
            a, b = w.t_start, min(w.t_stop, float(np.max(t_chk)))
            try:
                ref = _grow.fit_exponential(t_ref, y_ref, a, b)
                chk = _grow.fit_exponential(t_chk, y_chk, a, b)
            except ValueError:      # the check run does not cover the window (< 3 samples)
                rel[g] = math.nan
                no_growth.append(g)
                continue
            rel[g] = _grow.relative_difference(chk, ref)[0]
        band = claims["D4_dt_independence"].band
        out.append(judge("D4_dt_independence", rel, passed=_all_in_band(rel, band), claims=claims,
                         deviations=deviations,
                         reason="|sigma(dt=1e-3) - sigma(ref)| / sigma(ref) over the same window"
                                + (f"; nan at {', '.join(f'{g:g}' for g in no_growth)} 1/s: the reference "
                                   f"run has no growth by D1's criterion, or the check run does "
                                   f"not cover its window" if no_growth else "")))
    return out


def evaluate_doublet_rotation(rate: float | None, rotation_strain: float, *, members=None,
                              n_found: int = 0, window: tuple[float, float] | None = None,
                              claims=None, deviations=None) -> list[Verdict]:
    """Claim O8 (figure 7) from the rotation strain of the most rotated doublet.

    Args:
        rate: the rate [1/s] whose run showed the onset (12 for the claim; another rate
            when 12 s^-1 had none: O8 is then not measured, value nan, with that rate's
            number in the reason); None: no onset in any run.
        rotation_strain: :func:`doublets.rotation_strain` of that doublet (nan if none).
        members, n_found, window: the doublet, how many were found, and where [strain].
    """
    claims = _claims(claims)
    if rate is None:
        return [judge("O8_doublet_rotation", math.nan, claims=claims, deviations=deviations,
                      reason="no onset in any of the 12, 15, 20, 100 1/s runs within their "
                             "length")]
    lo, hi = window
    where = f"{rate:g} 1/s" + ("" if rate == 12.0 else " (12 1/s has no onset in its run)")
    reason = (f"{where}: doublet {members} of {n_found} found in [{lo:.1f}, {hi:.1f}], strain "
              f"from {_onset_rule('rotation_start_deg'):g} to "
              f"{_onset_rule('rotation_start_deg') + _onset_rule('rotation_angle_deg'):g} deg "
              f"clockwise; a free sphere needs {_doub.SINGLE_PARTICLE_90_DEG_STRAIN:.3g}; "
              "rotation strain")
    return [judge("O8_doublet_rotation", rotation_strain if rate == 12.0 else math.nan,
                  claims=claims, deviations=deviations,
                  reason=reason if rate == 12.0 else
                  f"not measured at 12 1/s; at {reason} = {rotation_strain:.3g}")]


def _fit_summary(fit) -> dict | None:
    if fit is None:
        return None
    return {"rate": fit.rate, "stderr": fit.stderr, "r2": fit.r2,
            "window": [fit.t_start, fit.t_stop], "decades": fit.decades}


def _fit_or_none(t, y, r2_min: float, min_points: int):
    try:
        return _grow.growth_window(t, y, r2_min=r2_min, min_points=min_points)
    except ValueError:
        return None


def evaluate_growth(delta_y: Mapping[float, tuple], *, dt_check: Mapping[float, tuple] | None = None,
                    sigma_stability: Mapping[float, float] | None = None,
                    r2_min: float | None = None, min_points: int | None = None,
                    claims=None, deviations=None) -> list[Verdict]:
    """Claims D1-D4 and S6 of figure 8 (rules.toml ``[onset]`` by default).

    D1, D2 and S6 fit each series with the window floor ``[evaluators] min_fit_points`` (5 strain
    units: round-off noise makes short spurious windows); D3 and D4 are
    :func:`evaluate_doublets`' with the same floor and D1's growth criterion. D1: a window with
    ``[evaluators] min_growth_decades`` at every rate; D2: rates non-decreasing within
    ``rate_tie_sigma`` combined standard errors, last > first, every rate with a window;
    D4 without a growth window in its reference run: nan. S6: sigma_r > 0 and fitted /
    sigma_r within a factor ``s6_factor`` at every rate, both increasing.

    Args:
        delta_y: rate -> (t, Delta y_D); dt_check: as in :func:`evaluate_doublets`;
        sigma_stability: rate -> least-stable sigma_r [gdot] of the stability analysis
            (S6 left out when None).
    """
    claims = _claims(claims)
    r2_min = float(_rule("fit_r2_min")) if r2_min is None else r2_min
    min_points = int(_rule("min_fit_points")) if min_points is None else min_points
    n_sigma = float(_onset_rule("rate_tie_sigma"))
    rates = list(delta_y)
    rest = evaluate_doublets(delta_y, dt_check=dt_check, r2_min=r2_min, min_points=min_points,
                             n_sigma=n_sigma, claims=claims, deviations=deviations)
    fits = {g: _fit_or_none(*delta_y[g], r2_min, min_points) for g in rates}
    ok = all(f is not None and f.decades >= MIN_GROWTH_DECADES for f in fits.values())
    out = [judge("D1_exponential_growth", {g: _fit_summary(f) for g, f in fits.items()},
                 passed=ok, claims=claims, deviations=deviations,
                 reason=f"longest window of >= {min_points} samples (5 strain) with "
                        f"R^2 >= {r2_min:g} before the saturation break, >= {MIN_GROWTH_DECADES} "
                        f"decade(s), at every rate")]
    good = {g: f for g, f in fits.items() if f is not None}
    if len(good) >= 2:
        gs = sorted(good)
        inc, notes = _grow.rates_increasing([good[g].rate for g in gs],
                                            [good[g].stderr for g in gs], n_sigma)
        missing = [g for g in fits if fits[g] is None]
        if missing:
            notes.append(f"no growth window at {missing}")
        out.append(judge("D2_rate_increasing", {g: good[g].rate for g in gs},
                         passed=inc and not missing, claims=claims, deviations=deviations,
                         reason="; ".join(notes) or "non-decreasing within 1 combined standard "
                                                    "error, last > first"))
    else:
        out.append(judge("D2_rate_increasing", {g: _fit_summary(f) for g, f in fits.items()},
                         passed=False, claims=claims, deviations=deviations,
                         reason="fewer than two rates with a growth window"))
    out += [v for v in rest if v.claim_id not in ("D1_exponential_growth", "D2_rate_increasing")]
    if sigma_stability is not None:
        factor, model = float(_rule("s6_factor")), _onset_rule("s6_stability_model")
        sigma = [float(sigma_stability[g]) for g in rates]
        fitted = {g: (None if f is None else f.rate) for g, f in fits.items()}
        ratios = {g: (fitted[g] / s if fitted[g] is not None and s > 0 else math.nan)
                  for g, s in zip(rates, sigma)}
        inc_fit = all(v is not None for v in fitted.values()) and _grow.rates_increasing(
            [fits[g].rate for g in rates], [fits[g].stderr for g in rates], n_sigma)[0]
        s6_ok = bool(inc_fit and np.all(np.diff(sigma) > 0)
                     and all(math.isfinite(r) and 1 / factor <= r <= factor
                             for r in ratios.values()))
        s6 = {f"{g:g}": {"fitted": fitted[g], "sigma_r": s,
                         "ratio": ratios[g] if math.isfinite(ratios[g]) else None}
              for g, s in zip(rates, sigma)}
        out.append(judge("S6_growth_vs_simulation", s6, passed=s6_ok, claims=claims,
                         deviations=deviations,
                         reason=f"sigma_r > 0 and fitted/sigma_r in [1/{factor:g}, "
                                f"{factor:g}] at every rate, both increasing; stability "
                                f"lubrication model {model}"))
    return out


def evaluate_doublets_all_n(delta_y: Mapping[int, tuple], *, sizes=(25, 36, 81, 100),
                            r2_min: float | None = None, min_points: int | None = None,
                            claims=None, deviations=None) -> list[Verdict]:
    """Claim Z5 (figures 15-16): exponential growth of Delta y_D at 20 s^-1 for every N.

    Each N's series is fitted with the rules' window floor (``[evaluators] min_fit_points``) and
    needs ``[evaluators] min_growth_decades``; the initial Delta y_D (first nonzero sample) is
    reported. A miss when a run N shows no such growth; "not run" when every run N does
    but some of ``sizes`` were not run (the claim is for all N).

    Args:
        delta_y: N -> (t, Delta y_D) at 20 s^-1.
    """
    claims = _claims(claims)
    r2_min = float(_rule("fit_r2_min")) if r2_min is None else r2_min
    min_points = int(_rule("min_fit_points")) if min_points is None else min_points
    run = list(delta_y)
    fits = {n: _fit_or_none(*delta_y[n], r2_min, min_points) for n in run}
    z5 = {n: {**(_fit_summary(fits[n]) or {}), "initial": float(delta_y[n][1][0]),
              "ok": fits[n] is not None and fits[n].decades >= MIN_GROWTH_DECADES} for n in run}

    def first_nonzero(y):
        nz = np.flatnonzero(np.asarray(y) > 0)
        return float(y[nz[0]]) if nz.size else 0.0

    missing = sorted(set(sizes) - set(run))
    reason = (f"exponential growth (window >= {min_points} samples, R^2 >= {r2_min:g}, >= "
              f"{MIN_GROWTH_DECADES} decade) for every N; initial Delta y_D reported"
              + "; initial Delta y_D (first nonzero sample) "
              + ", ".join(f"N = {n}: {first_nonzero(delta_y[n][1]):.1e}" for n in run)
              + " (paper: ~1e-10 for N = 25, 81, ~1e-2 for N = 36, 100)"
              + (f"; not run for N = {', '.join(map(str, missing))} (--sizes), so the claim "
                 "for all N is not shown" if missing else ""))
    if missing and all(v["ok"] for v in z5.values()):
        rates = ", ".join(f"N = {n}: {fits[n].rate:.3g}" for n in run)
        return [not_run("Z5_doublets_all_N", f"{reason}; growth rates {rates}", claims=claims)]
    return [judge("Z5_doublets_all_N", z5, passed=all(v["ok"] for v in z5.values())
                  and not missing, claims=claims, deviations=deviations, reason=reason)]


# ---------------------------------------------------------------- fourier
def evaluate_fourier(t, y, *, windows=None, onset: float | None = None, claims=None,
                     deviations=None) -> list[Verdict]:
    """Claims F1-F3 from a cross-stream trajectory (mean motion removed).

    Args:
        t, y: from :func:`fourier.cross_stream_trajectory`.
        windows: the eq. (9) windows; default :func:`fourier.fourier_windows`
            (placed relative to ``onset`` when given).
    """
    claims = _claims(claims)
    windows = windows or _four.fourier_windows(onset=onset)
    try:
        sp = _four.window_spectra(t, y, windows)
    except ValueError as exc:  # a run shorter than the five windows cannot judge F1-F3
        return [not_run(cid, f"run of {np.asarray(t)[-1]:.1f} strain units does not cover the "
                             f"windows: {exc}", claims=claims)
                for cid in ("F1_dominant_frequency", "F2_growing_peaks", "F3_harmonics_flat")]
    f_max = float(_onset_rule("fourier_f_max"))
    min_growth = float(_onset_rule("fourier_min_growth"))
    rel = float(_onset_rule("fourier_min_relative_amplitude"))
    bg = float(_onset_rule("fourier_background_factor"))
    f1 = _four.dominant_frequency(sp.f, sp.amplitude[0], f_max=f_max)
    sel = (sp.f > 0) & (sp.f <= f_max)
    a0 = np.asarray(sp.amplitude[0])[sel]
    f1_ratio = float(a0.max() / np.median(a0)) if a0.size and np.median(a0) > 0 else math.inf
    pronounced = f1_ratio >= bg
    out = [judge("F1_dominant_frequency", f1 if pronounced else math.nan,
                 claims=claims, deviations=deviations,
                 reason=f"largest amplitude at 0 < f <= {f_max:g} in window {windows[0]}, "
                        f"{f1_ratio:.3g} x the median amplitude there (needs >= {bg:g}, the F2 "
                        f"floor: a pronounced maximum, not the largest of a noise spectrum)"
                        + ("" if pronounced else f"; nan: the largest maximum (at f = {f1:.3g}) "
                           "is not pronounced"))]
    peaks = _four.growing_peaks(sp, f_max=f_max, min_growth=min_growth,
                                min_relative_amplitude=rel, background_factor=bg)
    targets = claims["F2_growing_peaks"].paper
    halfwidth = float(claims["F2_growing_peaks"].extra.get("band_halfwidth", 0.1))
    matched = _four.match_frequencies([p.f for p in peaks], targets, halfwidth)
    out.append(judge("F2_growing_peaks", {"found": [p.f for p in peaks], "matched": matched},
                     passed=all(v is not None for v in matched.values()), claims=claims, deviations=deviations,
                     reason=f"growing maxima (last/first >= {min_growth:g}, >= {bg:g} x median and >= "
                            f"{100 * rel:g}% of the largest) within +-{halfwidth}"))
    g1, g2 = _four.growth_at(sp, 1.0), _four.growth_at(sp, 2.0)
    grow_matched = [p.growth for p in peaks if any(v is not None and p.f == v for v in matched.values())]
    ok = bool(grow_matched) and max(g1, g2) < min(grow_matched)
    out.append(judge("F3_harmonics_flat", {"growth_f1": g1, "growth_f2": g2,
                                           "growth_peaks_min": min(grow_matched) if grow_matched else None},
                     passed=ok, claims=claims, deviations=deviations,
                     reason="last/first amplitude ratio at f = 1, 2 below that of every matched growing peak"))
    return out


# ---------------------------------------------------------------- system size
def evaluate_system_size(*, eta_before_thickening: Mapping[int, float] | None = None,
                         eta_high_n36: Mapping[float, float] | None = None,
                         disorders_n36: Mapping[float, bool] | None = None,
                         ordered_n36: Mapping[float, bool] | None = None,
                         history: Mapping[tuple, bool] | None = None,
                         rate_before_thickening: Mapping[int, tuple] | None = None,
                         delta_y: Mapping[int, tuple] | None = None,
                         r2_min: float | None = None, min_points: int | None = None,
                         claims=None, deviations=None) -> list[Verdict]:
    """Claims Z1-Z5 (``r2_min``, ``min_points``: default ``[evaluators.fit_r2_min]``,
    ``[evaluators.min_fit_points]``, the window floor figure 16's Z5 uses).

    A claim for every N (Z1; Z4 for N = 36 and 100) whose present values all hold
    but whose run set lacks some N is "not run" (:func:`sdrepro.validation.not_run`):
    it is not shown, and not failed; a present value that fails is a miss.

    Args:
        eta_before_thickening: N -> time-averaged eta at the highest ordered rate.
        eta_high_n36: shear rate (>= 20) -> time-averaged eta, N = 36.
        disorders_n36: shear rate -> whether the N = 36 run disordered.
        ordered_n36: shear rate -> whether it kept its layers (``critical_shear_rate``).
        history: ``(N, start_rate)`` -> whether the 10 s^-1 run disordered, for
            N in (36, 100) and start_rate in (1, 5).
        rate_before_thickening: N -> ``(rate, disordering rate above it was run)``, the
            rate of ``eta_before_thickening``, named in Z1's reason (a rate with no
            disordering run above it is the highest rate run, not shown to be the last
            before the thickening).
        delta_y: N -> ``(t, Delta y_D)`` at 20 s^-1.
    """
    claims = _claims(claims)
    r2_min = float(_rule("fit_r2_min")) if r2_min is None else r2_min
    min_points = int(_rule("min_fit_points")) if min_points is None else min_points
    out = []
    if eta_before_thickening:
        band = claims["Z1_eta_ordered_all_N"].band
        missing = sorted({25, 36, 81, 100} - set(eta_before_thickening))
        held = _all_in_band(eta_before_thickening, band)
        reason = (f"every N in band {band}"
                  + ("; rates: " + ", ".join(
                      f"N = {n}: {g:g} 1/s ({'disorders above' if above else 'highest rate run'})"
                      for n, (g, above) in sorted(rate_before_thickening.items()))
                     if rate_before_thickening else "")
                  + (f"; not run for N = {', '.join(map(str, missing))}, so the claim "
                     "for all N is not shown" if missing else ""))
        if held and missing:
            out.append(not_run("Z1_eta_ordered_all_N", reason + "; measured: " + ", ".join(
                f"N = {n}: {v:.4g}" for n, v in sorted(eta_before_thickening.items())),
                claims=claims))
        else:
            out.append(judge("Z1_eta_ordered_all_N", dict(eta_before_thickening),
                             passed=held and not missing, claims=claims, deviations=deviations,
                             reason=reason))
    if eta_high_n36:
        band = claims["Z2_eta_high_N36"].band
        out.append(judge("Z2_eta_high_N36", dict(eta_high_n36), passed=_all_in_band(eta_high_n36, band),
                         claims=claims, deviations=deviations, reason=f"every rate >= 20 in band {band}"))
    if disorders_n36:
        out.append(judge("Z3_critical_N36", critical_rate(disorders_n36, ordered_n36), claims=claims,
                         deviations=deviations,
                         reason="first order-to-disorder transition on increasing gdot "
                                "(lowest disordering rate above an ordered one)"))
    if history:
        expected = {(36, 1.0): True, (36, 5.0): False, (100, 1.0): True, (100, 5.0): False}
        got = {k: bool(history.get(k)) for k in expected if k in history}
        held = all(got[k] == expected[k] for k in got)
        value = {f"N={n},from={s:g}": v for (n, s), v in got.items()}
        reason = "disorders from 1 s^-1 start, stays ordered from 5 s^-1 start, N = 36 and 100"
        if held and len(got) < 4:
            absent = ", ".join(f"N = {n} from {s:g}" for n, s in expected if (n, s) not in got)
            out.append(not_run("Z4_metastability", f"{reason}; not run: {absent}; measured: "
                               + ", ".join(f"{k}: {'disordered' if v else 'ordered'}"
                                           for k, v in value.items()), claims=claims))
        else:
            out.append(judge("Z4_metastability", value, passed=held and len(got) == 4,
                             claims=claims, deviations=deviations, reason=reason))
    if delta_y:  # Z5: the one rule of evaluate_doublets_all_n (figure 16)
        out += evaluate_doublets_all_n(delta_y, r2_min=r2_min, min_points=min_points,
                                       claims=claims, deviations=deviations)
    return out


def evaluate_size_study(rows: Mapping[int, Mapping[float, Mapping]],
                        history_rows: Mapping[tuple, Mapping] | None = None, *,
                        claims=None, deviations=None) -> list[Verdict]:
    """Claims Z1-Z4 from figure 14's per-run rows (the system-size protocol, section 3.4).

    Args:
        rows: N -> {shear rate: row of :func:`sdrepro.protocols.sequential.analyse_run`}.
        history_rows: ``(N, start_rate)`` -> the row of the 10 s^-1 run started from the
            final state of the ``start_rate`` run (Z4).

    Z1 takes each N's highest rate whose run kept its layers; Z2 the N = 36 rates
    >= ``[system_size.z2_min_rate]``; Z3 the critical rate of N = 36
    (:func:`critical_rate`); Z4 whether each history run disordered. Claims whose
    runs are absent (no N = 36 for Z2, Z3; no history run for Z4) are "not run".
    """
    claims = _claims(claims)
    z2_min = float(load_rules()["system_size"]["z2_min_rate"].value)
    before, before_rate = {}, {}
    for n, rr in rows.items():
        ordered = [g for g, r in rr.items() if r["ordered"]]
        if ordered:
            g0 = max(ordered)
            before[n] = rr[g0]["eta_mean"]
            before_rate[n] = (g0, any(r["disordered"] for g, r in rr.items() if g > g0))
    r36 = rows.get(36, {})
    high36 = {g: r["eta_mean"] for g, r in r36.items() if g >= z2_min}
    dis36 = {g: r["disordered"] for g, r in r36.items()}
    kept36 = {g: r["ordered"] for g, r in r36.items()}
    history = {k: r["disordered"] for k, r in (history_rows or {}).items()}
    out = evaluate_system_size(
        eta_before_thickening=before or None, eta_high_n36=high36 or None,
        disorders_n36=dis36 or None, ordered_n36=kept36 or None, history=history or None,
        rate_before_thickening=before_rate or None, claims=claims, deviations=deviations)
    have = {v.claim_id for v in out}
    absent = {"Z1_eta_ordered_all_N": "no N with a run that kept its layers",
              "Z2_eta_high_N36": f"no N = 36 run at >= {z2_min:g} s^-1",
              "Z3_critical_N36": "no N = 36 runs",
              "Z4_metastability": "no history run (N = 36 or 100 at 10 s^-1 from the 1 s^-1 state)"}
    for cid, why in absent.items():
        if cid not in have:
            out.append(not_run(cid, why + " in this run set", claims=claims))
    order = list(absent)
    return sorted(out, key=lambda v: order.index(v.claim_id))
