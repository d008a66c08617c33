"""``sdrepro floquet`` (``sdrepro.cli_floquet``): bad input exits 2 naming the option, before any work.

Each case is refused before the flow map is built (the command would otherwise take
seconds to minutes); the computation and the JSON keys are tested in ``test_floquet.py``.
"""
from __future__ import annotations

import pytest

from sdrepro.cli_floquet import main


@pytest.mark.parametrize("argv,message", [
    (["--n", "25", "--rates", "10,-5"], "--rates: positive finite shear rates [1/s] expected, got '10,-5'"),
    (["--n", "25", "--rates", "inf"], "--rates: positive finite shear rates"),
    (["--n", "25", "--rates", ","], "--rates: positive finite shear rates"),
    (["--n", "25", "--rates", "1,x"], "--rates: comma-separated numbers [1/s] expected"),
    (["--n", "20", "--rates", "10"], "--n: a perfect square >= 16 is needed"),
    (["--n", "9", "--rates", "10"], "--n: a perfect square >= 16 is needed"),
    (["--n", "25", "--rates", "10", "--base", "layered", "--periods", "29"],
     "--periods: at least 30 renormalisation periods, got 29"),
    (["--n", "25", "--rates", "10", "--dt", "0"], "--dt, --t-inv and --eps must be > 0"),
    (["--n", "25", "--rates", "10", "--eps=-1e-7"], "--dt, --t-inv and --eps must be > 0"),
    (["--n", "25", "--rates", "10", "--base", "lattice:run"], "--base: expected lattice, layered or layered:RUN"),
    (["--n", "25", "--rates", "10", "--base", "random"], "--base: expected lattice, layered or layered:RUN"),
])
def test_bad_input_exits_2_naming_the_option(monkeypatch, capsys, argv, message):
    from sdrepro import floquet as fq

    def no_work(*args, **kwargs):
        raise AssertionError("the analysis ran despite bad input")

    monkeypatch.setattr(fq, "floquet_summary", no_work)  # refused before the flow map
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("sdrepro floquet: ") and message in err


def test_a_lattice_base_ignores_the_ftle_periods(monkeypatch, capsys):
    """--periods only bounds the layered base; with the lattice the summary is asked for."""
    from sdrepro import floquet as fq

    asked = {}

    def fake_summary(n, rates, base, **kw):
        asked.update(n=n, rates=rates, base=base, **kw)
        return {"critical_rate": {"rate": 15.0, "status": "crossing"}}

    monkeypatch.setattr(fq, "floquet_summary", fake_summary)
    assert main(["--n", "16", "--rates", "10,20", "--periods", "3"]) == 0
    assert asked["n"] == 16 and asked["rates"] == [10.0, 20.0] and asked["base"] == "lattice"
    assert (asked["dt"], asked["t_inv"], asked["eps"], asked["periods"]) == (1e-3, 0.1, 1e-7, 3)
    assert "15 1/s (crossing)" in capsys.readouterr().out
