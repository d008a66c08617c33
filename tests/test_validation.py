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
    dev = {"S3_critical_shear_rate": {"reason": "tensors unpublished"}}
    v = judge("S3_critical_shear_rate", 20.0, claims=CLAIMS, deviations=dev)
    assert v.verdict == "deviation" and "unpublished" in v.reason
    # a deviation entry never turns a pass into anything else
    assert judge("S3_critical_shear_rate", 40.0, claims=CLAIMS, deviations=dev).verdict == "pass"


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
