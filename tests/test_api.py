"""The Python API (``import sdrepro``) and the README's code (the command line: ``test_main.py``).

The README's Python blocks of "Python API" and "Output files and schema" are
extracted from README.md and executed as written, with one change: the run's
duration 5.0 becomes 0.1 (two samples), in a temporary folder holding a copy
of the scene file. So the README cannot drift from working code.
"""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import sdrepro

ROOT = Path(__file__).resolve().parent.parent


def readme_blocks(section: str) -> list[str]:
    """The ```python blocks of the README section titled ``section``."""
    text = (ROOT / "README.md").read_text()
    m = re.search(rf"^## {re.escape(section)}\n(.*?)(?=^## |\Z)", text, flags=re.S | re.M)
    assert m, f"README.md has no section '## {section}'"
    return re.findall(r"^```python\n(.*?)^```", m.group(1), flags=re.S | re.M)


def test_import_is_light_and_names_resolve_lazily():
    code = ("import sys, sdrepro; assert 'numpy' not in sys.modules, 'numpy imported'; "
            "assert 'sdrepro.engine' not in sys.modules; sdrepro.load_scene; "
            "assert 'sdrepro.scene' in sys.modules; print(sdrepro.__version__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    version = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["version"]
    assert out.stdout.strip() == version == sdrepro.__version__
    from sdrepro import runs, scene, validation

    assert sdrepro.load_scene is scene.load_scene and sdrepro.Scene is scene.Scene
    assert sdrepro.run is runs.ensure_run and sdrepro.ensure_run is runs.ensure_run
    assert sdrepro.load_run is runs.load_run and sdrepro.judge is validation.judge
    assert {"load_scene", "Scene", "run", "load_run", "judge"} <= set(dir(sdrepro))
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        sdrepro.nope  # noqa: B018


def test_readme_examples_run_as_written(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    (api,) = readme_blocks("Python API")
    (reading,) = readme_blocks("Output files and schema")
    assert api.count('"duration": 5.0') == 1
    api = api.replace('"duration": 5.0', '"duration": 0.1')
    (tmp_path / "scenes").mkdir()
    scene_file = re.search(r'load_scene\("([^"]+)"', api).group(1)
    shutil.copy(ROOT / scene_file, tmp_path / scene_file)
    monkeypatch.chdir(tmp_path)
    plt.close("all")
    ns: dict = {}
    exec(compile(api, "README.md:Python API", "exec"), ns)  # noqa: S102
    result = ns["result"]
    assert result.summary["complete"] and result.trajectory.n_samples == 2
    assert ns["paths"].shape == (2, 25, 2)
    assert len(plt.gcf().axes[0].lines) == 25  # one path per particle
    assert (tmp_path / "runs" / "notebook" / "trajectory.gsd").is_file()
    exec(compile(reading, "README.md:Output files and schema", "exec"), ns)  # noqa: S102
    assert ns["eta"].shape == (2,) and ns["eta"][-1] == result.timeseries["eta"][-1]
    assert ns["frame"].log["sdrepro/strain"][0] == result.timeseries["strain"][-1]
    plt.close("all")
