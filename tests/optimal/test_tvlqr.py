"""A planned 60 mm move executed by TVLQR at 1 kHz ZOH under the paper-experiment sensor model."""

import math

import numpy as np
import pytest

import sipfbm
from sipfbm.model import kinematics as kin
from sipfbm.core import state as S
from sipfbm.optimal.plan import Plan, plan_move
from sipfbm.optimal.tvlqr import TVLQRController

L = 0.127


@pytest.fixture(scope="module")
def move():
    plan = plan_move((L - 0.03, L), (L + 0.03, L))
    ctrl = TVLQRController(plan, dt=1e-3, t0=0.5)
    sensors = sipfbm.Sensors(counts_per_rev=(4096,) * 4, velocity="filtered", cutoff_hz=20.0, seed=2015)
    traj = sipfbm.simulate(sipfbm.SIPFBM(), ctrl, plan.z[0], 0.5 + plan.duration + 2.0, 1e-3,
                           sensors=sensors, delay=1)
    return plan, ctrl, traj


def test_the_move_ends_within_1_mm_of_its_goal(move):
    plan, _, traj = move
    assert traj.status == "completed"
    last = traj.t >= traj.t[-1] - 0.5
    err = np.hypot(traj.base[last, 0] - plan.goal[0], traj.base[last, 1] - plan.goal[1])
    assert err.max() < 1e-3
    # and it did move: halfway through the plan the base is far from the start
    mid = np.argmin(np.abs(traj.t - (0.5 + plan.duration / 2)))
    assert np.hypot(*(traj.base[mid] - np.asarray(plan.start))) > 0.02


def test_the_run_respects_the_plan_constraints(move):
    plan, _, traj = move
    o = plan.options
    assert np.abs(traj.tau).max() <= o.tau_limit + 1e-12
    assert np.abs(traj.z[:, [S.PHI, S.THETA]]).max() <= o.tilt_limit
    m = kin.singularity_measure(traj.z[:, S.Q1], traj.z[:, S.Q2])
    assert min(m.serial.min(), m.parallel.min()) >= o.margin


def test_the_run_follows_the_nominal(move):
    plan, ctrl, traj = move
    j = np.searchsorted(traj.t, 0.5 + np.arange(len(ctrl.tau_nominal)) * 1e-3 - 1e-9)
    dev = np.abs(traj.z[j][:, S.POS] - ctrl.z_nominal[:-1][:, S.POS]).max()
    assert dev < math.radians(1.0)


def test_a_plan_at_rest_gives_the_stationary_gain(move):
    """Along a plan that stays at the goal (upright, no torque) the Riccati recursion stays at the DARE's P."""
    plan, _, _ = move
    n = 10
    rest = Plan(np.linspace(0.0, 0.5, n + 1), np.tile(plan.z[-1], (n + 1, 1)), np.zeros((n, 2)), plan.status,
                plan.objective, 0.0, plan.goal, plan.goal, plan.options, plan.branch, plan.params)
    ctrl = TVLQRController(rest, dt=1e-3)
    np.testing.assert_allclose(ctrl.K, np.broadcast_to(ctrl.K_goal, ctrl.K.shape), rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(ctrl.z_nominal, np.tile(plan.z[-1], (len(ctrl.z_nominal), 1)), atol=1e-12)


def test_hold_before_and_after(move):
    plan, ctrl, _ = move
    np.testing.assert_allclose(ctrl(0.0, plan.z[0]), 0.0, atol=1e-15)
    np.testing.assert_allclose(ctrl(100.0, plan.z[-1]), 0.0, atol=1e-15)
    with pytest.raises(sipfbm.core.errors.StateError):
        ctrl(1.0, np.full(8, np.nan))
