"""The documentation site's structure: every tutorial and exercise page is in the site, every exercise's
folded answer checks itself, and CI builds the site.

The pages themselves are executed by the site's build (``bash scripts/docs.sh``, run by ``.ci/run``), not here:
this file only checks what a build would silently skip (a page left out of every toctree is built, warned
about only as an orphan, and an answer cell without an assert checks nothing).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
CELL = re.compile(r"```\{code-cell\}[^\n]*\n(.*?)```", re.S)


def _toctree_entries() -> set[str]:
    """Every document named in a toctree of docs/index.md or of the pages it includes (one level)."""
    entries: set[str] = set()
    for page in [DOCS / "index.md", *DOCS.glob("*/index.md")]:
        for block in re.findall(r"```\{toctree\}\n(.*?)```", page.read_text(), re.S):
            base = page.parent.relative_to(DOCS)
            for line in block.splitlines():
                line = line.strip()
                if line and not line.startswith(":"):
                    entries.add(str((base / line).as_posix()).removeprefix("./"))
    return entries


@pytest.mark.parametrize("page", sorted(p.relative_to(DOCS).with_suffix("").as_posix()
                                        for sub in ("tutorials", "exercises") for p in (DOCS / sub).glob("*.md")))
def test_page_is_in_the_site(page):
    assert page in _toctree_entries(), f"docs/{page}.md is in no toctree of docs/index.md"


def test_tutorial_pages_are_executed_notebooks():
    for page in (DOCS / "tutorials").glob("*.md"):
        text = page.read_text()
        assert text.startswith("---\nfile_format: mystnb"), f"{page.name}: not a MyST-NB page (it would not execute)"
        assert CELL.search(text), f"{page.name}: no code cell to execute"


def test_every_folded_answer_asserts_its_answer():
    pages = list((DOCS / "exercises").glob("*.md"))
    assert pages, "no exercise page"
    answers = [cell for page in pages for cell in CELL.findall(page.read_text()) if ":tags: [hide-cell]" in cell]
    assert len(answers) >= 4, f"{len(answers)} folded answers; the workbook has four questions"
    for cell in answers:
        assert re.search(r"^\s*assert ", cell, re.M), f"an answer that checks nothing:\n{cell[:300]}"


def test_ci_builds_the_site_after_the_tests():
    run = (ROOT / ".ci" / "run").read_text()
    commands = [line.strip() for line in run.splitlines() if line.strip() and not line.lstrip().startswith("#")]
    assert "bash scripts/docs.sh" in commands
    assert commands.index("bash scripts/docs.sh") > commands.index("bash scripts/test.sh")
    docs_sh = (ROOT / "scripts" / "docs.sh").read_text()
    assert "-W" in docs_sh and "linkcheck" in docs_sh, "the site builds with warnings as errors and checks its links"
