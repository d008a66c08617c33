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

Which function computes each claim (see the individual docstrings for rules):

=====================  ======================================================
G1                     :func:`microstructure.between_layer_fraction` at 10 s^-1
G2                     the same at 15 and inf, :func:`microstructure.l1_distance`
G3                     between-layer fractions 10 < 12 < 15 and
                       :func:`microstructure.order_intermittency` at 12
G4                     :func:`microstructure.orientation_histogram` of
                       :func:`microstructure.near_contact_angles` around the
                       eta maximum at 15 s^-1
O1-O6                  :func:`onset.detect_onset`, :func:`onset.ordered_mean_before`
O7                     :func:`onset.ends_ordered`
O8                     :func:`doublets.find_doublets`, :func:`doublets.rotation_strain`
D1, D2, D3, D4         :func:`growth.growth_window`, :func:`growth.rates_increasing`,
                       :func:`growth.saturation`, :func:`growth.relative_difference`
F1, F2, F3             :func:`fourier.window_spectra`, :func:`fourier.dominant_frequency`,
                       :func:`fourier.growing_peaks`, :func:`fourier.growth_at`
Z1, Z2                 time averages (:func:`timeseries.time_average`) in band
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
from sdrepro.validation import Verdict, in_band, judge, load_claims, load_rules, not_run

