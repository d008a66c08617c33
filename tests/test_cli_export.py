"""``sdrepro export RUN --gsd`` (``sdrepro.cli_export``): arguments, exit codes, the written file.

A run folder is written here by hand (``trajectory.npz`` and ``timeseries.csv`` through
:mod:`sdrepro.io`, three samples of four spheres with known positions and offsets), so
the command is tested without the engine; the file is read back with ``gsd.hoomd``
and each frame checked against the samples by the HOOMD box rule (tilt ``delta / h``,
centre at the origin). The real-run conversion is in ``test_gsd_io.py``.
"""
from __future__ import annotations

import gsd.hoomd
import numpy as np
import pytest

from sdrepro import cli_export
from sdrepro import io as sio

H = 8.0


def write_run(folder, positions=True):
    folder.mkdir()
    t = np.array([0.0, 0.25, 0.5])
    offsets = np.array([0.0, 0.25 * H, -H / 2])  # delta = strain h wrapped into [-h/2, h/2)
    x = np.array([[1.0, 1.0], [5.0, 1.5], [2.5, 6.0], [7.5, 7.0]])
    arrays = {"positions": np.stack([x, x + 0.1, x + 0.2])} if positions else {}
    sio.write_trajectory(folder / "trajectory.npz", t, arrays, (H, H), offsets)
    sio.write_timeseries_csv(folder / "timeseries.csv",
                             {"strain": t, "eta": np.array([4.0, 4.5, 5.0])})
    return t, offsets, arrays


def frames(path):
    with gsd.hoomd.open(str(path), "r") as f:
        return [f[k] for k in range(len(f))]


def test_export_writes_one_frame_per_sample(tmp_path, capsys):
    t, offsets, arrays = write_run(tmp_path / "run")
    assert cli_export.main([str(tmp_path / "run"), "--gsd"]) == 0
    out = tmp_path / "run" / "trajectory.gsd"
    assert capsys.readouterr().out == f"{out}: 3 frames\n"
    got = frames(out)
    assert len(got) == 3
    for k, fr in enumerate(got):
        assert np.array_equal(np.asarray(fr.configuration.box),
                              np.float32([H, H, 0.0, offsets[k] / H, 0.0, 0.0]))
        assert fr.log["sdrepro/strain"][0] == t[k] and fr.log["sdrepro/eta"][0] == 4.0 + 0.5 * k
        r = fr.log["particles/sdrepro/position"][:, :2]
        # r + (h/2, h/2) is the sample's position up to whole lattice vectors (h, 0), (delta, h)
        d = r + H / 2 - arrays["positions"][k]
        n2 = d[:, 1] / H
        n1 = (d[:, 0] - n2 * offsets[k]) / H
        assert np.allclose(n2, np.round(n2), atol=1e-12) and np.allclose(n1, np.round(n1), atol=1e-12)
    # an up-to-date file is kept; --out writes elsewhere
    assert cli_export.main([str(tmp_path / "run"), "--gsd", "--out", str(tmp_path / "x.gsd")]) == 0
    assert len(frames(tmp_path / "x.gsd")) == 3


@pytest.mark.parametrize("argv,message", [
    (["{run}"], "format: none chosen; add --gsd"),
    (["{missing}", "--gsd"], "RUN: {missing} is not a directory"),
    (["{empty}", "--gsd"], "RUN: {empty} holds no trajectory.npz"),
    (["{nopos}", "--gsd"], "has no positions; the run's scene must declare the \"positions\" observer"),
    (["{run}", "--gsd", "--bogus"], "command line: unrecognized arguments: --bogus"),
])
def test_bad_input_exits_2_naming_the_argument(tmp_path, capsys, argv, message):
    names = {k: str(tmp_path / k) for k in ("run", "missing", "empty", "nopos")}
    write_run(tmp_path / "run")
    (tmp_path / "empty").mkdir()
    write_run(tmp_path / "nopos", positions=False)
    assert cli_export.main([a.format(**names) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("sdrepro export: error: ") and message.format(**names) in err
    assert not (tmp_path / "run" / "trajectory.gsd").exists()


def test_help_exits_0(capsys):
    assert cli_export.main(["--help"]) == 0
    assert "--gsd" in capsys.readouterr().out
