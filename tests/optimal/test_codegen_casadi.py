"""The generated CasADi module is fresh; hand edits and derivation changes are detected; imports stay light."""

import subprocess
import sys

import pytest


def test_casadi_generated_module_is_up_to_date():
    from sipfbm.symbolic import codegen_casadi

    ok, message = codegen_casadi.check()
    assert ok, message


def test_check_detects_a_hand_edit(tmp_path):
    from sipfbm.symbolic import codegen_casadi

    text = codegen_casadi.GENERATED_PATH.read_text()
    edited = tmp_path / "_casadi_generated.py"
    edited.write_text(text.replace("    x0 = ", "    x0 = 1.0 + ", 1))
    ok, message = codegen_casadi.check(edited)
    assert not ok and "edited" in message


def test_check_detects_a_changed_derivation(tmp_path, monkeypatch):
    from sipfbm.symbolic import codegen_casadi

    copies = []
    for src in codegen_casadi._SOURCES:
        dst = tmp_path / src.name
        text = src.read_text(encoding="utf-8")
        if src.name == "model.py":
            assert 'return P["mp"] * g * kinematics().pp[2]' in text
            text = text.replace('return P["mp"] * g * kinematics().pp[2]', 'return 2 * P["mp"] * g * kinematics().pp[2]')
        dst.write_text(text, encoding="utf-8")
        copies.append(dst)
    assert codegen_casadi.source_hash(tuple(copies)) != codegen_casadi.source_hash()
    monkeypatch.setattr(codegen_casadi, "_SOURCES", tuple(copies))
    monkeypatch.setattr(codegen_casadi.source_hash, "__defaults__", (tuple(copies),))
    ok, message = codegen_casadi.check()
    assert not ok and "stale" in message


def test_codegen_check_command_covers_the_casadi_module(monkeypatch, capsys):
    from sipfbm.cli.commands import main
    from sipfbm.symbolic import codegen_casadi

    monkeypatch.setattr(codegen_casadi, "check", lambda: (False, "_casadi_generated.py is stale (test)"))
    assert main(["codegen", "--check"]) == 1
    assert "_casadi_generated.py is stale (test)" in capsys.readouterr().err


def test_importing_sipfbm_optimal_does_not_import_casadi():
    code = ("import sys, sipfbm, sipfbm.optimal, sipfbm.optimal.plan, sipfbm.optimal.nmpc, sipfbm.optimal.tvlqr\n"
            "print('casadi' in sys.modules, 'sympy' in sys.modules)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["False", "False"]


def test_without_casadi_one_line_names_the_extra(tmp_path):
    code = ("import sys; sys.modules['casadi'] = None\n"
            "from sipfbm.cli.commands import main\n"
            "sys.exit(main(['plan', '97,127', '157,127', '-o', sys.argv[1]]))")
    out = tmp_path / "plan.npz"
    proc = subprocess.run([sys.executable, "-c", code, str(out)], capture_output=True, text=True)
    assert proc.returncode == 2 and not out.exists()
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "pip install 'sipfbm[optimal]'" in lines[0], proc.stderr
