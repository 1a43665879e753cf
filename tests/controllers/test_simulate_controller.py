"""``sipfbm simulate --controller SPEC``: any controller of the registry, a scenario's controller key, bad input."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from sipfbm.core import state as S
from sipfbm.cli.commands import main
from sipfbm.sim.trajectory import Trajectory

FACTORY = "tests.controllers.factories:python_dlqr"


def _simulate(tmp_path, name, *args):
    out = tmp_path / name
    code = main(["simulate", *args, "--no-figures", "--out", str(out), "--json"])
    return code, out


def _summary(out):
    return json.loads((out / "summary.json").read_text())


def test_the_learned_policy_balances_the_paper_experiment(tmp_path, capsys):
    code, out = _simulate(tmp_path, "ppo", "paper-experiment", "--controller", "ppo", "--t-final", "4")
    assert code == 0
    summary = _summary(out)
    assert summary["controller"] == "ppo" and summary["gains"] is None
    traj = Trajectory.from_csv(out / "trajectory.csv")
    assert summary["status"] == "completed" and traj.t[-1] == pytest.approx(4.0, abs=2e-3)
    last = traj.t >= 3.0  # balanced at the end: the tilt over the last second stays small
    assert np.degrees(np.abs(traj.z[last][:, [S.PHI, S.THETA]])).max() < 1.0


def test_a_module_factory_runs_from_python_and_gives_the_trajectory_of_the_same_gains(tmp_path, capsys):
    """The factory evaluates the discrete LQR in Python; --gains dlqr runs the same gains on the compiled path."""
    code, out = _simulate(tmp_path, "factory", "paper-experiment", "--controller", FACTORY, "--t-final", "1")
    assert code == 0
    code, ref = _simulate(tmp_path, "dlqr", "paper-experiment", "--gains", "dlqr", "--t-final", "1")
    assert code == 0
    mine, theirs = Trajectory.from_csv(out / "trajectory.csv"), Trajectory.from_csv(ref / "trajectory.csv")
    assert mine.t.shape == theirs.t.shape
    np.testing.assert_allclose(mine.z, theirs.z, atol=1e-9)
    np.testing.assert_allclose(mine.tau, theirs.tau, atol=1e-7)
    summary = _summary(out)
    assert summary["controller"] == FACTORY
    assert summary["controller_summary"]["calls"] in (1000, 1001)  # one call per 1 ms sample of 1 s


def test_a_sampled_controller_in_a_continuous_scenario_runs_at_1_ms_and_says_so(tmp_path, capsys):
    code, out = _simulate(tmp_path, "cont", "paper-simulation", "--controller", FACTORY, "--t-final", "0.5")
    assert code == 0
    summary = _summary(out)
    assert summary["dt"] == 0.001 and "continuous" in summary["controller_note"]


def test_the_lqr_names_through_controller_are_the_gains(tmp_path, capsys):
    code, a = _simulate(tmp_path, "a", "paper-simulation", "--controller", "lqr", "--t-final", "0.5")
    assert code == 0
    code, b = _simulate(tmp_path, "b", "paper-simulation", "--gains", "lqr", "--t-final", "0.5")
    assert code == 0
    np.testing.assert_array_equal(Trajectory.from_csv(a / "trajectory.csv").z,
                                  Trajectory.from_csv(b / "trajectory.csv").z)
    assert _summary(a)["gains"] == "lqr" and _summary(a)["dt"] is None  # still the continuous simulation


def _scenario(tmp_path, extra: str) -> str:
    path = tmp_path / "mine.toml"
    path.write_text('description = "a test"\nt_final = 0.5\ndt = 0.001\n'
                    'z0_deg = [0.0, 1.0, -1.0, 90.0, 0.0, 0.0, 0.0, 0.0]\n' + extra)
    return str(path)


def test_a_scenario_names_its_controller_and_the_command_line_overrides_it(tmp_path, capsys):
    path = _scenario(tmp_path, f'controller = "{FACTORY}"\n')
    allow = "--allow-scenario-code"  # the file names code to import (tests/test_scenario_code.py)
    assert _simulate(tmp_path, "file", path, allow)[0] == 0
    assert _summary(tmp_path / "file")["controller"] == FACTORY
    assert _simulate(tmp_path, "cli", path, allow, "--controller", "ppo")[0] == 0
    assert _summary(tmp_path / "cli")["controller"] == "ppo"
    assert _simulate(tmp_path, "gains", path, allow, "--gains", "paper")[0] == 0
    assert _summary(tmp_path / "gains")["controller"] == "paper"


def test_a_scenario_clips_a_built_controller_to_its_torque_limit(tmp_path, capsys):
    """A 15 deg start needs far more than 0.05 N m from the LQR: the clip must show in every torque."""
    path = tmp_path / "clip.toml"
    path.write_text(f't_final = 0.3\ndt = 0.001\ntau_limit = 0.05\ncontroller = "{FACTORY}"\n'
                    'z0_deg = [0.0, 15.0, 0.0, 90.0, 0.0, 0.0, 0.0, 0.0]\n')
    code, out = _simulate(tmp_path, "clip", str(path), "--allow-scenario-code")
    assert code == 0
    tau = Trajectory.from_csv(out / "trajectory.csv").tau
    assert np.abs(tau).max() == pytest.approx(0.05, abs=1e-12)


def _refused(capsys, tmp_path, out, code):
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and err.startswith("sipfbm: ") and "Traceback" not in err
    assert not out.exists()
    return err


@pytest.mark.parametrize("args, words", [
    (["--controller", "nope"], "unknown controller 'nope'"),
    (["--controller", "no.such.module:f"], "cannot import"),
    (["--controller", "tests.controllers.factories:missing"], "no callable 'missing'"),
    (["--controller", "tests.controllers.factories:not_a_controller"], "not a controller"),
    (["--controller", "tests.controllers.factories:failing"], "the factory failed"),
    (["--controller", "ppo", "--gains", "lqr"], "not both"),
    (["--controller", "ppo", "--plan", "p.npz"], "no gains or controller"),
])
def test_bad_controller_options_are_one_line_and_write_nothing(tmp_path, capsys, args, words):
    code, out = _simulate(tmp_path, "bad", "paper-experiment", *args)
    err = _refused(capsys, tmp_path, out, code)
    assert words in err


def test_a_scenario_with_both_gains_and_controller_is_refused(tmp_path, capsys):
    path = _scenario(tmp_path, 'gains = "lqr"\ncontroller = "ppo"\n')
    code, out = _simulate(tmp_path, "both", path)
    assert "not both" in _refused(capsys, tmp_path, out, code)


def test_a_scenario_with_an_unknown_controller_names_the_key(tmp_path, capsys):
    path = _scenario(tmp_path, 'controller = "nope"\n')
    code, out = _simulate(tmp_path, "unknown", path)
    err = _refused(capsys, tmp_path, out, code)
    assert "key 'controller'" in err and "nope" in err


def test_a_tracking_scenario_refuses_another_controller(tmp_path, capsys):
    code, out = _simulate(tmp_path, "track", "track-circle", "--controller", "ppo")
    assert "tracking scenario" in _refused(capsys, tmp_path, out, code)


def test_a_plan_file_that_is_not_a_plan_is_refused(tmp_path, capsys):
    bogus = tmp_path / "p.npz"
    bogus.write_text("not a plan")
    code, out = _simulate(tmp_path, "bogus", "paper-experiment", "--plan", str(bogus))
    assert "not a sipfbm plan file" in _refused(capsys, tmp_path, out, code)
    other = tmp_path / "other.npz"
    np.savez(other, t=np.arange(3.0))
    code, out = _simulate(tmp_path, "other", "paper-experiment", "--plan", str(other))
    assert "plan file" in _refused(capsys, tmp_path, out, code)


def _rest_plan(params):
    """A plan that stays at the paper's equilibrium (written without IPOPT), for the given rig."""
    from sipfbm.optimal.plan import Plan, PlanOptions

    n = 4
    z = np.tile(S.PAPER_EQUILIBRIUM, (n + 1, 1))
    base = (0.127, 0.127)
    return Plan(np.linspace(0.0, 0.2, n + 1), z, np.zeros((n, 2)), "Solve_Succeeded", "effort", 0.0, base, base,
                PlanOptions(), 1, params.as_array())


