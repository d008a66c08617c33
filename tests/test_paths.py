"""sdrepro.paths: the one rule for where results live (explicit folder, $SDREPRO_RESULTS, checkout, cwd).

The installed-package branch (no checkout: ``./results`` of the working directory)
is tested in ``tests/test_package_data.py``, on a package built without its checkout.
"""
from __future__ import annotations

from pathlib import Path

import pytest

from sdrepro import paths

REPO = Path(__file__).resolve().parents[1]


def test_checkout_root_is_this_repository():
    assert paths.checkout_root() == REPO


def test_default_is_the_checkouts_results_whatever_the_working_directory(monkeypatch, tmp_path):
    monkeypatch.delenv(paths.RESULTS_ENV, raising=False)
    monkeypatch.chdir(tmp_path)
    assert paths.results_root() == REPO / "results"
    assert paths.results_root("") == REPO / "results"  # an empty --results means "not given"


def test_environment_moves_the_root(monkeypatch, tmp_path):
    monkeypatch.setenv(paths.RESULTS_ENV, str(tmp_path / "env"))
    assert paths.results_root() == tmp_path / "env"


def test_explicit_folder_wins_and_is_made_absolute(monkeypatch, tmp_path):
    monkeypatch.setenv(paths.RESULTS_ENV, str(tmp_path / "env"))
    monkeypatch.chdir(tmp_path)
    assert paths.results_root("mine") == tmp_path / "mine"
    assert paths.results_root(tmp_path / "x") == tmp_path / "x"


@pytest.mark.parametrize("fidelity, name", [("standard", "figure3"), ("quick", "figure3-quick"),
                                            ("paper", "figure3-paper")])
def test_figure_dir_follows_the_fidelity(tmp_path, fidelity, name):
    assert paths.figure_dir("figure3", fidelity, tmp_path) == tmp_path / name
