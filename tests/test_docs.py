"""The repository's citations of its own notes resolve (``tools/check_doc_citations.py``).

Every ``docs/theory.md §X`` citation (and, until the docstrings are renamed, every
citation of the same sections under the old sheet's name, ``cdc.OLD_NAME``) must
name a section that exists in ``docs/theory.md``, a quoted paragraph label after
the number must occur in that section, and no ``*.md`` file named anywhere in the
tree may be missing. The checker itself is tested on small synthetic trees, so a
checker that accepted everything would fail here.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CHECKER = REPO / "tools" / "check_doc_citations.py"


def _load_checker():
    import importlib.util

    spec = importlib.util.spec_from_file_location("check_doc_citations", CHECKER)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses need the module registered
    spec.loader.exec_module(module)
    return module


cdc = _load_checker()
#: the old sheet's name, never spelled out here, so that renaming it tree-wide leaves these tests intact
OLD = cdc.OLD_NAME

THEORY = """# notes

## 1. Conventions

### 1.1 Units
Lengths by a.

### 1.6 Basis
e1 = (xx - yy)/sqrt 2.

## 4. Far field

### 4.3 Ewald
**Self terms.** subtract 6λ/√π.

## 7. Values

### 7(c) Batchelor and Green
A(r) table.
"""


def _tree(tmp_path: Path, source: str, theory: str = THEORY) -> Path:
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "theory.md").write_text(theory, encoding="utf-8")
    (tmp_path / "sdrepro").mkdir()
    (tmp_path / "sdrepro" / "mod.py").write_text(source, encoding="utf-8")
    return tmp_path


def test_repository_citations_resolve():
    problems, citations = cdc.check(REPO)
    assert problems == []
    # the docstrings cite the notes ~120 times; finding none would mean the pattern broke
    assert len(citations) >= 100
    cited = {n for c in citations for n in c.sections}
    assert {"1.1", "1.6", "2", "3", "4.3", "5", "6", "7(a)", "7(b)", "7(c)"} <= cited


def test_command_line_exit_code_is_zero_on_the_repository():
    done = subprocess.run([sys.executable, str(CHECKER)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


@pytest.mark.parametrize("text, sections", [
    (f"({OLD} §1.1, a = 1)", ("1.1",)),
    ("docs/theory.md §1.1–1.6", ("1.1", "1.6")),
    (f"({OLD} sections 1.1 and 4.3)", ("1.1", "4.3")),
    (f"{OLD} §1.6, §4.3;", ("1.6", "4.3")),
    (f"# tabulated in {OLD}\n# section 7(c) from", ("7(c)",)),
    (f"{OLD} 7c table", ("7(c)",)),
    ("docs/theory.md 4.3: kernels", ("4.3",)),
])
def test_citation_forms_are_parsed(tmp_path, text, sections):
    _tree(tmp_path, f'"""{text}"""\n')
    problems, citations = cdc.check(tmp_path)
    assert problems == []
    assert [c.sections for c in citations if c.path == "sdrepro/mod.py"] == [sections]


@pytest.mark.parametrize("text, message", [
    ("see docs/theory.md §4.2 for the table", "§4.2 does not exist"),
    (f"see {OLD} §1.4–1.6", "§1.4 does not exist"),
    (f"see {OLD} section 8", "§8 does not exist"),
    ('docs/theory.md §4.3 "Self terms" and §4.3', None),
    ('docs/theory.md §4.3 "Monolayer in a tall cell"', '"Monolayer in a tall cell" does not occur'),
    ("the layout is in docs/missing.md", "cites docs/missing.md, which is not in the repository"),
])
def test_bad_citations_are_reported(tmp_path, text, message):
    _tree(tmp_path, f"# {text}\n")
    problems, _ = cdc.check(tmp_path)
    if message is None:
        assert problems == []
    else:
        assert len(problems) == 1 and message in problems[0], problems
        assert problems[0].startswith("sdrepro/mod.py:1:")


def test_generated_results_paths_are_not_required(tmp_path):
    _tree(tmp_path, "# writes results/REPORT.md\n")
    assert cdc.check(tmp_path)[0] == []


def test_strict_mode_rejects_the_old_name(tmp_path):
    _tree(tmp_path, f"# {OLD} §1.1 and docs/theory.md §1.6\n")
    assert cdc.check(tmp_path)[0] == []
    problems = cdc.check(tmp_path, strict=True)[0]
    assert len(problems) == 1 and OLD in problems[0]


def test_duplicate_section_numbers_are_an_error(tmp_path):
    _tree(tmp_path, "# nothing\n", theory=THEORY + "\n### 4.3 again\n")
    with pytest.raises(ValueError, match="4.3"):
        cdc.check(tmp_path)


def test_missing_theory_file_exits_2(tmp_path):
    done = subprocess.run([sys.executable, str(CHECKER), "--root", str(tmp_path)],
                          capture_output=True, text=True)
    assert done.returncode == 2 and "docs/theory.md" in done.stderr


def test_theory_keeps_the_sections_the_code_was_written_against():
    """Sections 1-7 carry the numbering the docstrings were written against; 8-12 extend it."""
    sections = cdc.theory_sections((REPO / "docs" / "theory.md").read_text(encoding="utf-8"))
    expected = {"1", "1.1", "1.2", "1.3", "1.4", "1.5", "1.6", "2", "3", "4", "4.1", "4.2", "4.3",
                "5", "6", "7", "7(a)", "7(b)", "7(c)", "7(d)", "7(e)", "8", "9", "10", "11", "12"}
    assert expected <= set(sections)


def test_renaming_the_old_name_tree_wide_leaves_every_citation_resolved(tmp_path):
    """The merge-time rename (old sheet name -> docs/theory.md in every file) passes --strict."""
    for path in cdc.scanned_files(REPO):
        rel = path.relative_to(REPO)
        text = path.read_text(encoding="utf-8", errors="replace")
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text.replace(OLD, "docs/theory.md"), encoding="utf-8")
    problems, citations = cdc.check(tmp_path, strict=True)
    assert problems == []
    assert not any(c.name == OLD for c in citations)


def _github_slug(heading: str) -> str:
    """GitHub's anchor of a Markdown heading: lower case, punctuation dropped, spaces to '-'."""
    import re

    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def test_readme_findings_links_reach_a_heading_of_findings_md():
    """Every ``docs/findings.md#anchor`` of the README's findings table names a heading there,
    and every heading of findings.md is linked from the table (no finding left out)."""
    import re

    readme = (REPO / "README.md").read_text()
    section = readme.split("## Findings and known deviations", 1)[1].split("\n## ", 1)[0]
    anchors = re.findall(r"\(docs/findings\.md#([^)]+)\)", section)
    headings = [line[3:] for line in (REPO / "docs" / "findings.md").read_text().splitlines()
                if line.startswith("## ")]
    slugs = {_github_slug(h) for h in headings}
    assert anchors and set(anchors) <= slugs, set(anchors) - slugs
    assert slugs <= set(anchors), slugs - set(anchors)
    assert _github_slug("V4: the order-disorder transition of figure 3") == \
        "v4-the-order-disorder-transition-of-figure-3"
