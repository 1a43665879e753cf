"""Scenarios as data, and the `simulate`, `scenarios` and `sweep` commands."""

import json
import math

import numpy as np
import pytest

from sipfbm.scenario import spec as sc
from sipfbm.cli.commands import main


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


SHIPPED = {"paper-simulation", "paper-experiment", "free-fall", "track-circle", "track-figure-eight", "track-move"}


def test_the_shipped_scenarios():
    assert set(sc.shipped()) == SHIPPED
    sim = sc.load("paper-simulation")
    np.testing.assert_allclose(sim.z0, [0, math.radians(5), -math.radians(5), math.pi / 2, 0, 0, 0, 0])
    assert sim.dt is None and sim.t_final == 5.0 and sim.gains == "paper"
    exp = sc.load("paper-experiment")
    assert exp.dt == 1e-3 and exp.t_final == 15.0 and exp.sensors.velocity == "filtered"
    assert exp.sensors.counts_per_rev is not None
    assert exp.knocks and all(6.0 <= k.t and k.t + k.duration <= 10.0 for k in exp.knocks)


def test_the_paper_experiment_balances_through_its_knocks():
    traj = sc.run(sc.load("paper-experiment"))
    assert traj.status == "completed"
    assert traj.tilt[: int(6.0 / 1e-3)].max() < math.radians(1.0)  # quiet before the knocks
    assert traj.tilt.max() > math.radians(2.0)  # the knocks are felt
    assert traj.tilt[int(12.0 / 1e-3):].max() < math.radians(0.5)  # and recovered from


def test_a_user_file_works_like_a_shipped_one(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text('t_final = 1.0\ndt = 0.002\ngains = "lqr"\nz0_deg = [0, 1, 0, 90, 0, 0, 0, 0]\n'
                    '[parameters]\nmp = 0.15\n')
    s = sc.load(str(path))
    assert s.params.mp == 0.15 and s.dt == 0.002
    assert sc.run(s).status == "completed"


@pytest.mark.parametrize(
    "text, words",
    [
        ('z0_deg = [0, 1, 0, 90, 0, 0, 0, 0]\nspeed = 3\n', "unknown key 'speed'"),
        ('z0_deg = [0, 1, 0, 90, 0, 0, 0]\n', "z0_deg"),
        ('t_final = "long"\nz0_deg = [0, 1, 0, 90, 0, 0, 0, 0]\n', "t_final"),
        ('dt = -1\nz0_deg = [0, 1, 0, 90, 0, 0, 0, 0]\n', "dt"),
        ('gains = "pid"\nz0_deg = [0, 1, 0, 90, 0, 0, 0, 0]\n', "gains"),
        ('dt = 0.001\nz0_deg = [0, 1, 0, 90, 0, 0, 0, 0]\n[sensors]\nvelocity = "magic"\n', "velocity"),
        ('z0_deg = [0, 1, 0, 90, 0, 0, 0, 0]\n[sensors]\nvelocity = "true"\n', "needs a sampling period"),
        ('z0_deg = [0, 1, 0, 90, 0, 0, 0, 0]\n[[knocks]]\nt = 1\nforce = [1, 0]\n', "duration"),
        ('z0_deg = [0, 1, 0, 90, 0, 0, 0, 0]\n[parameters]\nmp = -1\n', "mp"),
        ('t_final = 1\nz0_deg = [0, 1, 0, 90, 0, 0, 0, 0\n', "not valid TOML"),
        ('dt = 0.001\nz0_deg = [180, 0, 0, 0, 0, 0, 0, 0]\n', "z0_deg"),
    ],
)
def test_bad_scenario_files_are_named(tmp_path, capsys, text, words):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    code, out, err = run(capsys, "simulate", str(path), "--out", str(tmp_path / "out"), "--no-figures")
    assert code == 2, out
    assert err.count("\n") == 1 and err.startswith("sipfbm: ") and words in err


def test_unknown_scenario_name(capsys, tmp_path):
    code, _, err = run(capsys, "simulate", "paper-simulaton", "--out", str(tmp_path))
    assert code == 2 and "unknown scenario 'paper-simulaton'" in err and err.count("\n") == 1


def test_simulate_writes_csv_summary_and_figures(capsys, tmp_path):
    out = tmp_path / "out"
    code, stdout, err = run(capsys, "simulate", "paper-simulation", "--out", str(out), "--json",
                            "--t-final", "2")
    assert code == 0, err
    summary = json.loads(stdout)
    for key in ("status", "settling_time_s", "peak_tilt_deg", "peak_torque_Nm", "final_error_deg",
                "energy_initial_J", "max_closure_residual_m", "wall_time_s", "real_time_factor"):
        assert key in summary
    assert summary["status"] == "completed" and summary["duration_s"] == pytest.approx(2.0)
    names = {p.name for p in out.iterdir()}
    assert {"trajectory.csv", "summary.json", "joint_errors.png", "pendulum_errors.png", "torques.png",
            "base_path.png"} <= names
    assert (out / "trajectory.csv").read_text().startswith("t,q1,phi,theta,q2,dq1,dphi,dtheta,dq2,beta1,beta2")


def test_a_fall_still_writes_its_results(capsys, tmp_path):
    code, stdout, _ = run(capsys, "simulate", "free-fall", "--out", str(tmp_path), "--json", "--no-figures")
    assert code == 0
    summary = json.loads(stdout)
    assert summary["status"] == "fell" and summary["t_event"] > 0
    rows = (tmp_path / "trajectory.csv").read_text().splitlines()
    assert len(rows) > 100


def test_unwritable_output_directory(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, _, err = run(capsys, "simulate", "--out", str(blocker / "sub"))
    assert code == 2 and "cannot write" in err and err.count("\n") == 1


def test_scenarios_command(capsys):
    code, out, _ = run(capsys, "scenarios", "--json")
    assert code == 0 and set(json.loads(out)) == SHIPPED


def test_sweep_command(capsys):
    code, out, err = run(capsys, "sweep", "--runs", "8", "--t-final", "1", "--json")
    assert code == 0, err
    summary = json.loads(out)
    assert summary["runs"] == 8 and summary["balanced"] == 8
