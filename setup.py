"""Build hook: ship ``reference_data/`` inside the wheel as ``sdrepro/data/reference/``.

All metadata is in ``pyproject.toml``; this file only extends ``build_py``. The
claims and deviations tables keep ONE copy in the repository, ``reference_data/``
at the top of the checkout (where the reproductions, the README and the helpers
edit them). A non-editable ``pip install .`` has no checkout to read them from,
so the build copies that folder's files into the built package, where
:func:`sdrepro.validation.reference_dir` finds them with ``importlib.resources``.
An editable install builds nothing and reads the checkout's folder directly.
"""
from pathlib import Path
import shutil

from setuptools import setup
from setuptools.command.build_py import build_py

#: The single source folder (repository root) and its place inside the built package.
REFERENCE_SOURCE = Path(__file__).resolve().parent / "reference_data"
REFERENCE_TARGET = ("sdrepro", "data", "reference")
REFERENCE_PATTERNS = ("*.toml", "README.md")


class BuildPyWithReference(build_py):
    """``build_py`` that also copies ``reference_data/*.toml`` (and its README) into the build."""

    def run(self):
        super().run()
        if not (REFERENCE_SOURCE / "claims.toml").is_file():
            raise FileNotFoundError(
                f"{REFERENCE_SOURCE / 'claims.toml'} is missing: build sdrepro from a complete "
                "checkout (or an sdist made from one; MANIFEST.in grafts reference_data/)"
            )
        target = Path(self.build_lib).joinpath(*REFERENCE_TARGET)
        target.mkdir(parents=True, exist_ok=True)
        for pattern in REFERENCE_PATTERNS:
            for src in sorted(REFERENCE_SOURCE.glob(pattern)):
                shutil.copy2(src, target / src.name)


setup(cmdclass={"build_py": BuildPyWithReference})
