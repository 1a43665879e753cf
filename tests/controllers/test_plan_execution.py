"""``sipfbm simulate --plan`` and ``sipfbm run --plan``: TVLQR along a plan from the plan's start.

These need CasADi (IPOPT plans, the TVLQR's linearization); without the [optimal] extra they are skipped.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("casadi", reason="plans and TVLQR need CasADi (the [optimal] extra)")

from sipfbm.model import kinematics as kin  # noqa: E402
from sipfbm.core import state as S  # noqa: E402
from sipfbm.cli.commands import main  # noqa: E402
from sipfbm.sim.trajectory import Trajectory  # noqa: E402

START, GOAL = (0.120, 0.127), (0.130, 0.127)  # a 10 mm move across the paper's square (not from its start), m


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    from sipfbm.optimal.plan import PlanOptions, plan_move

    plan = plan_move(START, GOAL, options=PlanOptions(duration=1.0, intervals=20, substeps=2))
    return plan, plan.save(tmp_path_factory.mktemp("plan") / "move.npz")


def test_simulate_runs_the_plan_from_its_start_and_ends_at_its_goal(tmp_path, capsys, plan_file):
    plan, path = plan_file
    out = tmp_path / "sim"
    assert main(["simulate", "paper-experiment", "--plan", str(path), "--t-final", "3", "--no-figures",
                 "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "plan + TVLQR" in text and "from the goal" in text
    traj = Trajectory.from_csv(out / "trajectory.csv")
    np.testing.assert_allclose(traj.z[0], plan.z[0], atol=1e-12)  # the scenario's start moved to the plan's
    end = np.hypot(traj.base[-1, 0] - GOAL[0], traj.base[-1, 1] - GOAL[1])  # from the CSV's own base columns
    assert end < 1e-3
    mid = np.argmin(np.abs(traj.t - 0.5))  # and it moved: halfway, the base is well away from the start
    assert np.hypot(traj.base[mid, 0] - START[0], traj.base[mid, 1] - START[1]) > 3e-3
    report = json.loads((out / "summary.json").read_text())["plan"]
    assert report["final_goal_distance_mm"] == pytest.approx(1e3 * end, abs=1e-6)
    assert report["reached_goal"] and report["within_limits"]
    assert report["peak_torque_Nm"] == pytest.approx(np.abs(traj.tau).max(), rel=1e-6)
    assert report["peak_tilt_deg"] == pytest.approx(math.degrees(np.abs(traj.z[:, [S.PHI, S.THETA]]).max()),
                                                    rel=1e-6)
    m = kin.singularity_measure(traj.z[:, S.Q1], traj.z[:, S.Q2])
    assert report["min_parallel_measure"] == pytest.approx(float(m.parallel.min()), rel=1e-6)
    # errors against the plan's goal, not the paper's equilibrium
    summary = json.loads((out / "summary.json").read_text())
    assert abs(summary["final_error_deg"]["q1"]) < 1.0


def test_run_executes_the_plan_on_the_simulated_rig(tmp_path, capsys, plan_file):
    """The real-time loop on a loaded machine misses deadlines: the goal is checked to a few mm, the move exactly."""
    plan, path = plan_file
    log = tmp_path / "run.csv"
    code = main(["run", "--plan", str(path), "--duration", "2.5", "--log", str(log), "--rt-priority", "0",
                 "--watchdog-ms", "200", "--json"])  # a loaded machine can start a cycle 20 ms late
    summary = json.loads(capsys.readouterr().out)
    assert code == 0 and summary["balanced"] and summary["controller"] == "plan + TVLQR"
    report = summary["plan"]
    assert report["final_goal_distance_mm"] < 5.0 and report["within_limits"]
    rows = np.genfromtxt(log, delimiter=",", names=True)
    q1, q2 = rows["q1"], rows["q2"]
    first = kin.direct(q1[0], q2[0])
    assert np.hypot(first[0] - START[0], first[1] - START[1]) < 1e-3  # the rig started at the plan's start
    last = kin.direct(q1[-1], q2[-1])
    assert np.hypot(last[0] - START[0], last[1] - START[1]) > 7e-3  # and carried the base most of the 10 mm
    side = json.loads(log.with_name(log.name + ".json").read_text())
    assert side["run"]["controller"] == "plan + TVLQR" and side["summary"]["plan"] == report


def test_run_refuses_a_plan_for_another_rig_before_touching_anything(tmp_path, capsys, plan_file):
    _, path = plan_file
    params = tmp_path / "rig.toml"
    params.write_text("mp = 0.2\n")
    log = tmp_path / "run.csv"
    code = main(["run", "--plan", str(path), "--params", str(params), "--duration", "1", "--log", str(log)])
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "--plan" in err and "other parameters" in err
    assert not log.exists()
