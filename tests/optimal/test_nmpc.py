"""NMPC: balancing where LQR with the same torque limit goes singular; RTI vs IPOPT; lateness on an injected clock."""

import math

import numpy as np
import pytest

import sipfbm
from sipfbm.model import kinematics as kin
from sipfbm.core import state as S
from sipfbm.core.errors import SettingsError, StateError
from sipfbm.optimal.nmpc import NMPCController, NMPCOptions
from sipfbm.sim.sweep import random_tilts


class FakeClock:
    """A clock that advances by the next of ``steps`` (s) at every reading after the first of a solve."""

    def __init__(self, elapsed):
        self.elapsed = list(elapsed)
        self.now = 0.0
        self.reading = 0

    def __call__(self):
        if self.reading % 2 == 1:  # the reading that ends a solve
            self.now += self.elapsed[(self.reading // 2) % len(self.elapsed)]
        self.reading += 1
        return self.now


#: The sweep's starts (1,000 from tilts up to 5 deg, seed 0) where the paper's K with a 1 N m limit goes singular.
SINGULAR_FOR_LQR = (919, 921)


@pytest.fixture(scope="module")
def rti():
    return NMPCController(options=NMPCOptions(variant="rti"), clock=lambda: 0.0)


@pytest.mark.parametrize("run", SINGULAR_FOR_LQR)
def test_nmpc_balances_where_limited_lqr_goes_singular(rti, run):
    model = sipfbm.SIPFBM()
    z0 = random_tilts(1000, math.radians(5.0), 0)[run]
    lqr = sipfbm.LQRController(sipfbm.PAPER_K, tau_limit=1.0)
    assert sipfbm.simulate(model, lqr, z0, 3.0, 1e-3).status == "singular"
    rti.reset()
    traj = sipfbm.simulate(model, rti, z0, 3.0, 1e-3)
    assert traj.status == "completed"
    assert np.degrees(np.abs(traj.z[-1, [S.PHI, S.THETA]]).max()) < 0.05
    assert np.abs(traj.tau).max() <= 1.0
    m = kin.singularity_measure(traj.z[:, S.Q1], traj.z[:, S.Q2])
    assert min(m.serial.min(), m.parallel.min()) >= rti.options.margin
    s = rti.summary()
    assert s["solves"] == 300 and s["fallbacks"] == 0


def test_rti_iterated_at_one_state_converges_to_the_ipopt_solution(rti):
    full = NMPCController(options=NMPCOptions(variant="full"), clock=lambda: 0.0)
    y = S.PAPER_EQUILIBRIUM.copy()
    y[S.PHI], y[S.THETA] = math.radians(-4.7), math.radians(4.9)
    rti.reset()
    rti._xbar, rti._ubar = rti._rollout(y)
    for _ in range(15):
        u_rti = rti._rti(y)
    X, U = full._solver.solve(y, full.z_ref, *full._rollout(y))
    np.testing.assert_allclose(rti._ubar, U, atol=1e-4)
    np.testing.assert_allclose(u_rti, U[0], atol=1e-4)
    assert np.abs(U).max() <= 1.0 + 1e-6


def test_a_late_solve_falls_back_to_lqr_and_is_counted():
    ctrl = NMPCController(options=NMPCOptions(period=0.01), clock=FakeClock([0.002, 0.02, 0.002]))
    y = S.PAPER_EQUILIBRIUM.copy()
    y[S.PHI] = 0.03
    on_time = ctrl(0.0, y)
    late = ctrl(0.01, y)
    np.testing.assert_allclose(late, ctrl.lqr_torque(y))
    assert not np.allclose(on_time, ctrl.lqr_torque(y))
    ctrl(0.02, y)
    s = ctrl.summary()
    assert (s["solves"], s["late"], s["failed"], s["fallbacks"]) == (3, 1, 0, 1)
    assert s["worst_ms"] == pytest.approx(20.0) and s["p50_ms"] == pytest.approx(2.0)


def test_solve_time_percentiles_come_from_every_solve():
    ctrl = NMPCController(options=NMPCOptions(deadline=1.0), clock=FakeClock([1e-3 * k for k in range(1, 101)]))
    y = S.PAPER_EQUILIBRIUM.copy()
    for k in range(100):
        for j in range(10):  # the 1 kHz loop: one solve per 10 ms period, the torque held between
            ctrl(0.01 * k + 0.001 * j, y)
    s = ctrl.summary()
    assert s["solves"] == 100 and s["late"] == 0
    assert s["p50_ms"] == pytest.approx(50.5) and s["p99_ms"] == pytest.approx(99.01)
    assert s["worst_ms"] == pytest.approx(100.0)


def test_torque_is_held_between_solves():
    ctrl = NMPCController(clock=lambda: 0.0)
    y = S.PAPER_EQUILIBRIUM.copy()
    y[S.THETA] = 0.02
    first = ctrl(0.0, y)
    y2 = y.copy()
    y2[S.THETA] = -0.05
    np.testing.assert_array_equal(ctrl(0.005, y2), first)
    assert ctrl.summary()["solves"] == 1
    ctrl.reset()
    assert ctrl.summary()["solves"] == 0


def test_bad_options_and_measurements():
    with pytest.raises(SettingsError, match="horizon"):
        NMPCOptions(horizon=1)
    with pytest.raises(SettingsError, match="period"):
        NMPCOptions(period=float("nan"))
    with pytest.raises(SettingsError, match="variant"):
        NMPCOptions(variant="acados")
    with pytest.raises(StateError):
        NMPCController(clock=lambda: 0.0)(0.0, np.full(8, np.inf))


def test_making_the_nmpc_prints_no_licence_notice(capfd):
    from sipfbm.optimal.nmpc import NMPCController, NMPCOptions

    capfd.readouterr()
    NMPCController(options=NMPCOptions(horizon=7))  # a horizon of its own: its QP solver is made here
    out, err = capfd.readouterr()
    assert "qpOASES" not in out + err, out + err


def _tilted(phi_deg, theta_deg):
    z0 = S.PAPER_EQUILIBRIUM.copy()
    z0[S.PHI], z0[S.THETA] = math.radians(phi_deg), math.radians(theta_deg)
    return z0


def _run(soft, z0, **options):
    ctrl = NMPCController(options=NMPCOptions(deadline=1.0, soft_penalty=soft, **options))  # no late fallback
    return sipfbm.simulate(sipfbm.SIPFBM(), ctrl, z0, 1.0, 1e-3), ctrl.stats


def test_soft_constraints_recover_where_hard_ones_make_the_qp_infeasible():
    # from 8 deg with a 10 deg tilt limit the predicted tilt cannot be kept within it at first: the hard QP
    # has no solution, the LQR fallback takes over and the five-bar runs into a singularity; the soft one
    # relaxes the limit for a few solves and balances
    z0, tight = _tilted(8, -6), {"tilt_limit": math.radians(10)}
    hard, hard_stats = _run(None, z0, **tight)
    soft, soft_stats = _run(1e4, z0, **tight)
    assert hard_stats.failed > 0 and hard.status != "completed"
    assert soft.status == "completed" and soft_stats.failed == 0 and soft_stats.softened > 0


def test_soft_constraints_change_nothing_where_the_hard_qp_is_feasible():
    z0 = _tilted(3, -2)
    hard, hard_stats = _run(None, z0)
    soft, soft_stats = _run(1e4, z0)
    assert hard_stats.failed == 0 and soft_stats.softened == 0
    np.testing.assert_allclose(soft.tau, hard.tau, rtol=0, atol=1e-6)