def test_a_plan_for_other_parameters_is_refused_naming_the_parameter(tmp_path, capsys):
    import dataclasses

    from sipfbm.core.params import Parameters

    p = Parameters()
    heavier = dataclasses.replace(p, mp=p.mp * 1.1)
    path = _rest_plan(heavier).save(tmp_path / "heavy.npz")
    code, out = _simulate(tmp_path, "heavy", "paper-experiment", "--plan", str(path))
    err = _refused(capsys, tmp_path, out, code)
    assert "other parameters" in err and "mp" in err
    assert math.isclose(p.mp * 1.1, heavier.mp)


def test_without_casadi_a_plan_says_what_to_install_and_writes_nothing(tmp_path, capsys, monkeypatch):
    import sys

    from sipfbm.core.params import Parameters

    path = _rest_plan(Parameters()).save(tmp_path / "rest.npz")
    monkeypatch.setitem(sys.modules, "casadi", None)  # `import casadi` now raises ImportError
    code, out = _simulate(tmp_path, "nocasadi", "paper-experiment", "--plan", str(path))
    assert "pip install 'sipfbm[optimal]'" in _refused(capsys, tmp_path, out, code)
    log = tmp_path / "run.csv"
    assert main(["run", "--plan", str(path), "--duration", "1", "--log", str(log), "--rt-priority", "0"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "pip install 'sipfbm[optimal]'" in err and not log.exists()


def test_the_benchmark_and_the_commands_share_one_registry():
    from sipfbm.scenario import controllers as old
    from sipfbm.scenario import controllers as registry

    assert old.CONTROLLERS is registry.CONTROLLERS and old.build is registry.build
