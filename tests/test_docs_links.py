"""Docs pages cited anywhere exist: in code comments and docstrings, the README, the Makefile,
the benchmarks and the tools, every ``docs/....md`` path names a file of the repository; and no
code or user document carries issue numbers or dates (a dated line belongs in a results page's
JSON)."""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
CITED = re.compile(r"docs/[\w./-]+\.md")
#: where code and user text live (results pages are generated and carry their own provenance)
SOURCES = [
    *sorted((REPO / "src").rglob("*.py")),
    *sorted((REPO / "benchmarks").glob("*.py")),
    *sorted((REPO / "benchmarks" / "_bench").glob("*.py")),
    *sorted(p for p in (REPO / "tools").rglob("*.py") if "node_modules" not in p.parts),
    *sorted((REPO / "tests").rglob("*.py")),
    REPO / "README.md",
    REPO / "Makefile",
    *sorted(p for p in (REPO / "docs").rglob("*.md") if "results" not in p.parts),
]
ISSUE = re.compile(r"\bissue\s+#?\d+", re.IGNORECASE)
DATE = re.compile(r"\b20\d\d-[01]\d-[0-3]\d\b")


def test_every_docs_page_cited_in_code_or_text_exists():
    missing = []
    for path in SOURCES:
        if path == Path(__file__):
            continue
        for cited in CITED.findall(path.read_text()):
            if not (REPO / cited.rstrip(".")).is_file():
                missing.append(f"{path.relative_to(REPO)}: {cited}")
    assert not missing, "cited docs pages that do not exist:\n" + "\n".join(missing)


def test_no_code_or_user_document_carries_issue_numbers_or_dates():
    found = []
    for path in SOURCES:
        if path == Path(__file__):
            continue
        for number, line in enumerate(path.read_text().splitlines(), 1):
            # another project's issue tracker, cited as a source, is a reference, not ours
            if ISSUE.search(line) and "their repository" not in line:
                found.append(f"{path.relative_to(REPO)}:{number}: {line.strip()}")
            if DATE.search(line):
                found.append(f"{path.relative_to(REPO)}:{number}: {line.strip()}")
    assert not found, "issue numbers or dates:\n" + "\n".join(found)
