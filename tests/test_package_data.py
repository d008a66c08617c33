"""``reference_data/`` ships with the package, so an installed sdrepro can judge claims.

The repository keeps ONE copy of the claims tables, ``reference_data/`` at its top;
``setup.py``'s ``build_py`` hook copies it into the built package as
``sdrepro/data/reference/``, where :func:`sdrepro.validation.reference_dir` finds it
with ``importlib.resources`` when there is no checkout beside the package.

* fast: the build hook run on a copy of the sources, then the built package (with
  no checkout next to it) imported from another directory judges a claim;
* slow (``-m slow``, ~3 min on the 2-core machine, most of it installing numpy,
  scipy, numba and matplotlib): a fresh, non-editable ``pip install .`` into an empty
  virtual environment judges a claim from a directory outside the checkout.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import pytest

from sdrepro import validation

REPO = Path(__file__).resolve().parents[1]
SOURCES = ("sdrepro", "reference_data", "setup.py", "pyproject.toml", "MANIFEST.in", "README.md")
JUDGE = ("from sdrepro.validation import judge, reference_dir; "
         "print(reference_dir()); print(judge('S3_critical_shear_rate', 40.0).verdict)")
#: an installed package has no checkout: results go to ./results of the working directory
RESULTS = "from sdrepro.paths import checkout_root, results_root; print(checkout_root(), results_root())"


def _copy_sources(dst: Path) -> Path:
    for name in SOURCES:
        src = REPO / name
        if src.is_dir():
            shutil.copytree(src, dst / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(src, dst / name)
    return dst


def _clean_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "SDREPRO_REFERENCE_DATA")}
    return env


def test_checkout_reference_dir_is_the_repository_folder(monkeypatch):
    monkeypatch.delenv("SDREPRO_REFERENCE_DATA", raising=False)
    assert validation.reference_dir() == REPO / "reference_data"


def test_environment_variable_overrides(monkeypatch, tmp_path):
    (tmp_path / "claims.toml").write_text((REPO / "reference_data" / "claims.toml").read_text())
    monkeypatch.setenv("SDREPRO_REFERENCE_DATA", str(tmp_path))
    assert validation.reference_dir() == tmp_path


def test_environment_variable_without_claims_names_the_fix(monkeypatch, tmp_path):
    monkeypatch.setenv("SDREPRO_REFERENCE_DATA", str(tmp_path))
    with pytest.raises(FileNotFoundError, match="SDREPRO_REFERENCE_DATA.*claims.toml"):
        validation.reference_dir()


def test_build_hook_ships_one_copy_and_the_built_package_judges(tmp_path):
    src = _copy_sources(tmp_path / "src")
    lib = tmp_path / "lib"
    done = subprocess.run([sys.executable, "setup.py", "-q", "build_py", "--build-lib", str(lib)],
                          cwd=src, capture_output=True, text=True, env=_clean_env())
    assert done.returncode == 0, done.stderr
    shipped = lib / "sdrepro" / "data" / "reference"
    tables = sorted(p.name for p in (REPO / "reference_data").glob("*.toml"))
    assert "claims.toml" in tables and "deviations.toml" in tables
    for name in tables:
        assert (shipped / name).read_bytes() == (REPO / "reference_data" / name).read_bytes()
    # nothing was copied into the source tree: the repository keeps one copy
    assert not (src / "sdrepro" / "data" / "reference").exists()
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = dict(_clean_env(), PYTHONPATH=str(lib))
    run = subprocess.run([sys.executable, "-c", JUDGE], cwd=elsewhere, capture_output=True,
                         text=True, env=env)
    assert run.returncode == 0, run.stderr
    where, verdict = run.stdout.split()
    assert Path(where) == shipped
    assert verdict == "pass"
    paths = subprocess.run([sys.executable, "-c", RESULTS], cwd=elsewhere, capture_output=True,
                           text=True, env=env)
    assert paths.returncode == 0, paths.stderr
    assert paths.stdout.split() == ["None", str((elsewhere / "results").resolve())]


def test_build_without_reference_data_fails_with_the_fix(tmp_path):
    src = _copy_sources(tmp_path / "src")
    shutil.rmtree(src / "reference_data")
    done = subprocess.run([sys.executable, "setup.py", "-q", "build_py", "--build-lib",
                           str(tmp_path / "lib")], cwd=src, capture_output=True, text=True,
                          env=_clean_env())
    assert done.returncode != 0
    assert "claims.toml is missing" in done.stderr


@pytest.mark.slow
def test_fresh_non_editable_install_judges_a_claim(tmp_path):
    """``pip install .`` (not editable) into an empty venv; run from outside the checkout."""
    src = _copy_sources(tmp_path / "src")
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=True, clear=True).create(env_dir)
    python = env_dir / "bin" / "python"
    install = subprocess.run([str(python), "-m", "pip", "install", "--quiet", str(src)],
                             capture_output=True, text=True, env=_clean_env())
    assert install.returncode == 0, install.stdout + install.stderr
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    run = subprocess.run([str(python), "-c", JUDGE], cwd=elsewhere, capture_output=True,
                         text=True, env=_clean_env())
    assert run.returncode == 0, run.stderr
    where, verdict = run.stdout.split()
    assert Path(where).is_relative_to(env_dir)
    assert Path(where).parts[-3:] == ("sdrepro", "data", "reference")
    assert verdict == "pass"
