"""Every numeric option of every command, driven with NaN, infinities, -1, 0 and a huge value.

The options are read from the command tree itself, so an option added later is covered
without editing this file. Each value is either accepted (the command runs: exit 0, or 1
for a run that stops) or refused with one line on stderr and exit 2; never a traceback,
a hang, or NaN/Infinity printed.
"""

import contextlib
import io
import signal

import click
import pytest

from sipfbm.cli.commands import cli, main

#: Arguments under which each command finishes quickly when the option's value is fine.
BASE = {
    "gains": ["gains"],
    "simulate": ["simulate", "--no-figures", "--out", "{D}/o"],
    "sweep": ["sweep", "--runs", "2", "--t-final", "0.05"],
    # comedi without --calibration: every option is checked, then this one error (no loop, no log)
    "run": ["run", "--plant", "comedi", "--log", "{D}/never.csv"],
    "animate": ["animate", "{LOG}", "-o", "{D}/a.html"],
    "export mjcf": ["export", "mjcf", "-o", "{D}/m.xml"],
    "track": ["track", "circle", "--t-final", "0.05", "--out", "{D}/o"],
    "workspace": ["workspace", "--resolution", "5", "-o", "{D}/o"],
    "benchmark": ["benchmark", "--runs-per-criterion", "1", "--criteria", "tilt", "--t-final", "0.05", "--no-figure"],
    "roa": ["roa", "--grid", "3", "--samples", "2", "--t-final", "0.05"],
    "plan": ["plan", "127,127", "137,127", "--intervals", "10", "-o", "{D}/p.npz"],
    "identify": ["identify", "{LOG}"],
}
#: Commands whose numeric options are covered elsewhere or that run for minutes with any value.
ELSEWHERE = {"compile": "compiles every kernel (its --jobs is an IntRange)",
             "kinematics direct": "positional numbers: test_kinematics_numbers_are_checked",
             "kinematics inverse": "positional numbers: test_kinematics_numbers_are_checked"}
FLOATS = ["nan", "inf", "-inf", "-1", "0", "1e-320", "1e308"]
INTEGERS = ["-1", "0", "100000000000000000000"]


def _commands(group=cli, path=()):
    for name, sub in group.commands.items():
        if isinstance(sub, click.Group):
            yield from _commands(sub, path + (name,))
        else:
            yield " ".join(path + (name,)), sub


def _numeric_options():
    for name, command in _commands():
        for param in command.params:
            kind = param.type.name
            if isinstance(param, click.Option) and kind in ("float", "integer", "float range", "integer range"):
                opt = max(param.opts, key=len)
                for value in FLOATS if "float" in kind else INTEGERS:
                    yield name, opt, param.nargs, value


CASES = list(_numeric_options())


def test_every_command_with_numeric_options_is_driven_here():
    missing = {name for name, *_ in CASES} - set(BASE) - set(ELSEWHERE)
    assert missing == set()


class _Hang(Exception):
    pass


def _run(args, limit_s=120):
    def hang(*_):
        raise _Hang

    old = signal.signal(signal.SIGALRM, hang)
    out, err = io.StringIO(), io.StringIO()
    signal.alarm(limit_s)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(args)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    return code, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def log(tmp_path_factory):
    """An excited 6 s run: a log that identify, plot and animate take."""
    out = tmp_path_factory.mktemp("log")
    code, _, err = _run(["simulate", "paper-experiment", "--gains", "lqr", "--excite",
                         "multisine,amplitude=0.15,band=0.5-4,phases=random,seed=1", "--t-final", "6",
                         "--no-figures", "--out", str(out)])
    assert code == 0, err
    return out / "trajectory.csv"


@pytest.mark.parametrize("command, option, nargs, value", [c for c in CASES if c[0] in BASE],
                         ids=[f"{c[0]} {c[1]} {c[3]}" for c in CASES if c[0] in BASE])
def test_a_numeric_option_is_accepted_or_refused_in_one_line(tmp_path, log, command, option, nargs, value):
    if command == "plan":
        pytest.importorskip("casadi", reason="plan needs the [optimal] extra (CasADi)")
    args = [a.format(D=tmp_path, LOG=log) for a in BASE[command]] + [option] + [value] * nargs
    code, out, err = _run(args)
    assert "Traceback" not in err
    assert code in (0, 1, 2), (code, err)
    if code == 2:
        assert err.startswith("sipfbm: ") and err.count("\n") == 1, err
    for word in ("NaN", "Infinity", " nan ", " inf "):
        assert word not in out, out


@pytest.mark.parametrize("kind", ["direct", "inverse"])
@pytest.mark.parametrize("value", FLOATS)
def test_kinematics_numbers_are_checked(kind, value):
    code, out, err = _run(["kinematics", kind, value, "1.5"])
    assert "Traceback" not in err and code in (0, 2), err
    if code == 2:
        assert err.startswith("sipfbm: ") and err.count("\n") == 1, err
    for word in ("NaN", "Infinity", "nan", "inf"):
        assert word not in out, out
