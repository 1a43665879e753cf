"""A user's controller (``module:factory``) cannot take a command down with it.

Whatever it does -- raise, return something that is no controller or no torque, call
``sys.exit``, recurse, run out of memory, print, or hang -- ``simulate``, ``run`` and
``benchmark`` answer in one line that names the controller and the user's own file, the
JSON on stdout stays JSON, and a real-time run stops safely with its log readable.
"""

import json
import time

import pytest

from sipfbm.cli.commands import main
from sipfbm.control import plugin
from sipfbm.control.plugin import ControllerError, PluginController
from sipfbm.analysis.readers import read_log

from . import hostile_factories

MODULE = "tests.controllers.hostile_factories"
SOURCE = hostile_factories.__file__

COMMANDS = {
    "simulate": ["simulate", "--controller", "{c}", "--t-final", "0.2", "--no-figures", "--out", "{d}/o", "--json"],
    # a generous watchdog: a slow plug-in (a deep recursion, a print per sample) on a loaded machine is not the point
    "run": ["run", "--controller", "{c}", "--duration", "0.2", "--log", "{d}/r.csv", "--watchdog-ms", "500", "--json"],
    "benchmark": ["benchmark", "{c}", "--runs-per-criterion", "1", "--criteria", "tilt", "--t-final", "0.05",
                  "--no-figure", "--json"],
}
# factory -> words of the one line (the factory's failures stop every command before it runs)
FACTORY_FAILURES = {
    "raising": "the factory failed: ZeroDivisionError: a bug in the factory",
    "a_string": "the factory returned str, not a controller",
    "a_dict": "the factory returned dict, not a controller",
    "a_generator": "the factory returned generator, not a controller",
    "recursing": "the factory failed: RecursionError",
    "out_of_memory": "the factory failed: MemoryError (out of memory)",
    "exiting": "the factory failed: it called sys.exit(3)",
}
# factory -> words of the failure of its controller's calls
CALL_FAILURES = {
    "call_raises": "failed: ValueError: bad sample",
    "call_exits": "failed: it called sys.exit(3)",
    "call_recurses": "failed: RecursionError",
    "reset_raises": "reset() failed: RuntimeError: reset is broken",
}


def run_cli(capsys, tmp_path, command, factory):
    code = main([a.format(c=f"{MODULE}:{factory}", d=tmp_path) for a in COMMANDS[command]])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return code, out, err


@pytest.mark.parametrize("factory", list(FACTORY_FAILURES))
@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_failing_factory_is_one_line_naming_it(capsys, tmp_path, command, factory):
    code, out, err = run_cli(capsys, tmp_path, command, factory)
    assert code == 2 and err.count("\n") == 1 and err.startswith("sipfbm: "), err
    assert f"{MODULE}:{factory}" in err and FACTORY_FAILURES[factory] in err
    if "failed" in FACTORY_FAILURES[factory]:
        assert f"(at {SOURCE}:" in err  # the user's own file and line
    assert out == ""


@pytest.mark.parametrize("factory", list(CALL_FAILURES))
@pytest.mark.parametrize("command", ["simulate", "benchmark"])
def test_a_failing_controller_stops_the_offline_commands_in_one_line(capsys, tmp_path, command, factory):
    code, out, err = run_cli(capsys, tmp_path, command, factory)
    assert code == 2 and err.count("\n") == 1, err
    assert f"{MODULE}:{factory}" in err and CALL_FAILURES[factory] in err and f"(at {SOURCE}:" in err


@pytest.mark.parametrize("factory", list(CALL_FAILURES) + ["call_returns_a_string"])
def test_a_failing_controller_stops_the_real_time_run_safely_with_its_log_readable(capsys, tmp_path, factory):
    code, out, err = run_cli(capsys, tmp_path, "run", factory)
    summary = json.loads(out)
    assert code == 1 and summary["stop_reason"] != "completed"
    if factory in CALL_FAILURES:
        assert f"{MODULE}:{factory}" in summary["stop_reason"] and CALL_FAILURES[factory] in summary["stop_reason"]
    if factory != "reset_raises":  # a reset that fails stops the run before the plant is opened: no rows
        read_log(tmp_path / "r.csv")  # readable, the refused command's row included
    assert err.count("\n") == 1  # the run's banner only


@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_plugins_prints_go_to_stderr_and_the_json_stays_json(capsys, tmp_path, command):
    code, out, err = run_cli(capsys, tmp_path, command, "printing")
    assert code == 0 or (command == "run" and code == 1), err  # a run may miss deadlines on a loaded machine
    json.loads(out)
    assert "hello from the factory" in err and "hello" not in out


def test_a_controller_that_hangs_is_stopped_and_named():
    hanging = PluginController(hostile_factories.call_hangs(None, 1e-3), f"{MODULE}:call_hangs", limit_s=0.2)
    hanging.reset()
    hanging(0.0, [0.0] * 8)  # the first call returns
    t0 = time.monotonic()
    with pytest.raises(ControllerError, match=r"call_hangs'.*did not return within 0.2 s"):
        hanging(0.001, [0.0] * 8)
    assert time.monotonic() - t0 < 60  # interrupted, not waited out (the bound is for a loaded machine)


def test_a_hanging_controller_ends_a_simulation(capsys, tmp_path, monkeypatch):
    monkeypatch.setattr(plugin, "CALL_LIMIT_S", 0.3)
    code = main(["simulate", "--controller", f"{MODULE}:call_hangs", "--t-final", "0.2", "--no-figures",
                 "--out", str(tmp_path / "o")])
    _, err = capsys.readouterr()
    assert code == 2 and err.count("\n") == 1 and "did not return within 0.3 s" in err, err