__all__ = [
    "MIN_GROWTH_DECADES",
    "critical_shear_rate",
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


def _onset_rule(name: str):
    """A value of ``reference_data/rules.toml`` ``[onset]`` (its unit, meaning, source there)."""
    return load_rules()["onset"][name].value


#: Least growth of Delta y_D over the fitted window for claims D1 and Z5
#: [decades] (``[evaluators.min_growth_decades]``): an exponential fit over less
#: than a factor 10 is not taken as evidence of exponential growth.
MIN_GROWTH_DECADES = float(_rule("min_growth_decades"))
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


# ---------------------------------------------------------------- microstructure
def evaluate_microstructure(trajectories: Mapping, *, layer_spacing: float, n_layers: int,
                            windows: Mapping | None = None, bin_width: float = 0.05,
                            g4_half_window: float = 1.0, claims=None, deviations=None) -> list[Verdict]:
    """Claims G1-G4 from trajectories keyed by shear rate (10, 12, 15, math.inf).

    Args:
        trajectories: shear rate [s^-1] -> :class:`Trajectory` (inf = hard spheres).
        layer_spacing: layer spacing [a] (R0 for N = 25).
        n_layers: layers in the cell (5 for N = 25).
        windows: shear rate -> (t_e, t_s) averaging interval; default whole run.
        bin_width: g(y) bin width [a].
        g4_half_window: G4 uses the samples within this many strain units of
            the eta maximum at 15 s^-1 (the paper's figure 5b is the
            configuration at that maximum; a short window adds statistics).
    """
    claims = _claims(claims)
    windows = windows or {}
    frac, gy = {}, {}
    y_max = min(tr.hy for tr in trajectories.values()) / 2.0
    for key, tr in trajectories.items():
        idx = tr.index_range(*windows.get(key, (None, None)))
        frac[key] = _micro.layer_fraction(tr, layer_spacing, idx)
        gy[key] = _micro.g_of_y(tr, idx, bin_width=bin_width, y_max=y_max)
    out = []
    if 10.0 in frac:
        out.append(judge("G1_layers_at_10", frac[10.0], claims=claims, deviations=deviations,
                         reason="between-layer fraction of g(y), |y - k R0| > 0.5"))
    if all(k in frac for k in (10.0, 15.0, INF)):
        l1_inf = _micro.l1_distance(gy[15.0], gy[INF])
        l1_10 = _micro.l1_distance(gy[15.0], gy[10.0])
        ok = frac[15.0] > 0.10 and frac[INF] > 0.10 and l1_inf < l1_10
        out.append(judge("G2_disordered_at_15",
                         {"fraction_15": frac[15.0], "fraction_inf": frac[INF],
                          "L1_15_inf": l1_inf, "L1_15_10": l1_10},
                         passed=ok, claims=claims, deviations=deviations,
                         reason="needs fractions > 0.10 and L1(15, inf) < L1(15, 10)"))
    if all(k in frac for k in (10.0, 12.0, 15.0)):
        tr = trajectories[12.0]
        inter = _micro.order_intermittency(tr, n_layers)
        ok = frac[10.0] < frac[12.0] < frac[15.0] and inter.alternates
        out.append(judge("G3_intermittent_at_12",
                         {"fraction_10": frac[10.0], "fraction_12": frac[12.0], "fraction_15": frac[15.0],
                          "alternates": inter.alternates, "intervals": inter.intervals},
                         passed=ok, claims=claims, deviations=deviations,
                         reason="needs fraction 10 < 12 < 15 and at least one return to order "
                                "(layer order parameter psi); intervals between ordered periods reported"))
    if 15.0 in trajectories and trajectories[15.0].eta is not None:
        tr = trajectories[15.0]
        k = int(np.argmax(tr.eta))
        idx = tr.index_range(tr.t[k] - g4_half_window, tr.t[k] + g4_half_window)
        ori = _micro.orientation_histogram(_micro.near_contact_angles(tr, idx))
        out.append(judge("G4_clusters",
                         {"t_eta_max": float(tr.t[k]), "peak_deg": ori.peak_deg,
                          "axial_mean_deg": ori.axial_mean_deg, "n_pairs": ori.n_pairs},
                         passed=ori.peaks_near(), claims=claims, deviations=deviations,
                         reason="near-contact (gap < 0.01) pair orientation: histogram peak and axial "
                                "mean within 22.5 deg of the compressive axis (135 deg)"))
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
def evaluate_doublets(delta_y: Mapping[float, tuple], *, dt_check: Mapping[float, tuple] | None = None,
                      r2_min: float = 0.95, min_points: int = 5, claims=None,
                      deviations=None) -> list[Verdict]:
    """Claims D1-D4.

    A saturation level (D3) counts only after a growth window was found at
    that rate: round-off noise that never grows is not "growth that stops".

    Args:
        min_points: the fewest samples a growth window may have (pass the
            number covering several strain units: with few samples a fit can
            pass R^2 on round-off noise).
        delta_y: shear rate (12, 15, 20, 30, 100) -> ``(t, Delta y_D)`` of the chosen doublet.
        dt_check: shear rate (30, 100) -> ``((t, y) reference run, (t, y) dt = 1e-3 run)``.
            Both are fitted over the same window: the reference's growth
            window clipped to the span of the check run.
    """
    claims = _claims(claims)
    out = []
    fits = {}
    for g, (t, y) in sorted(delta_y.items()):
        try:
            fits[g] = _grow.growth_window(t, y, r2_min=r2_min, min_points=min_points)
        except ValueError:
            fits[g] = None
    if fits:
        ok = all(f is not None and f.r2 >= r2_min and f.decades >= MIN_GROWTH_DECADES for f in fits.values())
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
        ok, notes = _grow.rates_increasing([good[g].rate for g in gs], [good[g].stderr for g in gs])
        ok = ok and len(good) == len(fits)
        out.append(judge("D2_rate_increasing", {g: good[g].rate for g in gs}, passed=ok, claims=claims,
                         deviations=deviations, reason="; ".join(notes) or "non-decreasing within 1 combined "
                                                                           "standard error, last > first"))
    sat = {}
    for g in (20.0, 30.0, 100.0):
        if g in delta_y:
            s = _grow.saturation(*delta_y[g])
            grew = fits.get(g) is not None
            sat[g] = s.level if (s.saturated and grew) else math.nan
    if sat:
        band = claims["D3_saturation"].band
        out.append(judge("D3_saturation", sat, passed=_all_in_band(sat, band), claims=claims,
                         deviations=deviations, reason="two-segment fit of ln Delta y_D; level at the break "
                                                       "(nan: not saturated)"))
    if dt_check:
        rel = {}
        for g, ((t_ref, y_ref), (t_chk, y_chk)) in dt_check.items():
            w = _grow.growth_window(t_ref, y_ref, r2_min=r2_min, min_points=min_points)
            a, b = w.t_start, min(w.t_stop, float(np.max(t_chk)))
            ref = _grow.fit_exponential(t_ref, y_ref, a, b)
            chk = _grow.fit_exponential(t_chk, y_chk, a, b)
            rel[g] = _grow.relative_difference(chk, ref)[0]
        band = claims["D4_dt_independence"].band
        out.append(judge("D4_dt_independence", rel, passed=_all_in_band(rel, band), claims=claims,
                         deviations=deviations, reason="|sigma(dt=1e-3) - sigma(ref)| / sigma(ref) over "
                                                       "the same window"))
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


def evaluate_growth(delta_y: Mapping[float, tuple], *,
                    dt_check: Mapping[float, tuple] | None = None,
                    sigma_stability: Mapping[float, float] | None = None,
                    r2_min: float | None = None, min_points: int | None = None,
                    claims=None, deviations=None) -> list[Verdict]:
    """Claims D1-D4 and S6 of figure 8 (rules.toml ``[onset]`` by default).

    D1, D2 and S6 fit each series with the window floor ``[evaluators] min_fit_points`` (5 strain
    units: round-off noise makes short spurious windows); D3 and D4 are
    :func:`evaluate_doublets`' with ``d3_d4_min_points``. D1: a window with
    ``min_growth_decades`` at every rate; D2: rates non-decreasing within
    ``rate_tie_sigma`` combined standard errors, last > first, every rate with a window;
    D4 without a growth window in its reference run: nan. S6: sigma_r > 0 and fitted /
    sigma_r within a factor ``[evaluators] s6_factor`` at every rate, both increasing.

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
    try:
        rest = evaluate_doublets(delta_y, dt_check=dt_check, claims=claims, deviations=deviations,
                                 min_points=int(_onset_rule("d3_d4_min_points")))
    except ValueError as exc:  # D4 reference without a growth window
        rest = evaluate_doublets(delta_y, claims=claims, deviations=deviations,
                                 min_points=int(_onset_rule("d3_d4_min_points")))
        rest.append(judge("D4_dt_independence", math.nan, claims=claims, deviations=deviations,
                          reason=f"reference run has no growth window: {exc}"))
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
    needs ``min_growth_decades``; the initial Delta y_D (first nonzero sample) is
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
    out = [judge("F1_dominant_frequency",
                 _four.dominant_frequency(sp.f, sp.amplitude[0], f_max=f_max),
                 claims=claims, deviations=deviations,
                 reason=f"largest amplitude at 0 < f <= {f_max:g} in window {windows[0]}")]
    peaks = _four.growing_peaks(sp, f_max=f_max, min_growth=min_growth,
                                min_relative_amplitude=rel, background_factor=bg)
    targets = claims["F2_growing_peaks"].paper
    halfwidth = float(claims["F2_growing_peaks"].extra.get("band_halfwidth", 0.1))
    matched = _four.match_frequencies([p.f for p in peaks], targets, halfwidth)
    out.append(judge("F2_growing_peaks", {"found": [p.f for p in peaks], "matched": matched},
                     passed=all(v is not None for v in matched.values()), claims=claims, deviations=deviations,
                     reason=f"growing maxima (last/first >= {min_growth:g}, >= {bg:g} x median "
                            f"and >= {100 * rel:g}% of the largest) within +-{halfwidth}"))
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
                         r2_min: float = 0.95, min_points: int = 5, claims=None,
                         deviations=None) -> list[Verdict]:
    """Claims Z1-Z5 (``min_points`` as in :func:`evaluate_doublets`).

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
    out = []
    if eta_before_thickening:
        band = claims["Z1_eta_ordered_all_N"].band
        missing = sorted({25, 36, 81, 100} - set(eta_before_thickening))
        out.append(judge("Z1_eta_ordered_all_N", dict(eta_before_thickening),
                         passed=_all_in_band(eta_before_thickening, band) and not missing,
                         claims=claims, deviations=deviations,
                         reason=f"every N in band {band}"
                         + ("; rates: " + ", ".join(
                             f"N = {n}: {g:g} 1/s ({'disorders above' if above else 'highest rate run'})"
                             for n, (g, above) in sorted(rate_before_thickening.items()))
                            if rate_before_thickening else "")
                         + (f"; not run for N = {', '.join(map(str, missing))}, so the claim "
                            "for all N is not shown" if missing else "")))
    if eta_high_n36:
        band = claims["Z2_eta_high_N36"].band
        out.append(judge("Z2_eta_high_N36", dict(eta_high_n36), passed=_all_in_band(eta_high_n36, band),
                         claims=claims, deviations=deviations, reason=f"every rate >= 20 in band {band}"))
    if disorders_n36:
        out.append(judge("Z3_critical_N36", critical_shear_rate(disorders_n36, ordered_n36), claims=claims,
                         deviations=deviations,
                         reason="first order-to-disorder transition on increasing gdot "
                                "(lowest disordering rate above an ordered one)"))
    if history:
        expected = {(36, 1.0): True, (36, 5.0): False, (100, 1.0): True, (100, 5.0): False}
        got = {k: bool(history.get(k)) for k in expected if k in history}
        ok = len(got) == 4 and all(got[k] == v for k, v in expected.items())
        out.append(judge("Z4_metastability", {f"N={n},from={s:g}": v for (n, s), v in got.items()},
                         passed=ok, claims=claims, deviations=deviations,
                         reason="disorders from 1 s^-1 start, stays ordered from 5 s^-1 start, N = 36 and 100"))
    if delta_y:
        res = {}
        for n, (t, y) in sorted(delta_y.items()):
            try:
                f = _grow.growth_window(t, y, r2_min=r2_min, min_points=min_points)
                res[n] = {"rate": f.rate, "r2": f.r2, "decades": f.decades, "initial": float(y[0]),
                          "ok": f.decades >= MIN_GROWTH_DECADES}
            except ValueError:
                res[n] = {"initial": float(y[0]), "ok": False}
        out.append(judge("Z5_doublets_all_N", res, passed=all(v["ok"] for v in res.values()), claims=claims,
                         deviations=deviations, reason="exponential growth (R^2 >= 0.95, >= 1 decade) for every N; "
                                                       "initial Delta y_D reported"))
    return out
