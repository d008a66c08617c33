"""The claims loader and the verdict helper (sdrepro.validation)."""
import json

import pytest

from sdrepro.validation import VerdictTable, collect_report, judge, judge_all_in_band, load_claims

CLAIMS = load_claims()


def test_every_group_loaded():
    groups = {c.group for c in CLAIMS.values()}
    assert groups == {"parameters", "stability", "viscosity", "numerics", "microstructure",
                      "onset", "doublets", "fourier", "system_size", "extension"}
    assert len(CLAIMS) == 50


def test_every_claim_has_source_and_quote():
    for c in CLAIMS.values():
        assert c.section, c.id
        assert c.quote, c.id
        assert c.kind, c.id


def test_band_edges_inclusive_and_outside_miss():
    lo, hi = CLAIMS["S3_critical_shear_rate"].band
    assert judge("S3_critical_shear_rate", lo, claims=CLAIMS, deviations={}).verdict == "pass"
    assert judge("S3_critical_shear_rate", hi, claims=CLAIMS, deviations={}).verdict == "pass"
    assert judge("S3_critical_shear_rate", hi * 1.0001, claims=CLAIMS, deviations={}).verdict == "miss"
    assert judge("S3_critical_shear_rate", float("nan"), claims=CLAIMS, deviations={}).verdict == "miss"


def test_documented_deviation_is_not_a_pass():
    dev = {"S3_critical_shear_rate": {"reason": "tensors unpublished", "value": 64.36, "tolerance": 0.05}}
    v = judge("S3_critical_shear_rate", 64.38, claims=CLAIMS, deviations=dev)
    assert v.verdict == "deviation" and "unpublished" in v.reason
    # a deviation entry never turns a pass into anything else
    assert judge("S3_critical_shear_rate", 40.0, claims=CLAIMS, deviations=dev).verdict == "pass"


def test_judge_refuses_a_value_far_from_the_deviation_record():
    """A deviation documents one measured value: 20.0 is not the documented 64.36."""
    dev = {"S3_critical_shear_rate": {"reason": "tensors unpublished", "value": 64.36, "tolerance": 0.05}}
    v = judge("S3_critical_shear_rate", 20.0, claims=CLAIMS, deviations=dev)
    assert v.verdict == "miss"
    assert "64.36" in v.reason and "20" in v.reason
    # nan never matches a record
    assert judge("S3_critical_shear_rate", float("nan"), claims=CLAIMS, deviations=dev).verdict == "miss"


def test_deviation_entry_without_a_recorded_value_is_a_miss():
    dev = {"S3_critical_shear_rate": {"reason": "tensors unpublished"}}
    v = judge("S3_critical_shear_rate", 64.36, claims=CLAIMS, deviations=dev)
    assert v.verdict == "miss" and "records no measured value" in v.reason


def test_deviation_record_shapes():
    from sdrepro.validation import matches_record
    # mapping keys are compared as numbers where they are numbers: 30.0 is "30"
    rec = {"value": {"20": 0.92, "30": 0.28}, "tolerance": 0.02}
    assert matches_record(rec, {20.0: 0.93, 30.0: 0.27, 100.0: 5.0})[0]
    assert not matches_record(rec, {20.0: 0.93, 30.0: 0.35})[0]
    assert not matches_record(rec, {20.0: 0.93})[0]          # a recorded key not measured
    # relative tolerance, lists elementwise and of the same length, booleans exactly
    assert matches_record({"value": 16.58, "rel_tolerance": 0.05}, 17.2)[0]
    assert not matches_record({"value": 16.58, "rel_tolerance": 0.05}, 22.7)[0]
    assert matches_record({"value": [0.2, 0.8], "tolerance": 0.01}, [0.205, 0.8])[0]
    assert not matches_record({"value": [0.2, 0.8], "tolerance": 0.01}, [0.2, 0.8, 1.2])[0]
    assert matches_record({"value": {"N=36": False}}, {"N=36": False, "N=100": True})[0]
    assert not matches_record({"value": {"N=36": False}}, {"N=36": True})[0]
    assert matches_record({"range": [60, 70]}, 64.4)[0] and not matches_record({"range": [60, 70]}, 20)[0]


def test_every_documented_deviation_records_its_value():
    from sdrepro.validation import load_deviations
    for cid, entry in load_deviations().items():
        assert cid in CLAIMS, cid
        assert "value" in entry or "range" in entry, f"{cid}: deviation records no measured value"
        assert entry.get("reason"), cid


def test_qualitative_claim_needs_rule():
    with pytest.raises(ValueError, match="no band"):
        judge("S2_modes", "four real", claims=CLAIMS, deviations={})
    assert judge("S2_modes", "ok", passed=True, claims=CLAIMS, deviations={}).verdict == "pass"
    assert judge("S2_modes", "bad", passed=False, claims=CLAIMS, deviations={}).verdict == "miss"


def test_unknown_claim_and_wrong_type():
    with pytest.raises(KeyError, match="unknown claim"):
        judge("nope", 1.0, claims=CLAIMS, deviations={})
    with pytest.raises(TypeError, match="number"):
        judge("tau", "abc", claims=CLAIMS, deviations={})


def test_table_layout_and_report(tmp_path):
    t = VerdictTable("demo", meta={"wall_s": 1.5, "fidelity": "quick"})
    t.add(judge("tau", 47.656, claims=CLAIMS, deviations={}))
    t.add(judge("R0", 3.0, claims=CLAIMS, deviations={}))
    assert not t.all_passed and [v.claim_id for v in t.misses] == ["R0"]
    out = t.write_json(tmp_path / "demo" / "verdicts.json")
    data = json.loads(out.read_text())
    assert set(data["verdicts"]["tau"]) == {"value", "band", "verdict", "reason"}
    assert data["verdicts"]["R0"]["verdict"] == "miss"
    report = collect_report(tmp_path)
    assert "| demo | R0 |" in report and "miss" in report
    assert "| quick | 2 |" in report  # fidelity and wall time columns


