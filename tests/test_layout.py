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


# ---- the contract between the rooms (the first-level packages of sipfbm) -------------------------

import ast  # noqa: E402
from collections import defaultdict  # noqa: E402
from functools import lru_cache  # noqa: E402


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _room(module: str) -> str:
    """The first-level package a module lives in ("" for the package's root)."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


@lru_cache(maxsize=1)
def _imports() -> tuple[tuple[str, str, str | None, bool], ...]:
    """(importer, imported module, imported name or None, at module level) for every sipfbm import."""
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    found = []
    for module, path in modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"))
        top = {id(node) for node in tree.body}
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                assert node.level == 0, f"{module}: relative import (the package imports absolutely)"
                if not (node.module or "").startswith("sipfbm"):
                    continue
                for alias in node.names:
                    sub = f"{node.module}.{alias.name}"
                    target, name = (sub, None) if sub in modules else (node.module, alias.name)
                    found.append((module, target, name, id(node) in top))
            elif isinstance(node, ast.Import):
                found += [(module, a.name, None, id(node) in top) for a in node.names if a.name.startswith("sipfbm")]
    return tuple(found)


def test_no_room_imports_another_rooms_internals():
    private = sorted(
        f"{a} imports {b}" + (f".{n}" if n else "")
        for a, b, n, _ in _imports()
        if _room(a) != _room(b)
        and (any(part.startswith("_") for part in b.split(".")[1:] if part != "__init__")
             or (n is not None and n.startswith("_") and not n.startswith("__"))))
    assert not private, private


def test_the_rooms_import_each_other_without_a_cycle():
    graph = defaultdict(set)
    for a, b, _, at_top in _imports():
        if at_top and _room(a) and _room(b) and _room(a) != _room(b):
            graph[_room(a)].add(_room(b))
    done, path = set(), []

    def visit(room):
        assert room not in path, f"import cycle between rooms: {' -> '.join(path[path.index(room):] + [room])}"
        if room in done:
            return
        path.append(room)
        for other in sorted(graph[room]):
            visit(other)
        path.pop()
        done.add(room)

    for room in sorted(graph):
        visit(room)


def test_the_runtime_never_imports_the_offline_simulator():
    offenders = sorted(f"{a} imports {b}" for a, b, _, _ in _imports() if _room(a) == "realtime" and _room(b) == "sim")
    assert not offenders, offenders


def test_the_model_imports_no_simulator_controller_or_command_line():
    allowed = {"core": {"core"}, "model": {"core", "model", "engine"}}
    offenders = sorted(f"{a} imports {b}" for a, b, _, _ in _imports()
                       if _room(a) in allowed and _room(b) not in allowed[_room(a)])
    assert not offenders, offenders


def test_the_package_root_holds_only_the_public_entry():
    loose = sorted(p.name for p in PACKAGE.iterdir() if p.is_file() and p.name not in {"__init__.py", "py.typed"})
    assert not loose, f"modules in the package's root (they belong in a room): {loose}"
