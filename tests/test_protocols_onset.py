"""``sdrepro.protocols.onset``: the section 3.2/3.4 protocol's rules, inputs and small helpers.

The rules are checked against ``reference_data/rules.toml`` read here with ``tomllib``
(the ``[onset]`` table and the shared ``[evaluators]`` entries); the growth fit against a
synthetic exponential of known rate; the start-run paths against the results layout of
:mod:`sdrepro.paths`. The protocol's runs (extension, start rate, missing starts, pair
choice, Fourier windows) are tested in ``test_repro_onset.py``.
"""
from __future__ import annotations

import csv
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from sdrepro import paths
from sdrepro.protocols import onset as po

RULES = Path(__file__).resolve().parents[1] / "reference_data" / "rules.toml"


def test_rules_are_the_rules_table_with_the_shared_evaluator_entries():
    with open(RULES, "rb") as f:
        table = tomllib.load(f)
    r = po.rules()
    for field, value in vars(r).items():
        if field in po.SHARED_RULES:
            want = table["evaluators"][po.SHARED_RULES[field]]["value"]
        else:
            want = table["onset"][field]["value"]
        assert value == (tuple(want) if isinstance(value, tuple) else want), field
    c = r.criterion
    assert (c.high_factor, c.low_factor, c.min_duration, c.reference_duration) == \
        (r.onset_high_factor, r.onset_low_factor, r.onset_min_duration, r.onset_reference_duration)
    with pytest.raises(KeyError, match=r"\[onset\]: missing eta0_skip"):
        po.OnsetRules.from_table({})


def test_config_checks_its_level_and_places_its_runs(tmp_path):
    with pytest.raises(ValueError, match="^fidelity: unknown level 'fast'"):
        po.OnsetConfig("fast")
    assert po.OnsetConfig("quick").quick and not po.OnsetConfig("paper").quick
    assert po.OnsetConfig("quick", runs=tmp_path).runs_dir == tmp_path
    cfg = po.OnsetConfig("quick", results=tmp_path)
    assert cfg.runs_dir == paths.figure_dir(po.RUNS_FOLDER, "quick", tmp_path)


def test_start_runs_and_their_make_targets():
    r = Path("/r")
    assert po.sequential_run(25, 10.0, "standard", r) == \
        paths.figure_dir("figure3", "standard", r) / "runs" / "gdot_10"
    assert po.sequential_run(36, 15.0, "quick", r) == \
        paths.figure_dir("figure14", "quick", r) / "runs" / "n36_gdot_15"
    assert po.make_target(25, "standard") == "make figure3"
    assert po.make_target(100, "quick") == "make figure14 FIG14_SIZES=25,100 FIDELITY=quick"


def test_growth_fit_finds_a_known_exponential_rate():
    t = np.arange(0.0, 20.0, 0.1)
    rate = 0.156  # of the order of the section 3.3 eigenvalue at 100 1/s (figure 12)
    y = 1e-4 * np.exp(rate * t)
    fit = po.fit_growth(t, y)
    assert fit is not None and math.isclose(fit.rate, rate, rel_tol=1e-9)
    assert po.fit_growth(t[:3], y[:3]) is None  # fewer points than the rules' floor

    class Track:
        t = np.array([0.0, 1.0, 2.0, 3.0])
        delta_y = np.array([0.0, 1e-3, 0.0, 2e-3])

    tt, yy = po.growth_series(Track())
    assert tt.tolist() == [1.0, 3.0] and yy.tolist() == [1e-3, 2e-3]


def test_finite_or_none_and_write_csv(tmp_path):
    assert [po.finite_or_none(x) for x in (None, math.nan, math.inf, 2, np.float32(0.5))] == \
        [None, None, None, 2.0, 0.5]
    path = tmp_path / "sub" / "a.csv"
    po.write_csv(path, ["rate", "value", "note"], [(12.0, 1 / 3, "x"), (15, None, np.float64(2.5))])
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    assert rows == [["rate", "value", "note"], ["12", "0.3333333333", "x"], ["15", "", "2.5"]]


def test_run_main_maps_a_missing_start_to_2_and_an_interrupted_run_to_1(capsys):
    from sdrepro import runs

    def missing():
        raise po.MissingStart(Path("/tmp/start"), "make figure3")

    def interrupted():
        raise runs.RunFailed(Path("/tmp/x"), 1, "/tmp/x: interrupted")

    assert po.run_main(lambda: 0) == 0
    assert po.run_main(missing) == 2 and "run `make figure3` first" in capsys.readouterr().err
    assert po.run_main(interrupted) == 1 and "rerun the same command to resume" in \
        capsys.readouterr().err
