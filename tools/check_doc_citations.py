"""Check that every citation of ``docs/theory.md`` in the repository names a section that exists.

Docstrings and comments cite the project's theory notes as ``docs/theory.md §4.3``
(also ``§1.2, §5``, ``§1.4–1.5``, ``section 6``, ``sections 1.4 and 5``,
``§7(c)``, ``7b``), sometimes with a quoted paragraph label after the number
(``§4.3 "Self terms"``), which must then occur in that section's text.

Older docstrings cite the same numbering under the name of the developer
reference sheet the notes replace (:data:`OLD_NAME`): by default such a citation
is checked against ``docs/theory.md`` like the new name (its sections 1–7 keep
that numbering); with ``--strict`` every such mention is an error, because that
file is not part of the repository.

Every other ``*.md`` file named in a scanned file must exist (relative to the
repository root or to the citing file); paths under ``results/`` are generated
output and are not checked.

Usage::

    python tools/check_doc_citations.py            # exit 0 when every citation resolves
    python tools/check_doc_citations.py --strict   # also reject the old sheet's name
    python tools/check_doc_citations.py --list     # print every citation found

Exit codes: 0 all citations resolve, 1 at least one does not (each printed as
``path:line: message``), 2 bad input (no ``docs/theory.md``).
"""
from __future__ import annotations

import argparse
import re
import sys
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
THEORY = Path("docs") / "theory.md"
#: The old name of the notes, accepted as an alias of THEORY unless --strict.
#: (Spelled in two pieces so that a tree-wide rename of the old name leaves this checker intact.)
OLD_NAME = "REFERENCE" + ".md"
#: Folders and files scanned for citations (relative to the repository root).
SCAN = ("sdrepro", "tests", "reproductions", "tools", "benchmarks", "scenes", "reference_data",
        "docs", "README.md", "Makefile", "pyproject.toml", "setup.py")
SUFFIXES = {".py", ".md", ".toml", ".txt", ".cfg", ".ini", ".rst"}
#: Files whose text shows citation patterns as examples (this checker and its test), not citations.
EXAMPLES = ("tools/check_doc_citations.py", "tests/test_docs.py")
#: Generated output, never committed: names under it are not required to exist.
GENERATED = ("results/",)

# One section number: 4, 4.3, 7(c), 7c (the last two are the same sub-part).
_NUM = r"\d+(?:\.\d+)*(?:\([a-z]\)|[a-z](?![a-z]))?"
# The filename, then (across a line break and a comment's '#') a section spec.
_CITE = re.compile(
    r"(?P<name>docs/theory\.md|(?<![\w/])REFERENCE\.md|(?<![\w/])theory\.md)"
    r"(?P<spec>[ \t]*(?:\n[ \t]*#?[ \t]*)?"
    r"(?:§\s*|sections?\s+)?" + _NUM +
    r"(?:\s*(?:,|and|–|-|—)\s*(?:§\s*)?" + _NUM + r")*)?"
    r"(?P<label>,?\s+(?:table\s+)?[\"“][^\"”\n]+[\"”])?"
)
_NUMS = re.compile(_NUM)
_RANGE = re.compile(r"(" + _NUM + r")\s*[–—-]\s*(?:§\s*)?(" + _NUM + r")")
_MD = re.compile(r"(?<![\w/.-])([\w./-]*[\w-]\.md)\b")
_HEADING = re.compile(r"^(#{2,4})\s+(?:§\s*)?(" + _NUM + r")[.)]?\s", re.M)


@dataclass(frozen=True)
class Citation:
    """One citation: where it is, which file name it used, which sections, which label."""

    path: str
    line: int
    name: str
    sections: tuple[str, ...]
    label: str | None


def normalise(number: str) -> str:
    """``7c`` and ``7(c)`` are the same sub-part; returns ``7(c)``."""
    m = re.fullmatch(r"(\d+(?:\.\d+)*)\(?([a-z])?\)?", number)
    if not m:
        return number
    return m.group(1) + (f"({m.group(2)})" if m.group(2) else "")


def theory_sections(text: str) -> dict[str, str]:
    """Section number -> that section's text (heading to the next heading of the same or higher level)."""
    heads = [(m.start(), len(m.group(1)), normalise(m.group(2))) for m in _HEADING.finditer(text)]
    sections: dict[str, str] = {}
    for i, (start, level, number) in enumerate(heads):
        end = len(text)
        for later_start, later_level, _ in heads[i + 1:]:
            if later_level <= level:
                end = later_start
                break
        if number in sections:
            raise ValueError(f"{THEORY}: section {number} is defined twice")
        sections[number] = text[start:end]
    return sections


