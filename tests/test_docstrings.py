"""Every public callable of every module of the package is documented, numpydoc style (after
python-control's control/tests/docstrings_test.py).

The rule
--------
* Every module of ``sipfbm`` (found with pkgutil, imported by name, so that a function
  re-exported under its module's name does not hide the module) is checked, except
  ``numeric_generated`` (generated code, documented by its header) and modules whose optional
  dependencies are missing (reported as skips, with the dependency).
* Public means a name not starting with ``_`` that is defined in that module (its
  ``__module__``); numba-compiled functions are checked through their Python function.
  Checked: functions, classes, and the public methods (plain, class and static) of
  public classes.
* Each has a docstring, and every parameter of its signature except ``self``/``cls``
  appears in it as a ``name :`` line: a line starting with the name, or with several
  comma-separated names (``t_final, dt :``), followed by `` :``. ``*args``/``**kwargs``
  may be written ``*args :``/``**kwargs :`` or bare.
* A class documents its constructor's parameters in its own docstring. For dataclasses
  and NamedTuples those are the fields: the same ``name :`` lines, in an Attributes (or
  Parameters) section; ``#:`` comments do not count. Enums and Protocols have no
  constructor of their own to document.

All gaps are reported in one failure, one ``module.qualname: missing name`` per line.
"""

from __future__ import annotations

import enum
import importlib
import inspect
import pkgutil
import re
import typing

import pytest

import sipfbm

SKIP_MODULES = {"sipfbm.model.numeric_generated": "generated code, documented by its header (codegen --check)"}
_NAMES_LINE = re.compile(r"^\s*(\*{0,2}\w+(?:\s*,\s*\*{0,2}\w+)*)\s*:(?:\s|$)")


def _walk() -> tuple[list, dict[str, str]]:
    modules, skipped = [sipfbm], {}
    for info in pkgutil.walk_packages(sipfbm.__path__, prefix="sipfbm."):
        name = info.name
        if name in SKIP_MODULES or name.endswith(".__main__"):
            skipped.setdefault(name, SKIP_MODULES.get(name, "running it would start the CLI"))
            continue
        try:
            modules.append(importlib.import_module(name))
        except ModuleNotFoundError as exc:
            root = (exc.name or "").split(".")[0]
            if root == "sipfbm" or not root:
                raise
            skipped[name] = f"needs the optional dependency {root!r}, which is not installed"
    return modules, skipped


MODULES, SKIPPED = _walk()


def documented_names(doc: str) -> set[str]:
    """The names of the ``name :`` lines of a docstring (``a, b :`` gives both), without stars."""
    names = set()
    for line in doc.splitlines():
        m = _NAMES_LINE.match(line)
        if m:
            names.update(n.strip().lstrip("*") for n in m.group(1).split(","))
    return names


def _python_function(obj):
    """The plain function behind a numba dispatcher, classmethod or staticmethod; else ``obj``."""
    if isinstance(obj, (classmethod, staticmethod)):
        obj = obj.__func__
    return getattr(obj, "py_func", obj)


def _constructor(cls) -> inspect.Signature | None:
    """The signature of the constructor a class defines in the package (its own or a base's)."""
    if issubclass(cls, enum.Enum) or getattr(cls, "_is_protocol", False):
        return None
    for klass in cls.__mro__:
        if not klass.__module__.startswith("sipfbm"):
            return None  # inherits object's, Exception's, ... : nothing of its own to document
        if "__init__" in vars(klass) or "__new__" in vars(klass):
            return inspect.signature(cls)
    return None  # pragma: no cover


def _missing(doc: str, signature: inspect.Signature | None) -> list[str]:
    if signature is None:
        return []
    have = documented_names(doc)
    return [p.name for p in signature.parameters.values()
            if p.name not in ("self", "cls") and p.name not in have]


def public_callables():
    """(qualified name, docstring, signature or None) of every public callable checked."""
    for module in MODULES:
        for name, obj in vars(module).items():
            func = _python_function(obj)
            if name.startswith("_") or getattr(func, "__module__", None) != module.__name__:
                continue
            where = f"{module.__name__}.{name}"
            if inspect.isclass(obj):
                yield where, inspect.getdoc(obj), _constructor(obj)
                for mname, meth in vars(obj).items():
                    mfunc = _python_function(meth)
                    if not mname.startswith("_") and inspect.isfunction(mfunc):
                        yield f"{where}.{mname}", inspect.getdoc(mfunc), inspect.signature(mfunc)
            elif inspect.isfunction(func) and not isinstance(obj, typing.TypeVar):
                yield where, inspect.getdoc(func), inspect.signature(func)


def docstring_gaps() -> list[str]:
    gaps = []
    for module in MODULES:
        if not (module.__doc__ or "").strip():
            gaps.append(f"{module.__name__}: no module docstring")
    for where, doc, signature in public_callables():
        if not doc:
            gaps.append(f"{where}: no docstring")
            continue
        gaps.extend(f"{where}: missing {arg}" for arg in _missing(doc, signature))
    return gaps


def test_every_public_callable_is_documented_with_its_arguments():
    gaps = docstring_gaps()
    assert not gaps, f"{len(gaps)} docstring gaps (numpydoc 'name :' lines):\n" + "\n".join(gaps)


@pytest.mark.parametrize("name", sorted(SKIPPED))
def test_modules_not_checked(name):
    pytest.skip(f"{name} not checked: {SKIPPED[name]}")


def test_the_walk_finds_the_modules_and_the_rule_reads_numpydoc():
    names = {m.__name__ for m in MODULES}
    assert {"sipfbm.model.kinematics", "sipfbm.core.params", "sipfbm.realtime.calibration"} <= names
    assert documented_names("Parameters\n----------\nt_final, dt : float\n    s.\n*args : tuple\nx: int\n") == {
        "t_final", "dt", "args", "x"}
    assert documented_names("Returns\n-------\n(xb, yb) : tuple\n") == set()
    assert _missing("q1 : float", inspect.signature(lambda q1, q2: None)) == ["q2"]


def test_the_package_docstring_names_the_paper():
    assert "Soto" in sipfbm.__doc__ and "10.5772/60027" in sipfbm.__doc__
