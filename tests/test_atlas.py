"""The accuracy atlas protocol (issue 17 items 1-2): point schema, resume, Pareto front, the
standard's rule, the README renderer and one tiny real point."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from sdrepro.protocols import atlas
from sdrepro.scene import Scene, SceneError


def _fake(values):
    """A measure function returning the given value per setting and counting its calls."""
    calls = []

    def measure(kv, cfg):
        calls.append(kv.value)
        v = values[kv.value]
        return atlas.Measurement(v, [v], 2.0 if kv.value != "reference" else 9.0, 10)

    return measure, calls


def _kv(value):
    return atlas.KnobValue("t_inv", value, **atlas._both("effects.far_field.t_inv", float(value)))


def test_point_schema_and_atlas_json(tmp_path):
    cfg = atlas.AtlasConfig(tmp_path)
    measure, _ = _fake({"reference": 4.0, "0.5": 5.0})
    pt = atlas.run_point(_kv("0.5"), "eta_ordered", cfg, measure=measure, log=lambda s: None)
    assert pt.error == pytest.approx(0.25)
    assert pt.reference == 4.0 and pt.wall_s == 2.0 and pt.steps == 10
    atlas.write_atlas(cfg, [pt])
    rows = json.loads((tmp_path / "atlas.json").read_text())
    assert len(rows) == 1 and set(atlas.POINT_KEYS) <= set(rows[0])
    assert rows[0]["knob"] == "t_inv" and rows[0]["observable"] == "eta_ordered"


def test_point_on_disk_is_not_recomputed(tmp_path):
    cfg = atlas.AtlasConfig(tmp_path)
    measure, calls = _fake({"reference": 4.0, "0.5": 5.0})
    first = atlas.run_point(_kv("0.5"), "eta_ordered", cfg, measure=measure, log=lambda s: None)
    assert calls == ["reference", "0.5"]
    again = atlas.run_point(_kv("0.5"), "eta_ordered", cfg, measure=measure, log=lambda s: None)
    assert calls == ["reference", "0.5"]  # read from disk: no measurement
    assert again == first
    # another run length is another spec: recomputed
    longer = atlas.AtlasConfig(tmp_path, ordered_duration=8.0)
    atlas.run_point(_kv("0.5"), "eta_ordered", longer, measure=measure, log=lambda s: None)
    assert calls == ["reference", "0.5", "reference", "0.5"]


def test_pareto_front():
    pts = [{"wall_s": 1.0, "error": 0.5}, {"wall_s": 2.0, "error": 0.6},  # dominated
           {"wall_s": 3.0, "error": 0.1}, {"wall_s": 4.0, "error": 0.1},  # tie: dominated
           {"wall_s": 0.5, "error": None}, {"wall_s": 10.0, "error": 0.0}]
    front = atlas.pareto_front(pts)
    assert [(p["wall_s"], p["error"]) for p in front] == [(1.0, 0.5), (3.0, 0.1), (10.0, 0.0)]


def test_choose_standard_picks_cheapest_passing():
    stat = {"rel_std_error_150": 0.01, "run_length": 9.0, "converged": True}
    pts = []
    for knob, value, err, wall in [("a", "cheap-bad", 5e-3, 1.0), ("a", "mid-good", 5e-4, 3.0),
                                   ("b", "exp-good", 1e-5, 9.0)]:
        for obs in ("eta_ordered", "eta_disordered"):
            pts.append({"knob": knob, "value": value, "observable": obs, "error": err,
                        "wall_s": wall, "steps": 1, "reference_values": []})
    std = atlas.choose_standard(pts, stat, observables=("eta_ordered", "eta_disordered"))
    assert std["thresholds"]["eta_ordered"] == pytest.approx(1e-3)
    assert std["cheapest"]["value"] == "mid-good"
    assert set(std["per_knob"]) == {"a", "b"}
    text = atlas.render_markdown(pts, std)
    assert "| a | cheap-bad | 5.0e-03 / 1.0 / 1 | 5.0e-03 / 1.0 / 1 |" in text
    assert "eta_ordered: **a** (3.0x)" in text  # b has one value: no ratio
    assert "**a = mid-good**" in text


def _ensemble_store(root, etas, onsets):
    """A results root with figure 3's ensemble eta-bar spread and figure 6's history onsets,
    in the layout the ensemble runner writes (sdrepro.protocols.histories)."""
    import json

    from sdrepro.protocols import histories

    d3 = histories.ensemble_dir("figure3", "standard", root)
    d3.mkdir(parents=True)
    (d3 / "verdicts.json").write_text(json.dumps({"verdicts": {}, "eta_bar": {"20": etas, "10": [4.2] * len(etas)}}))
    d6 = histories.ensemble_dir("figure6", "standard", root)
    for k, t in enumerate(onsets):
        h = d6 / f"h{k:02d}"
        h.mkdir(parents=True)
        (h / "verdicts.json").write_text(json.dumps({"meta": {"onsets": {"12.0": 400.0, "20.0": t}}}))


def test_ensemble_statistics_reads_the_spreads(tmp_path):
    _ensemble_store(tmp_path, [19.0, 21.0, 20.0], [160.0, 118.0, 122.0, 120.0])
    ens = atlas.ensemble_statistics(tmp_path)
    # eta: std (ddof 1) of 19, 21, 20 is 1; mean 20
    assert ens["eta"]["histories"] == 3 and ens["eta"]["rel_spread"] == pytest.approx(0.05)
    # onset: history 0 (unperturbed) kept apart; 118, 122, 120: std 2, median 120
    assert ens["onset"]["history0"] == 160.0 and ens["onset"]["histories"] == 3
    assert ens["onset"]["rel_spread"] == pytest.approx(2.0 / 120.0)
    assert atlas.ensemble_statistics(tmp_path / "none") == {"rate": 20.0, "fidelity": "standard"}


def test_choose_standard_uses_ensemble_spreads_and_costs_judged_work_only(tmp_path):
    _ensemble_store(tmp_path, [19.0, 21.0, 20.0], [160.0, 118.0, 122.0, 120.0])
    ens = atlas.ensemble_statistics(tmp_path)
    stat = {"rel_std_error_150": 0.5, "run_length": 9.0, "converged": False}  # ignored: ensemble wins
    pts = []
    for knob, value, errs, wall in [
            # passes eta (< 5e-3) but misses the growth rate (>= 1.67e-3)
            ("t_inv", "0.1", {"eta_ordered": 1e-3, "eta_disordered": 4e-3, "growth_rate": 0.1}, 2.0),
            # passes all three
            ("t_inv", "0.05", {"eta_ordered": 1e-3, "eta_disordered": 2e-3, "growth_rate": 1e-3}, 3.0),
            # no growth-rate point: not judged a pass, whatever its eta errors
            ("candidate", "c", {"eta_ordered": 1e-5, "eta_disordered": 1e-5}, 0.5)]:
        for obs, err in errs.items():
            pts.append({"knob": knob, "value": value, "observable": obs, "error": err,
                        "wall_s": wall, "steps": 1, "reference_values": []})
    pts.append({"knob": "t_inv", "value": "0.05", "observable": "floquet", "error": 0.0,
                "wall_s": 100.0, "steps": 1, "reference_values": []})  # not judged: not costed
    std = atlas.choose_standard(pts, stat, ensemble=ens,
                                observables=("eta_ordered", "eta_disordered", "growth_rate", "floquet"))
    assert std["thresholds"]["eta_disordered"] == pytest.approx(5e-3)
    assert std["thresholds"]["growth_rate"] == pytest.approx(0.1 * 2.0 / 120.0)
    assert "3 histories" in std["thresholds_source"]["eta"] and "perturbed" in std["thresholds_source"]["onset"]
    rows = {(r["knob"], r["value"]): r for r in std["settings"]}
    assert rows[("t_inv", "0.1")]["fails_on"] == ["growth_rate"]
    assert rows[("candidate", "c")]["missing"] == ["growth_rate"] and not rows[("candidate", "c")]["passes"]
    assert rows[("t_inv", "0.05")]["wall_s"] == pytest.approx(9.0)  # 3 judged points, floquet left out
    assert std["cheapest"]["value"] == "0.05" and std["unjudged"] == ["floquet"]
    assert "a tenth of the relative statistical error of eta-bar (5.00e-02" in atlas.render_markdown(pts, std)
    # on the eta-bar observables alone the candidate without a growth point is judged, and cheapest
    std["eta_only"] = atlas.choose_standard(pts, stat, atlas.ETA_OBSERVABLES, ens)["cheapest"]
    assert std["eta_only"]["value"] == "c" and std["eta_only"]["wall_s"] == pytest.approx(1.0)
    assert "alone (figure 3's claims): **candidate = c** (1.0 s)" in atlas.render_markdown(pts, std)


def test_update_readme_replaces_between_markers(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("# x\n\nintro\n")
    atlas.update_readme(readme, "table one\n")
    atlas.update_readme(readme, "table two\n")
    body = readme.read_text()
    assert body.count("## Accuracy atlas") == 1 and "table two" in body and "table one" not in body


def test_knobs_are_scene_fields_with_three_values():
    for knob in atlas.KNOBS:
        assert len(knob.values) >= 3, knob.name
        assert sum(kv.base for kv in knob.values) == 1
        for kv in knob.values + knob.full_values + (atlas.REFERENCE,):
            for dis in (False, True):
                d = atlas.scene_for(kv, 20.0 if dis else 10.0, disordered=dis, duration=1.0,
                                    name="x", sample_every=0.1)
                Scene.from_dict(d)
    with pytest.raises(SceneError, match="cutoff"):
        atlas.apply_overrides(atlas.scene_for(atlas.BASE, 10.0, disordered=False, duration=1.0,
                                              name="x", sample_every=0.1),
                              {"effects.lubrication.cutoff": 1.5})


@pytest.mark.parametrize("name,key,values", [
    ("ewald_splitting", ("far_field", "xi_cell_factor"), {"lambda h 1.5": 1.5, "lambda h 6": 6.0}),
    ("gap_floor", ("lubrication", "min_gap"), {"1e-9 a": 1e-9, "1e-6 a": 1e-6, "1e-4 a": 1e-4}),
])
def test_splitting_and_gap_floor_knobs_set_their_scene_fields(name, key, values):
    """The two knobs that once had no scene field: each non-base value reaches the scene's
    canonical form (so its runs are their own, by hash); the base is the scene default, left
    out, so its scene and hash are the other knobs' base run's; the reference leaves both at
    the default (so the existing reference runs and points stay valid)."""
    knob = next(k for k in atlas.KNOBS if k.name == name)
    assert knob.scene_field == f"effects.{key[0]}.{key[1]}"
    kw = dict(duration=1.0, name="x", sample_every=0.1)
    for dis, rate in ((False, 10.0), (True, 20.0)):
        base = Scene.from_dict(atlas.scene_for(atlas.BASE, rate, disordered=dis, **kw))
        ref = Scene.from_dict(atlas.scene_for(atlas.REFERENCE, rate, disordered=dis, **kw))
        assert key[1] not in ref.to_dict()["effects"][key[0]]
        seen = {}
        for kv in knob.values:
            sc = Scene.from_dict(atlas.scene_for(kv, rate, disordered=dis, **kw))
            if kv.base:
                assert sc.hash() == base.hash()
                continue
            seen[kv.value] = sc.to_dict()["effects"][key[0]][key[1]]
            assert sc.hash() != base.hash()
        assert seen == values


def test_config_rejects_bad_lengths(tmp_path):
    with pytest.raises(ValueError, match="ordered_t_e"):
        atlas.AtlasConfig(tmp_path, ordered_duration=1.0, ordered_t_e=2.0)
    with pytest.raises(ValueError, match="observables"):
        atlas.AtlasConfig(tmp_path, observables=("eta",))


def test_tiny_real_point(tmp_path):
    """Real 0.2-strain ordered runs: a setting equal to the reference (another label, so
    another run directory) gives exactly error 0 (the runs are deterministic); T_inv = 1
    gives a nonzero, finite error."""
    cfg = atlas.AtlasConfig(tmp_path, ordered_duration=0.2, ordered_t_e=0.1)
    same = atlas.KnobValue("check", "reference again", atlas.REFERENCE.ordered,
                           atlas.REFERENCE.disordered)
    pt = atlas.run_point(same, "eta_ordered", cfg, log=lambda s: None)
    assert pt.steps > 0 and pt.wall_s > 0 and pt.reference > 0
    assert pt.error == 0.0
    kv = next(v for v in atlas.KNOBS[1].values if v.value == "1")
    pt1 = atlas.run_point(kv, "eta_ordered", cfg, log=lambda s: None)
    assert pt1.reference == pt.reference
    assert math.isfinite(pt1.error) and pt1.error > 0
    assert len(list((tmp_path / "points" / "eta_ordered").glob("*.json"))) == 2


def test_atlas_made_in_parts_merges_points_on_disk(tmp_path):
    cfg = atlas.AtlasConfig(tmp_path)
    measure, _ = _fake({"reference": 4.0, "0.5": 5.0, "2": 8.0})
    a = atlas.run_point(_kv("0.5"), "eta_ordered", cfg, measure=measure, log=lambda s: None)
    b = atlas.run_point(_kv("2"), "floquet", cfg, measure=measure, log=lambda s: None)
    merged = atlas.merged_points(cfg, [b])
    assert [(p.observable, p.value) for p in merged] == [("eta_ordered", "0.5"), ("floquet", "2")]
    assert merged[0] == a
    assert atlas.distinct_wall_s(merged) == pytest.approx(4.0)


def test_default_and_full_selection(tmp_path):
    default, full = atlas.AtlasConfig(tmp_path), atlas.AtlasConfig.long(tmp_path)
    assert default.observables == atlas.DEFAULT_OBSERVABLES and full.observables == atlas.OBSERVABLES
    for cfg in (default, full):
        for obs in cfg.observables:
            values = atlas.selected_values(cfg, obs)
            for knob in atlas.KNOBS:  # >= 3 points per knob on every observable's figure
                assert sum(kv.knob == knob.name for kv in values) >= 3, (obs, knob.name)
    ab4 = [kv for kv in atlas.KNOBS[0].values if kv.costly]
    assert ab4 and ab4[0] not in atlas.selected_values(default, "growth_rate")
    assert ab4[0] in atlas.selected_values(full, "onset_time")
    only = atlas.AtlasConfig(tmp_path, knobs=("t_inv",))
    assert {kv.knob for kv in atlas.selected_values(only, "floquet")} == {"t_inv"}
    with pytest.raises(ValueError, match="knobs"):
        atlas.AtlasConfig(tmp_path, knobs=("xi",))


def _growth_run(rates, t_end=40.0):
    """A synthetic run: a 5 x 5 lattice at phi_a = 0.74 whose in-layer pairs (0, 1) and
    (2, 3) open in y as 1e-4 exp(rate t) (``rates`` = {pair's first index: rate}), every
    other particle still, eta constant (no onset: the pre-onset pair rule)."""
    from types import SimpleNamespace

    from sdrepro.analysis.trajectory import Trajectory
    from sdrepro.protocols.onset import RunData

    h = 5 * math.sqrt(math.pi / 0.74)
    t = np.round(np.arange(0.0, t_end + 1e-9, 0.1), 10)
    base = np.array([[(c + 0.5) * h / 5, (r + 0.5) * h / 5] for r in range(5) for c in range(5)])
    pos = np.repeat(base[None], t.size, axis=0)
    for i, rate in rates.items():
        pos[:, i + 1, 1] += 1e-4 * np.exp(rate * t)
    traj = Trajectory.from_arrays(t, pos, (h, h), eta=np.full(t.size, 4.2))
    run = RunData("synthetic", Path("."), traj, 0.0, 1.0, False)
    return run, SimpleNamespace(wall_s=1.0, metadata={"steps": 7})


def test_growth_rate_is_measured_on_the_reference_pair_and_window(tmp_path, monkeypatch):
    """A setting whose own pair choice differs (pair (2, 3) opens faster in its run) is
    measured on the reference's pair (0, 1) and window: its growth rate is that pair's
    rate in its run, not the rate of the pair it would have chosen."""
    runs = {"reference": _growth_run({0: 0.15, 2: 0.10}), "0.1": _growth_run({0: 0.12, 2: 0.2})}
    monkeypatch.setattr(atlas, "ordered_state", lambda cfg: (tmp_path, 4.2))
    monkeypatch.setattr(atlas, "_supercritical", lambda kv, cfg, *a: runs[kv.value])
    cfg = atlas.AtlasConfig(tmp_path)
    ref = atlas.measure_growth_rate(atlas.REFERENCE, cfg)
    m = atlas.measure_growth_rate(_kv("0.1"), cfg)
    assert ref.detail["pair"] == [0, 1] and m.detail["pair"] == [0, 1]
    assert m.detail["own_fit"]["pair"] == [2, 3]
    assert m.detail["window"] == ref.detail["window"]
    assert ref.value == pytest.approx(0.15, rel=1e-6) and m.value == pytest.approx(0.12, rel=1e-6)
    assert m.detail["own_fit"]["rate"] == pytest.approx(0.2, rel=1e-6)


def test_the_standard_levels_setting_is_judged_by_the_atlas(tmp_path):
    """``choose_standard`` reports the row of the candidate ``FIDELITY["standard"]`` adopted,
    pass or fail, and the table says which; the candidate over the atlas's base is exactly
    the standard level's numerics (integrator and far field) in both regimes."""
    from sdrepro import runs as rs

    a = atlas.ADOPTED
    assert a.knob == "candidate" and a in atlas.CANDIDATES
    for dis, rate in ((False, 10.0), (True, 20.0)):
        d = atlas.scene_for(a, rate, disordered=dis, duration=1.0, name="x", sample_every=0.1,
                            init="lattice")
        std = rs.paper_scene(rate, "standard", disordered=dis, duration=1.0)
        assert d["integrator"] == std["integrator"]
        assert d["effects"]["far_field"] == std["effects"]["far_field"]
        base = atlas.scene_for(atlas.BASE, rate, disordered=dis, duration=1.0, name="x",
                               sample_every=0.1, init="lattice")
        assert base["integrator"] != std["integrator"]  # the atlas's base stays pinned
    stat = {"rel_std_error_150": 0.05, "run_length": 150.0, "converged": True}
    for err, verdict in [(1e-3, "passes (2.0 s)"), (1e-2, "fails on eta_disordered (2.0 s)")]:
        pts = [{"knob": a.knob, "value": a.value, "observable": o, "error": e, "wall_s": 1.0,
                "steps": 1, "reference_values": []}
               for o, e in (("eta_ordered", 1e-4), ("eta_disordered", err))]
        std = atlas.choose_standard(pts, stat, observables=atlas.ETA_OBSERVABLES)
        assert std["adopted"]["passes"] is (err < 5e-3)
        assert f"**candidate = {a.value}**: {verdict}." in atlas.render_markdown(pts, std)
    std = atlas.choose_standard([], stat, observables=atlas.ETA_OBSERVABLES)
    assert std["adopted"] is None and "not measured." in atlas.render_markdown([], std)


def test_the_atlas_base_is_pinned_to_the_pre_atlas_standard(monkeypatch):
    """Every knob's base is T_inv 0.1 with the default Ewald tolerance in both regimes (the
    standard before the atlas chose), and a change of the base changes the run points' spec
    (so stored points are remeasured), not the Floquet points' (their scene is their own)."""
    from dataclasses import replace

    for dis in (False, True):
        d = atlas.scene_for(atlas.BASE, 20.0, disordered=dis, duration=1.0, name="x",
                            sample_every=0.1, init="lattice")
        assert d["effects"]["far_field"] == {"kind": "ewald", "t_inv": 0.1}
    cfg = atlas.AtlasConfig(Path("unused"))
    before = {o: atlas.point_spec(atlas.BASE, o, cfg) for o in ("eta_ordered", "growth_rate", "floquet")}
    monkeypatch.setattr(atlas, "ATLAS_BASE", replace(atlas.ATLAS_BASE, t_inv=0.05))
    after = {o: atlas.point_spec(atlas.BASE, o, cfg) for o in before}
    assert after["eta_ordered"] != before["eta_ordered"] and after["growth_rate"] != before["growth_rate"]
    assert after["floquet"] == before["floquet"]


def test_the_onset_error_pairs_histories_of_one_seed():
    """A setting whose histories equal the reference's first two has error 0, whatever the
    reference's third history does to its median; a history without an onset gives None;
    the onset is the one paired observable."""
    ref = [21.5, 31.4, 30.5]
    assert atlas._paired_rel([21.5, 31.4], ref) == 0.0
    assert atlas._rel(float(np.median([21.5, 31.4])), float(np.median(ref))) > 0.13  # the unpaired reading
    assert atlas._paired_rel([21.5, 34.54], ref) == pytest.approx(0.05)  # median of 0 and 0.1
    assert atlas._paired_rel([None, 31.4], ref) is None and atlas._paired_rel([], ref) is None
    assert atlas.PAIRED == ("onset_time",) and atlas.MEASURE_VERSIONS["onset_time"] == 2


def test_a_choice_made_without_an_observable_says_so():
    """The default ``make accuracy`` measures no growth rate or onset time: its cheapest
    setting is judged on the eta observables alone, and the table's line must say so."""
    stat = {"rel_std_error_150": 0.05, "run_length": 150.0, "converged": True}
    pts = [{"knob": "k", "value": "v", "observable": o, "error": 1e-4, "wall_s": 1.0, "steps": 1,
            "reference_values": []} for o in ("eta_ordered", "eta_disordered")]
    std = atlas.choose_standard(pts, stat)
    assert std["absent"] == ["onset_time", "growth_rate"] and std["cheapest"]["value"] == "v"
    text = atlas.render_markdown(pts, std)
    assert "Cheapest passing setting (judged without onset_time, growth_rate): **k = v**" in text
