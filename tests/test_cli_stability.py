"""``sdrepro stability`` (``sdrepro.cli_stability``): strict JSON, the map's findings, bad input.

The map findings are checked on hand-made grids whose monotonicity is known by
construction; strict JSON by parsing with non-finite constants refused. The analysis
itself and the command's full output are tested in ``test_stability.py``.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sdrepro.cli_stability import dumps, main, map_findings


def strict_loads(text):
    def refuse(name):
        raise ValueError(f"non-finite constant {name} in strict JSON")

    return json.loads(text, parse_constant=refuse)


def test_dumps_is_strict_json_with_numpy_values():
    data = {"a": np.arange(3.0), "b": np.float64(math.nan), "c": [math.inf, 1.5, -math.inf],
            "d": {"e": np.int64(4), "f": np.array([[1.0, math.nan]])}}
    back = strict_loads(dumps(data))
    assert back == {"a": [0.0, 1.0, 2.0], "b": None, "c": [None, 1.5, None],
                    "d": {"e": 4, "f": [[1.0, None]]}}
    with pytest.raises(TypeError, match="not JSON serialisable: object"):
        dumps({"x": object()})


def test_map_findings_counts_the_decreasing_grid_steps():
    tau = np.array([10.0, 20.0, 40.0])
    phi = np.array([0.6, 0.7])
    # decreasing along tau in both columns; along phi decreasing at tau = 10 and 20, rising at 40
    gc = np.array([[5.0, 4.0], [3.0, 2.5], [1.0, 2.0]])
    f = map_findings(tau, phi, gc)
    assert f["decreasing_with_tau_fraction"] == 1.0
    assert f["decreasing_with_phi_fraction"] == pytest.approx(2 / 3)
    assert f["decreasing_with_tau_at_phi"] == {"0.6000": True, "0.7000": True}
    assert f["decreasing_with_phi_at_tau"] == {"10.000": True, "20.000": True, "40.000": False}
    # a stable point (no critical rate: nan) drops only the steps that touch it
    gc[1, 1] = math.nan
    f = map_findings(tau, phi, gc)
    assert f["decreasing_with_tau_fraction"] == 1.0  # 2 finite steps of 4, both decreasing
    assert f["decreasing_with_phi_at_tau"]["20.000"] is None
    assert f["decreasing_with_phi_fraction"] == 0.5


@pytest.mark.parametrize("argv,message", [
    (["--tau-min", "50", "--tau-max", "10"], "--tau-min/--tau-max must satisfy 0 < min <= max"),
    (["--phi-min", "0.8"], "--phi-min/--phi-max must satisfy 0 < min <= max < pi/4"),
    (["--n-tau", "0"], "--n-tau and --n-phi must be >= 1"),
    (["--lubrication", "nope"], "--lubrication 'nope' is not known"),
])
def test_map_bad_input_exits_2_before_any_work(tmp_path, capsys, argv, message):
    out = tmp_path / "out"
    assert main(["map", *argv, "--out", str(out), "--no-plot"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sdrepro stability: ") and message in err
    assert not out.exists()
