"""Planned moves: boundary conditions, constraints, consistency with the numeric model, files, infeasibility."""

import math

import numpy as np
import pytest

import sipfbm
from sipfbm.model import kinematics as kin
from sipfbm.core import state as S
from sipfbm.core.errors import SettingsError, SingularityError, UnreachableError
from sipfbm.optimal.plan import Plan, PlanError, PlanOptions, plan_move

L = 0.127
START, GOAL = (L - 0.03, L), (L + 0.03, L)  # 60 mm across the square


@pytest.fixture(scope="module")
def effort_plan():
    return plan_move(START, GOAL)


def _rk4(model, z, tau, h, n):
    for _ in range(n):
        k1 = model.forward_dynamics(z, tau)
        k2 = model.forward_dynamics(z + h / 2 * k1, tau)
        k3 = model.forward_dynamics(z + h / 2 * k2, tau)
        k4 = model.forward_dynamics(z + h * k3, tau)
        z = z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return z


def test_effort_plan_rests_at_both_ends_and_respects_the_limits(effort_plan):
    pl = effort_plan
    assert pl.success and pl.duration == pytest.approx(2.0)
    xb, yb = kin.direct(pl.z[:, S.Q1], pl.z[:, S.Q2])
    assert (xb[0], yb[0]) == pytest.approx(START, abs=1e-9)
    assert (xb[-1], yb[-1]) == pytest.approx(GOAL, abs=1e-9)
    np.testing.assert_allclose(pl.z[[0, -1]][:, [S.PHI, S.THETA, *range(4, 8)]], 0.0, atol=1e-9)
    o = pl.options
    assert np.abs(pl.tau).max() <= o.tau_limit + 1e-9
    assert np.abs(pl.z[:, [S.PHI, S.THETA]]).max() <= o.tilt_limit + 1e-9
    m = kin.singularity_measure(pl.z[:, S.Q1], pl.z[:, S.Q2])
    assert min(m.serial.min(), m.parallel.min()) >= o.margin - 1e-9
    # The pendulum must lean into the move: the base cannot move it sideways without a tilt.
    assert np.abs(pl.z[:, [S.PHI, S.THETA]]).max() > math.radians(0.1)


def test_the_plan_is_a_solution_of_the_numeric_model(effort_plan):
    """Each interval integrated by the numba model (RK4, 1 ms) from its node ends at the next node."""
    pl = effort_plan
    model = sipfbm.SIPFBM()
    h = pl.t[1] - pl.t[0]
    worst = max(np.max(np.abs(_rk4(model, pl.z[k], pl.tau[k], h / 50, 50) - pl.z[k + 1]))
                for k in range(len(pl.tau)))
    assert worst < 1e-6


def test_min_time_plan_is_faster_and_uses_a_limit():
    o = PlanOptions(objective="time", duration=1.0, intervals=30)
    pl = plan_move(START, GOAL, options=o)
    assert pl.success and 0.2 < pl.duration < 1.0
    torque_active = np.abs(pl.tau).max() > o.tau_limit * 0.99
    tilt_active = np.abs(pl.z[:, [S.PHI, S.THETA]]).max() > o.tilt_limit * 0.99
    assert torque_active or tilt_active
    # A tighter torque limit makes the fastest move slower.
    slower = plan_move(START, GOAL, options=PlanOptions(objective="time", duration=1.0, intervals=30,
                                                        tau_limit=0.2))
    assert slower.duration > pl.duration


def test_save_and_load_round_trip(effort_plan, tmp_path):
    path = effort_plan.save(tmp_path / "p.npz")
    back = Plan.load(path)
    np.testing.assert_array_equal(back.z, effort_plan.z)
    np.testing.assert_array_equal(back.tau, effort_plan.tau)
    assert back.options == effort_plan.options and back.status == effort_plan.status
    assert [f.name for f in tmp_path.iterdir()] == ["p.npz"]  # no temporary file left


def test_load_refuses_a_file_that_is_not_a_plan(tmp_path):
    bad = tmp_path / "x.npz"
    np.savez(bad, t=np.arange(3.0))
    with pytest.raises(SettingsError, match="not a sipfbm plan"):
        Plan.load(bad)


def test_bad_requests():
    with pytest.raises(UnreachableError):
        plan_move(START, (0.4, L))
    with pytest.raises(SingularityError, match="margin"):
        plan_move(START, (0.998 * 2 * L * 0.5, 0.998 * 2 * L * math.sqrt(3) / 2))  # leg 1 nearly stretched
    with pytest.raises(SettingsError, match="tau_limit"):
        PlanOptions(tau_limit=float("nan"))
    with pytest.raises(SettingsError, match="goal"):
        plan_move(START, (float("inf"), L))
    with pytest.raises(PlanError, match="IPOPT status") as info:
        plan_move(START, GOAL, options=PlanOptions(objective="time", tau_limit=1e-3, t_max=0.5, intervals=20))
    assert info.value.status not in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