def _expand(spec: str) -> tuple[str, ...]:
    """Section numbers of one spec; a range a–b gives both ends (``1.4–1.5`` -> 1.4, 1.5)."""
    spec = spec.replace("\n", " ")
    numbers = [normalise(n) for n in _NUMS.findall(spec)]
    return tuple(dict.fromkeys(numbers))


def scanned_files(root: Path) -> list[Path]:
    """Every text file under SCAN (except caches and this checker's own patterns' examples)."""
    files: list[Path] = []
    for entry in SCAN:
        path = root / entry
        if path.is_file():
            files.append(path)
        elif path.is_dir():
            for p in sorted(path.rglob("*")):
                if p.is_file() and p.suffix in SUFFIXES and "__pycache__" not in p.parts:
                    files.append(p)
    return files


def find_citations(root: Path) -> tuple[list[Citation], list[tuple[str, int, str]]]:
    """All theory citations, and every other ``*.md`` mention ``(path, line, name)``."""
    citations: list[Citation] = []
    md_mentions: list[tuple[str, int, str]] = []
    for path in scanned_files(root):
        rel = path.relative_to(root).as_posix()
        if rel in EXAMPLES:
            continue
        text = path.read_text(encoding="utf-8", errors="replace")
        for m in _CITE.finditer(text):
            line = text.count("\n", 0, m.start()) + 1
            label = m.group("label")
            if label:
                label = re.sub(r"^,?\s*(?:table\s+)?", "", label)[1:-1]
            citations.append(Citation(rel, line, m.group("name"), _expand(m.group("spec") or ""), label))
        for m in _MD.finditer(text):
            name = m.group(1)
            if name.endswith((OLD_NAME, "theory.md")):
                continue
            md_mentions.append((rel, text.count("\n", 0, m.start()) + 1, name))
    return citations, md_mentions


def check(root: Path = REPO, strict: bool = False) -> tuple[list[str], list[Citation]]:
    """Problems (``path:line: message``) and the citations found."""
    theory_path = root / THEORY
    if not theory_path.is_file():
        raise FileNotFoundError(f"{theory_path} is missing: the citations have nothing to resolve to")
    sections = theory_sections(theory_path.read_text(encoding="utf-8"))
    citations, md_mentions = find_citations(root)
    problems: list[str] = []
    for c in citations:
        where = f"{c.path}:{c.line}"
        if c.name == OLD_NAME and strict:
            problems.append(f"{where}: cites {OLD_NAME}, which is not in the repository; cite {THEORY.as_posix()}")
            continue
        if c.name == "theory.md" and not c.path.startswith("docs/"):
            problems.append(f"{where}: cite the notes as {THEORY.as_posix()} (the path from the repository root)")
        for number in c.sections:
            if number not in sections:
                problems.append(f"{where}: {c.name} §{number} does not exist in {THEORY.as_posix()}")
        if c.label is not None:
            if not c.sections:
                problems.append(f"{where}: label \"{c.label}\" cited without a section number")
            elif not any(c.label.lower() in sections.get(n, "").lower() for n in c.sections):
                problems.append(
                    f"{where}: \"{c.label}\" does not occur in {THEORY.as_posix()} "
                    + ", ".join(f"§{n}" for n in c.sections))
    for rel, line, name in md_mentions:
        if name.startswith(GENERATED):
            continue
        if not ((root / name).is_file() or (root / rel).parent.joinpath(name).is_file()
                or ("/" not in name and any(root.rglob(name)))):  # a bare name: any file of that name
            problems.append(f"{rel}:{line}: cites {name}, which is not in the repository")
    return problems, citations


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--strict", action="store_true",
                        help=f"reject citations of {OLD_NAME} (not in the repository)")
    parser.add_argument("--list", action="store_true", help="print every citation found")
    parser.add_argument("--root", type=Path, default=REPO, help="repository root (default: this checkout)")
    args = parser.parse_args(argv)
    try:
        problems, citations = check(args.root, strict=args.strict)
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.list:
        for c in citations:
            label = f' "{c.label}"' if c.label else ""
            print(f"{c.path}:{c.line}: {c.name} {', '.join('§' + n for n in c.sections) or '(no section)'}{label}")
    for p in problems:
        print(p)
    old = sum(c.name == OLD_NAME for c in citations)
    print(f"{len(citations)} citations ({old} under the old name {OLD_NAME}), {len(problems)} problems",
          file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
