"""Generated code is fresh, and importing sipfbm never runs (or imports) the symbolic side."""

import subprocess
import sys


def test_generated_code_is_up_to_date():
    """`sipfbm codegen --check` regenerates in memory and compares with the committed file."""
    proc = subprocess.run([sys.executable, "-m", "sipfbm.cli", "codegen", "--check"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr


def test_check_detects_a_hand_edit(tmp_path):
    from sipfbm.symbolic import codegen

    text = codegen.GENERATED_PATH.read_text()
    edited = tmp_path / "_generated.py"
    edited.write_text(text.replace("out[0, 0] = ", "out[0, 0] = 1.0 + ", 1))
    ok, message = codegen.check(edited)
    assert not ok and "edited" in message


def test_import_does_not_pull_heavy_dependencies():
    code = (
        "import sys, sipfbm\n"
        "m = sipfbm.SIPFBM(sipfbm.Parameters())\n"
        "A, B = m.linearize()\n"
        "bad = [name for name in ('sympy', 'numba', 'matplotlib', 'mujoco') if name in sys.modules]\n"
        "print(','.join(bad))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == ""


def _hash_with(tmp_path, edit):
    """source_hash() of copies of the derivation's files (same names), model.py edited by ``edit``."""
    from sipfbm.symbolic import codegen

    copies = []
    for src in codegen._SOURCES:
        dst = tmp_path / src.name
        text = src.read_text(encoding="utf-8")
        dst.write_text(edit(text) if src.name == "model.py" else text, encoding="utf-8")
        copies.append(dst)
    return codegen.source_hash(tuple(copies))


def test_the_source_hash_ignores_docstrings_and_comments(tmp_path):
    from sipfbm.symbolic import codegen

    assert _hash_with(tmp_path, lambda t: t) == codegen.source_hash()
    doc = '"""Positions of all centres of mass and the pendulum\'s rotation and angular velocity."""'

    def reword(text):
        assert doc in text
        return text.replace(doc, '"""Reworded.\n\n    Parameters\n    ----------\n    none\n    """', 1) \
            .replace("# Symbols ---", "# The symbols, reworded ---", 1)

    assert _hash_with(tmp_path, reword) == codegen.source_hash()


def test_the_source_hash_changes_with_the_code_of_the_derivation(tmp_path):
    from sipfbm.symbolic import codegen

    expr = "pp = pb + Rp * sp.Matrix([0, 0, lcp])"

    def edit(text):
        assert expr in text
        return text.replace(expr, "pp = pb + Rp * sp.Matrix([0, 0, 2 * lcp])", 1)

    assert _hash_with(tmp_path, edit) != codegen.source_hash()


def test_code_of_keeps_strings_that_are_not_docstrings():
    from sipfbm.symbolic.codegen import code_of

    a = 'def f():\n    """doc."""\n    return "x"  # comment\n'
    assert code_of(a) == code_of("def f():\n    return 'x'\n")
    assert code_of(a) != code_of('def f():\n    """doc."""\n    return "y"\n')
    assert code_of('K = Kernel("m", "M(rho); out (6, 6).")') != code_of('K = Kernel("m", "M(rho).")')
    assert code_of('class A:\n    """Only a docstring."""\n') == code_of("class A:\n    pass\n")
