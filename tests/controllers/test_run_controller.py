"""``sipfbm run --plant sim --controller SPEC``: the learned policy, a module's factory and the NMPC on the
simulated rig (a separate process, on a socket pair), and bad input refused before anything is touched.

The loop runs with ordinary scheduling (``--rt-priority 0``) on a shared machine, where a cycle can start
20 ms late (the default watchdog trips on that): the runs here give the watchdog 200 ms, and the physical
checks are on the pendulum (balanced, final tilt), never on timing.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from sipfbm.cli.commands import main

FACTORY = "tests.controllers.factories:python_dlqr"


def _run(tmp_path, capsys, *args, duration="2"):
    log = tmp_path / "run.csv"
    code = main(["run", "--duration", duration, "--log", str(log), "--rt-priority", "0", "--watchdog-ms", "200",
                 "--json", *args])
    summary = json.loads(capsys.readouterr().out)
    assert code == 0, f"the run stopped: {summary['stop_reason']} ({summary.get('timing_warning')})"
    return code, summary, log


def _tilts_deg(log):
    rows = np.genfromtxt(log, delimiter=",", names=True)
    return np.degrees(np.maximum(np.abs(rows["phi"]), np.abs(rows["theta"])))


def test_the_learned_policy_balances_the_simulated_rig(tmp_path, capsys):
    """paper-experiment starts 0.5 deg off and has no knocks in 3 s: the policy must hold it upright."""
    code, summary, log = _run(tmp_path, capsys, "--controller", "ppo", duration="3")
    assert code == 0 and summary["stop_reason"] == "completed" and summary["balanced"]
    assert summary["controller"] == "ppo"
    tilt = _tilts_deg(log)  # the log's own (measured, quantized) readings
    assert tilt[-200:].max() < 1.0 and tilt.max() < 3.0
    side = json.loads(log.with_name(log.name + ".json").read_text())
    assert side["run"]["controller"] == "ppo" and side["run"]["gains"] is None


def test_a_module_factory_balances_the_simulated_rig_and_reports_its_summary(tmp_path, capsys):
    code, summary, log = _run(tmp_path, capsys, "--controller", FACTORY)
    assert code == 0 and summary["balanced"] and summary["controller"] == FACTORY
    assert _tilts_deg(log)[-200:].max() < 1.0
    calls = summary["controller_summary"]["calls"]
    assert calls == summary["cycles"]  # one call per cycle that sent a command, none other (warm-up reset)


def test_the_nmpc_on_the_simulated_rig_reports_its_solve_times(tmp_path, capsys):
    pytest.importorskip("casadi", reason="the NMPC needs CasADi (the [optimal] extra)")
    # Each solve runs inside the 1 kHz cycle (2-15 ms here): the first after the reset rolls the LQR out over the
    # horizon (8-25 ms on a loaded machine), more than the default 20 ms watchdog (_run gives it 200 ms).
    code, summary, log = _run(tmp_path, capsys, "--controller", "nmpc", duration="1")
    assert code == 0 and summary["balanced"]
    own = summary["controller_summary"]
    assert own["variant"] == "rti" and own["solves"] >= 20  # one a 10 ms period, whatever cycles were skipped
    assert 0 < own["p50_ms"] <= own["p99_ms"] <= own["worst_ms"]
    assert own["fallbacks"] == own["late"] + own["failed"]
    side = json.loads(log.with_name(log.name + ".json").read_text())
    assert side["summary"]["controller_summary"]["solves"] == own["solves"]


def test_the_text_summary_has_the_solve_line(tmp_path, capsys):
    pytest.importorskip("casadi", reason="the NMPC needs CasADi (the [optimal] extra)")
    log = tmp_path / "run.csv"
    assert main(["run", "--duration", "0.5", "--log", str(log), "--rt-priority", "0", "--controller", "nmpc",
                 "--watchdog-ms", "200"]) == 0
    out = capsys.readouterr().out
    assert "solves" in out and "p99" in out and "LQR fallbacks" in out


@pytest.mark.parametrize("args, words", [
    (["--controller", "nope"], "--controller: unknown controller 'nope'"),
    (["--controller", "ppo", "--gains", "lqr"], "not both"),
    (["--controller", "ppo", "--plan", "x.npz"], "no gains or controller"),
    (["--plan", "x.npz"], "not a sipfbm plan file"),
    (["--scenario", "track-circle", "--controller", "ppo"], "tracking scenario"),
])
def test_bad_controller_options_are_one_line_and_touch_nothing(tmp_path, capsys, args, words, monkeypatch):
    monkeypatch.chdir(tmp_path)
    log = tmp_path / "run.csv"
    code = main(["run", "--duration", "1", "--log", str(log), "--rt-priority", "0", *args])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and words in err and "Traceback" not in err
    assert not log.exists() and not log.with_name(log.name + ".json").exists()


def test_run_takes_the_scenario_files_controller_and_the_command_line_overrides_it(tmp_path, capsys):
    path = tmp_path / "mine.toml"
    path.write_text(f't_final = 2.0\ndt = 0.001\ncontroller = "{FACTORY}"\n'
                    'z0_deg = [0.0, 1.0, 0.0, 90.0, 0.0, 0.0, 0.0, 0.0]\n')
    _, summary, log = _run(tmp_path, capsys, "--scenario", str(path), "--allow-scenario-code", duration="1")
    assert summary["controller"] == FACTORY and summary["controller_summary"]["calls"] == summary["cycles"]
    assert _tilts_deg(log)[0] == pytest.approx(1.0, abs=0.1)  # the rig started at the file's 1 deg
    log.unlink()
    log.with_name(log.name + ".json").unlink()
    _, summary, _ = _run(tmp_path, capsys, "--scenario", str(path), "--allow-scenario-code", "--gains", "lqr",
                        duration="1")
    assert summary["controller"] == "lqr" and "controller_summary" not in summary


def test_run_takes_the_scenario_files_gains_as_simulate_does(tmp_path, capsys):
    path = tmp_path / "lqr.toml"
    path.write_text('dt = 0.001\ngains = "lqr"\nz0_deg = [0.0, 1.0, 0.0, 90.0, 0.0, 0.0, 0.0, 0.0]\n')
    _, summary, _ = _run(tmp_path, capsys, "--scenario", str(path), duration="0.3")
    assert summary["controller"] == "lqr"  # was the paper's K, whatever the file said
    _, summary, _ = _run(tmp_path, capsys, "--scenario", str(path), "--gains", "dlqr", "--overwrite",
                         duration="0.3")
    assert summary["controller"] == "dlqr"  # the command line still overrides the file
