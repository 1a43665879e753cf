"""Gain schedule (issue 11): equal to direct designs at the nodes, continuous between, stable, saved, refused."""

import numpy as np
import pytest

import sipfbm
from sipfbm import Parameters
from sipfbm.model import kinematics as kin
from sipfbm.core import state as S
from sipfbm.tracking import references as R
from sipfbm.control.schedule import (GainSchedule, ScheduledLQRController, ScheduleError, design_schedule,
                                     workspace_bounds)

P = Parameters()


@pytest.fixture(scope="module")
def schedule():
    return design_schedule(P, grid=13)


def _direct(x, y, dt=None):
    q1, q2 = kin.inverse(x, y, P)
    A, B = sipfbm.SIPFBM(P).linearize(S.upright_state(q1, q2))
    return (sipfbm.lqr(A, B) if dt is None else sipfbm.dlqr(A, B, dt)).K, A, B


def test_equal_to_direct_designs_at_the_nodes(schedule):
    rng = np.random.default_rng(0)
    for k in rng.choice(len(schedule.nodes), 8, replace=False):
        x, y = schedule.nodes[k]
        np.testing.assert_allclose(schedule.gain(x, y), _direct(x, y)[0], rtol=1e-9, atol=1e-9)


def test_continuous_between_nodes(schedule):
    t = np.linspace(0.0, 1.0, 2001)
    x, y = 0.06 + 0.13 * t, 0.07 + 0.07 * t  # across many cells
    K = schedule.gain(x, y)
    step = np.abs(np.diff(K, axis=0)).max()
    spread = np.abs(K).max()
    assert step < 2e-3 * spread  # no jumps: 2000 steps of 0.08 mm
    mid = schedule.gain(0.5 * (x[1000] + x[1001]), 0.5 * (y[1000] + y[1001]))
    assert np.abs(mid - 0.5 * (K[1000] + K[1001])).max() < 1e-4 * spread


def test_stabilizes_where_references_may_go(schedule):
    rng = np.random.default_rng(1)
    x0, x1, y0, y1 = workspace_bounds(P)
    checked = 0
    for x, y in zip(rng.uniform(x0, x1, 300), rng.uniform(y0, y1, 300)):
        ok = R._first_failure(np.zeros(1), np.array([x]), np.array([y]), np.zeros((1, 2)), P, R.DEFAULT_MARGIN,
                              1.0, "++", 1) is None
        if not (ok and schedule.covers(x, y)):
            continue
        _, A, B = _direct(x, y)
        assert np.linalg.eigvals(A - B @ schedule.gain(x, y)).real.max() < -1.0, (x, y)
        checked += 1
    assert checked > 80


def test_the_paper_point_and_a_discrete_schedule():
    d = design_schedule(P, grid=9, dt=1e-3, bounds=(0.08, 0.18, 0.08, 0.18))
    assert d.dt == 1e-3
    node = d.nodes[np.argmin(np.hypot(*(d.nodes - [P.L, P.L]).T))]
    np.testing.assert_allclose(d.gain(*node), _direct(*node, dt=1e-3)[0], rtol=1e-9, atol=1e-9)
    ctrl = ScheduledLQRController(d)
    np.testing.assert_allclose(ctrl.gain_at(0.0), d.gain(P.L, P.L))
    traj = sipfbm.simulate(sipfbm.SIPFBM(P), ctrl, np.radians([0, 3, -3, 90, 0, 0, 0, 0]), 3.0, 1e-3)
    assert traj.status == "completed" and traj.tilt[-1] < np.radians(0.05)


def test_saved_and_loaded_and_another_rig_refused(schedule, tmp_path):
    path = schedule.save(tmp_path / "s.npz")
    back = GainSchedule.load(path, P)
    np.testing.assert_array_equal(back.K, schedule.K)
    np.testing.assert_allclose(back.gain(0.1, 0.11), schedule.gain(0.1, 0.11), rtol=0, atol=0)
    with pytest.raises(ScheduleError, match="another rig: mp = 0.125 there, 0.2 here") as info:
        GainSchedule.load(path, P.replace(mp=0.2))
    assert info.value.settings == ("schedule",)


@pytest.mark.parametrize("content", [b"not a zip", b""])
def test_unreadable_schedule_files(tmp_path, content):
    path = tmp_path / "bad.npz"
    path.write_bytes(content)
    with pytest.raises(ScheduleError, match="schedule"):
        GainSchedule.load(path)


def test_a_file_that_is_not_a_schedule(tmp_path):
    path = tmp_path / "other.npz"
    np.savez(path, x=np.zeros(3))
    with pytest.raises(ScheduleError, match="missing"):
        GainSchedule.load(path)
    with pytest.raises(ScheduleError, match="regular file"):
        GainSchedule.load(tmp_path)


def test_outside_the_nodes_is_refused(schedule):
    with pytest.raises(ScheduleError, match="no design around"):
        schedule.gain(0.127, 0.0)
    with pytest.raises(ScheduleError, match="grid"):
        design_schedule(P, grid=2)


def test_a_scheduled_regulator_is_the_state_feedback_a_sweep_runs(schedule):
    """Regulating to one set point the schedule gives one gain: as_lqr() is the same controller, and the
    sweep's compiled loop runs it (the sweep takes an LQRController)."""
    from sipfbm.sim import sweep as sw

    q1, q2 = kin.inverse(0.15, 0.11, P)
    z_eq = S.upright_state(q1, q2)
    ctrl = ScheduledLQRController(schedule, z_eq=z_eq, tau_limit=0.8)
    lq = ctrl.as_lqr()
    np.testing.assert_allclose(lq.K, _direct(0.15, 0.11)[0], rtol=5e-3)  # between nodes: interpolated (0.1 %)
    for y in np.random.default_rng(1).normal(z_eq, 0.05, (20, 8)):
        np.testing.assert_allclose(lq(0.0, y), ctrl(0.0, y), rtol=1e-12, atol=1e-15)
    z0 = np.array([z_eq + np.r_[0, np.radians(2), np.radians(-2), 0, 0, 0, 0, 0]])
    result = sw.sweep(sipfbm.SIPFBM(P), lq, z0, 2.0, 1e-3, workers=1)
    alone = sipfbm.simulate(sipfbm.SIPFBM(P), ctrl, z0[0], 2.0, 1e-3)
    assert result.summary()["balanced"] == 1 and alone.status == "completed"
    with pytest.raises(sipfbm.SettingsError, match="plan"):
        ScheduledLQRController(schedule, plan=sipfbm.tracking.feedforward.feedforward(R.Hold((0.127, 0.127)), P)).as_lqr()


def test_a_schedule_file_that_unpacks_to_gigabytes_is_refused_before_it_is_unpacked(tmp_path):
    # 80 MB of zeros compress to about 80 kB: the file's size on disk says nothing of what it unpacks to
    import numpy as np

    from sipfbm.control.schedule import GainSchedule, ScheduleError

    bomb = tmp_path / "bomb.npz"
    np.savez_compressed(bomb, K=np.zeros(10_000_000))
    assert bomb.stat().st_size < 1 << 20
    with pytest.raises(ScheduleError, match="bomb.npz"):
        GainSchedule.load(bomb)
