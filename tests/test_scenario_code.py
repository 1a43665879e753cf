"""A scenario file is data: naming ``package.module:factory`` in it runs no code unless the user allows it.

The module below leaves a marker file when it is imported, so each test sees whether any of
its code ran, not only what the command printed.
"""

import sys
import textwrap

import pytest

from sipfbm.scenario import spec as scenario
from sipfbm.cli.commands import main
from sipfbm.scenario.spec import ScenarioError


def one_line(code, err):
    return code == 2 and err.startswith("sipfbm: ") and err.count("\n") == 1 and "Traceback" not in err


@pytest.fixture
def planted(tmp_path, monkeypatch):
    """A scenario file naming a controller in a module that writes ``ran`` when imported."""
    name = f"planted_{tmp_path.name.replace('-', '_')}"  # a new module per test: imports are cached
    marker = tmp_path / "ran"
    (tmp_path / f"{name}.py").write_text(textwrap.dedent(f"""
        import pathlib
        pathlib.Path({str(marker)!r}).write_text("imported")
        from sipfbm.control import design_controller

        def factory(params, dt):
            return design_controller("dlqr", params, dt)
    """))
    monkeypatch.syspath_prepend(str(tmp_path))
    path = tmp_path / "s.toml"
    path.write_text(f'z0_deg = [0, 5, -5, 90, 0, 0, 0, 0]\ndt = 0.001\nt_final = 0.2\ncontroller = "{name}:factory"\n')
    yield path, marker, name
    sys.modules.pop(name, None)


def test_the_library_refuses_code_in_a_scenario_file_and_runs_none(planted):
    path, marker, _ = planted
    with pytest.raises(ScenarioError, match="allow-scenario-code"):
        scenario.load(path)
    assert not marker.exists()


@pytest.mark.parametrize("args", [
    ["simulate", "{s}", "--out", "{o}", "--no-figures"],
    ["run", "--scenario", "{s}", "--duration", "0.1", "--log", "{o}.csv"],
    ["animate", "{s}", "-o", "{o}.html"],
])
def test_every_command_that_reads_a_scenario_refuses_its_code_in_one_line(capsys, tmp_path, planted, args):
    path, marker, _ = planted
    code = main([a.format(s=path, o=tmp_path / "out") for a in args])
    out, err = capsys.readouterr()
    assert one_line(code, err), err
    assert "would import and run code" in err and "--allow-scenario-code" in err
    assert not marker.exists()
    assert not list(tmp_path.glob("out*"))


def test_the_environment_refuses_code_in_its_scenario_file(planted):
    pytest.importorskip("gymnasium", reason="the environments need the [rl] extra (Gymnasium)")
    import gymnasium

    import sipfbm.envs  # noqa: F401 - registers sipfbm/Balance-v0

    path, marker, _ = planted
    with pytest.raises(ScenarioError, match="would import and run code"):
        gymnasium.make("sipfbm/Balance-v0", scenario=str(path))
    assert not marker.exists()


def test_allowed_on_the_command_line_the_scenarios_controller_runs(capsys, tmp_path, planted):
    path, marker, _ = planted
    code = main(["simulate", str(path), "--allow-scenario-code", "--out", str(tmp_path / "out"), "--no-figures",
                 "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert marker.exists()
    assert '"status": "completed"' in out


def test_the_same_controller_named_on_the_command_line_needs_no_permission(capsys, tmp_path, planted):
    path, marker, name = planted
    path.write_text("z0_deg = [0, 5, -5, 90, 0, 0, 0, 0]\ndt = 0.001\nt_final = 0.2\n")
    code = main(["simulate", str(path), "--controller", f"{name}:factory", "--out", str(tmp_path / "out"),
                 "--no-figures"])
    _, err = capsys.readouterr()
    assert code == 0, err
    assert marker.exists()
