"""The map stays true: docs/layout.md lists every module of the package, and only modules that exist."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "src" / "sipfbm"


def _listed() -> set[str]:
    text = (ROOT / "docs" / "layout.md").read_text(encoding="utf-8")
    block = text[text.index("```\nsrc/sipfbm/"):]
    return set(re.findall(r"^\s+([\w/]+\.py)\s", block, flags=re.MULTILINE))


def test_every_module_is_on_the_map():
    modules = {str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py")}
    missing = sorted(modules - _listed())
    assert not missing, f"docs/layout.md does not list: {missing}"


def test_every_module_on_the_map_exists():
    stale = sorted(m for m in _listed() if not (PACKAGE / m).is_file())
    assert not stale, f"docs/layout.md lists modules that do not exist: {stale}"