def test_judge_all_in_band():
    ok = judge_all_in_band("O1_ordered_eta", {12: 4.0, 15: 4.2}, claims=CLAIMS, deviations={})
    assert ok.verdict == "pass"
    bad = judge_all_in_band("O1_ordered_eta", {12: 4.0, 15: 7.0}, claims=CLAIMS, deviations={})
    assert bad.verdict == "miss"
    with pytest.raises(ValueError, match="no band"):
        judge_all_in_band("S2_modes", {1: 1.0}, claims=CLAIMS, deviations={})


# --- the report (collect_report): totals first, short values, one-line reasons ---

def _report_fixture(tmp_path):
    from sdrepro.validation import not_run

    a = VerdictTable("figure3", meta={"fidelity": "standard", "wall_s_total_runs": 812.0})
    a.add(judge("R0", 3.0, claims=CLAIMS, deviations={}, reason="ok"))  # miss
    a.add(judge_all_in_band("V3_eta_plateau", {"1": 4.04, "2": 4.5, "10": 3.91}, claims=CLAIMS,
                            deviations={}, reason="every rate in [1, 10] s^-1"))  # pass
    long_reason = ("first order-to-disorder transition | on increasing gdot " + "x" * 200
                   + "\nsecond line of detail")
    a.add(judge("V4_critical_shear_rate_N25", 20.0, claims=CLAIMS,
                deviations={"V4_critical_shear_rate_N25": {"reason": "documented", "value": 20.0}},
                reason=long_reason))
    a.write_json(tmp_path / "figure3" / "verdicts.json")
    b = VerdictTable("figure14", meta={"fidelity": "quick"})
    b.add(not_run("Z1_eta_ordered_all_N", "needs N = 81 and 100", claims=CLAIMS))
    b.add(judge("tau", 47.656, claims=CLAIMS, deviations={}))
    b.write_json(tmp_path / "figure14-quick" / "verdicts.json")
    return collect_report(tmp_path), long_reason


def test_report_opens_with_totals_per_result_and_fidelity(tmp_path):
    report, _ = _report_fixture(tmp_path)
    lines = report.splitlines()
    totals_at = lines.index("## Totals")
    claims_at = lines.index("## Claims")
    assert totals_at < claims_at
    totals = lines[totals_at:claims_at]
    assert "| result | fidelity | pass | deviation | miss | not run | claims |" in totals
    # counts per folder: pass, deviation, miss, not run, all
    assert "| figure14-quick | quick | 1 | 0 | 0 | 1 | 2 |" in totals
    assert "| figure3 | standard | 1 | 1 | 1 | 0 | 3 |" in totals
    assert "| **all** | | **2** | **1** | **1** | **1** | **5** |" in totals


def test_report_values_short_and_reasons_one_line(tmp_path):
    report, long_reason = _report_fixture(tmp_path)
    row = next(ln for ln in report.splitlines() if "| V3_eta_plateau |" in ln)
    assert "| 3.91–4.5 (3 values) |" in row          # a mapping as its min–max
    v4 = next(ln for ln in report.splitlines() if "| V4_critical_shear_rate_N25 |" in ln)
    assert "second line" not in v4 and "…" in v4 and "x" * 200 not in v4
    assert "transition \\| on" in v4                  # a '|' in a reason does not split the cell
    assert len(v4.split(" | ")[-1]) <= 100
    # the full text stays in the verdict JSON the report names
    data = json.loads((tmp_path / "figure3" / "verdicts.json").read_text())
    assert data["verdicts"]["V4_critical_shear_rate_N25"]["reason"].startswith(long_reason)
    assert "`figure3/verdicts.json`" in report


def test_short_value_and_one_line():
    from sdrepro.validation import one_line, short_value

    assert short_value(21.345678) == "21.35"
    assert short_value({"a": 2.0, "b": 1.0}) == "1–2 (2 values)"
    assert short_value([5.0]) == "5"
    assert short_value(None) == "null" and short_value(True) == "true"
    assert short_value("four real modes") == "four real modes"
    assert short_value({"a": "x"}) == '{"a": "x"}'
    assert short_value("y" * 100).endswith("…") and len(short_value("y" * 100)) == 40
    assert one_line("a\nb") == "a…" and one_line("short") == "short" and one_line(None) == ""


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_verdicts_and_report_files_follow_the_umask(tmp_path, umask):
    """``verdicts.json`` and ``results/REPORT.md`` are written by the one atomic writer of
    :mod:`sdrepro.io` (0666 less the umask, as ``open()``), not a 0600 ``mkstemp`` copy."""
    import os
    import stat

    from sdrepro import io as sio
    from sdrepro import validation

    assert validation.atomic_write_text is sio.atomic_write_text
    old = os.umask(umask)
    try:
        VerdictTable("t").write_json(tmp_path / "verdicts.json")
        validation.atomic_write_text(tmp_path / "results/REPORT.md", "# report\n")
    finally:
        os.umask(old)
    for name in ("verdicts.json", "results/REPORT.md"):
        assert stat.S_IMODE(os.stat(tmp_path / name).st_mode) == 0o666 & ~umask, name
    assert json.loads((tmp_path / "verdicts.json").read_text())["name"] == "t"
