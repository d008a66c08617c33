"""``sdrepro.protocols.system_size``: the section 3.4 plan, its inputs and the stored prefix.

The sizes and the history rate are the paper's (section 3.4: N = 25, 36, 81, 100; the
history test at 10 s^-1), copied here. Running the study is tested with the stand-in
engine in ``test_repro_rheology.py`` (figure 14).
"""
from __future__ import annotations

import pytest

from sdrepro import runs as rs
from sdrepro.protocols import system_size as zs


def test_sizes_and_history_rate_are_the_papers():
    assert zs.SIZES == (25, 36, 81, 100) and zs.HISTORY_RATE == 10.0


@pytest.mark.parametrize("fidelity", ["paper", "standard", "quick"])
def test_plan_covers_the_larger_sizes_with_increasing_rates(fidelity):
    p = zs.plan(fidelity)
    assert sorted(p) == [36, 81, 100]
    for n, (rates, first) in p.items():
        assert rates == tuple(sorted(set(rates))) and set(rates) <= set(rs.PAPER_RATES), n
        assert zs.HISTORY_RATE in rates, n  # every size reaches the history test's rate
        assert first in ("random", "lattice")
    if fidelity != "quick":
        assert p[36][0] == rs.PAPER_RATES and max(p[81][0]) == 10.0 and max(p[100][0]) == 15.0


def test_parse_sizes_and_the_spec_name_the_field():
    assert zs.parse_sizes("25, 36,") == (25, 36)
    for bad, message in (("25,x", "--sizes: expected integers"), ("25,49", "--sizes: choose from"),
                         ("", "--sizes: choose from")):
        with pytest.raises(ValueError, match=message):
            zs.parse_sizes(bad)
    assert zs.SystemSizeSpec("quick", (36.0, 25)).sizes == (36, 25)
    with pytest.raises(ValueError, match="sizes"):
        zs.SystemSizeSpec("quick", (25, 49))
    with pytest.raises(ValueError, match="^max_rate: need a positive rate"):
        zs.SystemSizeSpec("quick", max_rate=0.0)
    with pytest.raises(ValueError, match="fidelity"):
        zs.SystemSizeSpec("fast")


def test_figure14_stored_prefix_stops_at_the_first_incomplete_run(tmp_path):
    """``figure14.py --stored-only`` analyses each N's protocol up to its first rate
    without a complete stored run (summary.json), and runs nothing."""
    for g, complete in ((0.1, True), (0.2, True), (0.5, False), (1.0, True)):
        d = tmp_path / "runs" / rs.rate_label(g, "n100_gdot")
        d.mkdir(parents=True)
        if complete:
            (d / "summary.json").write_text("{}")
    assert zs.stored_prefix(tmp_path, (0.1, 0.2, 0.5, 1.0), "n100_gdot") == (0.1, 0.2)
    assert zs.stored_prefix(tmp_path, (0.1, 0.2, 0.5, 1.0), "n81_gdot") == ()




def test_sizes_go_to_the_cluster_as_one_task_each(tmp_path, monkeypatch):
    """Issue 14 item 3: with a cluster, each N's sequence is one task (the spec cut to that
    N), sent before the serial pass; without one, or with one size, nothing is sent."""
    import dataclasses

    import sdrepro.ensemble as ens

    sent = []

    class Sent(Exception):
        pass

    def run_tasks(fn, items, **kw):
        sent.append((fn, list(items), kw["cluster"]))
        raise Sent
    monkeypatch.setattr(ens, "run_tasks", run_tasks)
    spec = zs.SystemSizeSpec("quick", (25, 36, 81), 0.1, False, 0)
    cl = ens.ClusterSpec(workers=3)
    with pytest.raises(Sent):
        zs.run_system_size(spec, tmp_path / "f14", tmp_path / "f3", progress=False, cluster=cl)
    [(fn, items, cluster)] = sent
    assert fn is zs._size_task and cluster is cl
    assert [(it[0], it[1]) for it in items] == [(spec, 25), (spec, 36), (spec, 81)]
    # the task runs that N alone, quietly
    seen = []
    monkeypatch.setattr(zs, "run_system_size", lambda s, *a, **kw: seen.append((s, kw)) or
                        zs.SystemSizeResult(s, {}, {}))
    assert zs._size_task(items[1]) == {"n": 36, "wall_s": 0.0}
    assert seen[0][0] == dataclasses.replace(spec, sizes=(36,)) and seen[0][1]["progress"] is False
