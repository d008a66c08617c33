"""``sdrepro.protocols.sequential``: the section 3.1 protocol's inputs and outputs.

Rates, the disorder rule of a spec, T_s, the rules the protocol reports and the
per-rate CSV, checked against the paper's numbers (copied here with their place) and
against ``reference_data/rules.toml`` read here with ``tomllib`` (not through the
package's loader). Running the protocol (chained starts, resume, extension) is tested
with the stand-in engine in ``test_repro_rheology.py``.
"""
from __future__ import annotations

import csv
import math
import tomllib
from pathlib import Path

import pytest

from sdrepro import runs as rs
from sdrepro.protocols import sequential as sq

RULES = Path(__file__).resolve().parents[1] / "reference_data" / "rules.toml"


def rules_toml() -> dict:
    with open(RULES, "rb") as f:
        return tomllib.load(f)


def test_rates_of_each_level_and_figure3_cut():
    assert sq.rates_for("paper") == sq.rates_for("standard") == rs.PAPER_RATES
    assert len(rs.PAPER_RATES) == 14 and rs.PAPER_RATES[0] == 0.1
    quick = sq.rates_for("quick")
    assert set(quick) <= set(rs.PAPER_RATES) and quick == tuple(sorted(quick))
    spec = sq.figure3_spec("quick", upto=15.0)
    assert spec.rates == tuple(g for g in quick if g <= 15.0) and spec.rates[-1] == 15.0
    assert spec.all_rates == spec.rates + (math.inf,)
    assert sq.figure3_spec("paper", hard_spheres=False).all_rates == rs.PAPER_RATES


def test_paper_rates_span_section_3_1s_range():
    # section 3.1: "a number of shear rates in the range 0.1 <= gdot <= 200 s^-1 ... performed
    # sequentially, beginning with the lowest"; figures 4 and 6 use 10, 12, 15, 20 and 100
    g = rs.PAPER_RATES
    assert (g[0], g[-1]) == (0.1, 200.0) and list(g) == sorted(set(g))
    assert {10.0, 12.0, 15.0, 20.0, 100.0} <= set(g)


def test_parse_rates():
    assert sq.parse_rates(None, "quick") == sq.QUICK_RATES
    assert sq.parse_rates("0.1, 1,10,", "quick") == (0.1, 1.0, 10.0)
    for bad in ("1,0.5", "1,1", "0,1", "1,inf", ""):
        with pytest.raises(ValueError, match="^--rates: need increasing positive finite rates"):
            sq.parse_rates(bad, "quick")
    with pytest.raises(ValueError, match="^--rates: expected comma-separated numbers, got '1,x'"):
        sq.parse_rates("1,x", "quick")


def test_protocol_specs_reject_bad_input_naming_the_field():
    with pytest.raises(ValueError, match="rates"):
        sq.SequentialSpec("quick", (5.0, 1.0))
    with pytest.raises(ValueError, match="^n:"):
        sq.SequentialSpec("quick", (1.0,), n=30)
    with pytest.raises(ValueError, match="first_path"):
        sq.SequentialSpec("quick", (1.0,), first_init="run")
    with pytest.raises(ValueError, match="fidelity"):
        sq.SequentialSpec("fast", (1.0,))
    with pytest.raises(ValueError, match="^first_init: choose one of random, lattice, run"):
        sq.SequentialSpec("quick", (1.0,), first_init="file")
    with pytest.raises(ValueError, match="^duration_ordered: need a positive T_s"):
        sq.SequentialSpec("quick", (1.0,), duration_ordered=0.0)


def test_spec_disorder_rule_durations_and_labels():
    # section 3.1: overlap repulsion for gdot > 10 1/s; figure 14's N = 36 from 12 1/s on
    plain = sq.SequentialSpec("paper", (10.0, 12.0, 15.0))
    assert [plain.is_disordered(g) for g in (10.0, 10.5, 12.0, math.inf)] == [False, True, True, True]
    n36 = sq.SequentialSpec("paper", (10.0, 12.0), n=36, disordered_from=15.0)
    assert [n36.is_disordered(g) for g in (12.0, 15.0, math.inf)] == [False, True, True]
    # T_s: section 3 opening paragraph, 500 ordered; the disordered 100-150 (150 here)
    assert (plain.t_s(False), plain.t_s(True)) == (500.0, 150.0)
    short = sq.SequentialSpec("paper", (1.0,), duration_ordered=7.0)
    assert (short.t_s(False), short.t_s(True)) == (7.0, 150.0) and short.durations == (7.0, None)
    assert plain.label(0.5) == "gdot_0p5" and sq.SequentialSpec(
        "quick", (1.0,), label_prefix="n36_gdot").label(math.inf) == "n36_gdot_inf"
    assert plain.extend_ordered is rules_toml()["sequential"]["extend_ordered"]["value"]


def test_rules_in_use_are_the_rules_table_values():
    table = rules_toml()
    got = sq.rules_in_use()
    assert got == {key: table[key.split(".")[0]][key.split(".")[1]]["value"] for key in got}
    assert got["sequential.ordered_rate_limit"] == 10.0 == rs.ORDERED_RATE_LIMIT
    assert sq.g3_length("quick") is None
    assert sq.g3_length("paper") == table["sequential"]["g3_length"]["value"] == 1000.0


def test_write_rows_csv_writes_one_line_per_rate(tmp_path):
    row = {c: i for i, c in enumerate(sq.CSV_COLUMNS)}
    path = sq.write_rows_csv(tmp_path / "rows.csv", {0.5: row, math.inf: dict(row, action="x")})
    with open(path, newline="") as f:
        lines = list(csv.reader(f))
    assert lines[0] == list(sq.CSV_COLUMNS)
    assert lines[1] == ["0.5"] + [str(i) for i in range(1, len(sq.CSV_COLUMNS))]
    assert lines[2][0] == "inf" and lines[2][-1] == "x"
    lead = sq.write_rows_csv(tmp_path / "lead.csv", {(36, 5.0): row}, lead=("N", "start"),
                             lead_values=lambda k: (k[0], k[1], 10.0))
    with open(lead, newline="") as f:
        lines = list(csv.reader(f))
    assert lines[0][:3] == ["N", "start", "gdot"] and lines[1][:3] == ["36", "5.0", "10.0"]
