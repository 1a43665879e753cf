"""The MJCF export of the model extensions against MuJoCo: armature, damping, frictionloss.

* armature = the rotor inertia: MuJoCo's M(rho) equals sipfbm's ``M + Mr`` to round-off;
* damping = the viscous friction: MuJoCo's passive force equals ``-b rhod`` to round-off;
* frictionloss = the Coulomb friction. MuJoCo's is dry friction solved as a constraint (no
  smoothing), sipfbm's ``-Fc tanh(rhod / v_s)``: they are compared in the saturated region,
  at states where every ``|rhod_j| >= 20 v_s`` (there ``1 - tanh(20) = 8e-18``), as the
  constraint forces of MuJoCo's friction rows;
* a free motion of 1 s with rotors and viscous friction: the six angles agree to 1e-5 rad
  (as the Table 1 free motion of test_mujoco.py);
* the actuator lag = a ``filter`` actuator integrated by MuJoCo's RK4: under held controls its
  activation at the end of each step is sipfbm's applied torque in closed form to within RK4's
  error on an exponential (``(timestep / T_act)^5 / 120`` a step: 1e-10 N m here), and a motion
  driven by held torques behind the lag agrees with sipfbm's to 1e-5 rad.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

import sipfbm  # noqa: E402
from sipfbm.core import state as S  # noqa: E402
from sipfbm.export.mjcf import mjcf  # noqa: E402

from .test_extensions import RIG, friction_closed_form, random_states  # noqa: E402
from .test_mujoco import DT_FINE, Rig, wrapped  # noqa: E402

VISCOUS_ROTORS = RIG.replace(**{"Fc_" + n: 0.0 for n in S.RHO_NAMES})


def test_armature_and_damping_equal_the_model(rng):
    model = sipfbm.SIPFBM(VISCOUS_ROTORS)
    rig = Rig(mjcf(VISCOUS_ROTORS), model)
    worst_M = worst_b = 0.0
    for z in random_states(8, rng):
        f = model.full_matrices(z)
        rr = model.full_coordinates(z)
        rig.set_rho(rr[:6], rr[6:])
        M = f.M  # the rig's: the rotors on the diagonal at q1, q2 (MuJoCo's armature)
        worst_M = max(worst_M, np.abs(rig.mass_matrix() - M).max() / np.abs(M).max())
        want = friction_closed_form(VISCOUS_ROTORS, rr[6:])
        got = rig.d.qfrc_passive[rig.vadr]
        worst_b = max(worst_b, np.abs(got - want).max() / np.abs(want).max())
    print(f"\n[mujoco extensions] armature vs M + Mr: {worst_M:.1e}; damping vs -b rhod: {worst_b:.1e}")
    assert worst_M < 1e-12 and worst_b < 1e-12


def test_frictionloss_equals_the_saturated_coulomb_force(rng):
    model = sipfbm.SIPFBM(RIG)
    rig = Rig(mjcf(RIG), model)
    rows = checked = 0
    worst = 0.0
    while checked < 8:
        z = random_states(1, rng, rate=3.0)[0]
        rr = model.full_coordinates(z)
        rhod = rr[6:]
        if np.abs(rhod).min() < 20 * RIG.v_s:
            continue
        checked += 1
        rig.set_rho(rr[:6], rhod)
        coulomb = friction_closed_form(RIG.replace(**{"b_" + n: 0.0 for n in S.RHO_NAMES}), rhod)
        d = rig.d
        for i in range(d.nefc):
            if d.efc_type[i] != mujoco.mjtConstraint.mjCNSTR_FRICTION_DOF:
                continue
            dof = int(d.efc_id[i])
            j = int(np.flatnonzero(rig.vadr == dof)[0])
            rows += 1
            worst = max(worst, abs(d.efc_force[i] - coulomb[j]) / abs(coulomb[j]))
    print(f"\n[mujoco extensions] frictionloss vs Fc tanh(rhod / v_s), {rows} rows at |rhod| >= 20 v_s: "
          f"{worst:.1e} relative")
    assert rows == 6 * checked
    assert worst < 1e-9


def test_free_motion_with_rotors_and_viscous_friction_agrees():
    from scipy.integrate import solve_ivp

    from sipfbm.engine import simloop as _simloop

    params = VISCOUS_ROTORS
    model = sipfbm.SIPFBM(params)
    z0 = np.array([0.0, math.radians(5), 0.0, math.pi / 2, 0.1, 0, 0, -0.1])
    p, x, zd = params.as_array(), np.array(params.extensions()), np.empty(8)

    def rhs(_t, w):
        assert _simloop.forward_ext(np.ascontiguousarray(w), np.zeros(2), np.zeros(3), 0.0, p, x, 1, zd) == 0
        return zd.copy()

    t = np.arange(1001) * 1e-3
    sol = solve_ivp(rhs, (0, 1.0), z0, method="DOP853", rtol=1e-11, atol=1e-12, t_eval=t)
    ref = model.full_coordinates(sol.y.T)[:, :6]
    rig = Rig(mjcf(params, timestep=DT_FINE), model)
    rig.set_state(z0)
    rho = np.empty((t.size, 6))
    rho[0] = rig.rho()
    for i in range(1, t.size):
        mujoco.mj_step(rig.m, rig.d, 10)
        rho[i] = rig.rho()
    err = np.abs(wrapped(rho - ref)).max()
    moved = np.abs(ref - ref[0]).max()
    print(f"\n[mujoco extensions] free motion 1 s with rotors and viscous friction: {err:.1e} rad "
          f"(motion {moved:.2f} rad)")
    assert err < 1e-5


LAGGED = VISCOUS_ROTORS.replace(T_act=0.002)


def _held_torques(n: int, seed: int = 5) -> np.ndarray:
    """Commands held per 1 ms sample: a smooth random walk, a few 0.01 N m."""
    rng = np.random.default_rng(seed)
    return 0.01 * np.cumsum(rng.standard_normal((n, 2)), axis=0) / math.sqrt(n)


def test_the_lag_is_a_filter_actuator_equal_to_the_closed_form():
    from sipfbm.engine import simloop as _simloop

    rig = Rig(mjcf(LAGGED, timestep=DT_FINE), sipfbm.SIPFBM(LAGGED))
    assert list(rig.m.actuator_dyntype) == [mujoco.mjtDyn.mjDYN_FILTER] * 2
    assert np.all(rig.m.actuator_dynprm[:, 0] == LAGGED.T_act)
    u = _held_torques(50)
    a = np.zeros(2)
    worst = 0.0
    for k in range(len(u)):
        rig.d.ctrl[:] = u[k]
        for j in range(1, 11):                      # ten MuJoCo steps of 0.1 ms per sample
            mujoco.mj_step(rig.m, rig.d)
            want = [_simloop.lag(u[k, i], a[i], j * DT_FINE, LAGGED.T_act) for i in range(2)]
            worst = max(worst, np.abs(rig.d.act - want).max())
        a = np.array(want)
    print(f"\n[mujoco extensions] filter activation vs the lag's closed form: {worst:.1e} N m")
    assert worst < 1e-9


def _lagged_motion_error(timestep: float, seconds: float = 0.5) -> float:
    """Largest angle difference between MuJoCo and sipfbm under the same held torques behind the lag, rad."""
    from scipy.integrate import solve_ivp

    from sipfbm.engine import simloop as _simloop

    model = sipfbm.SIPFBM(LAGGED)
    p, x, zd = LAGGED.as_array(), np.array(LAGGED.extensions()), np.empty(8)
    z0 = np.array([0.0, math.radians(3), 0.0, math.pi / 2, 0.05, 0, 0, -0.05])
    n = int(round(seconds / 1e-3))
    u = _held_torques(n)
    rig = Rig(mjcf(LAGGED, timestep=timestep), model)
    rig.set_state(z0)
    z, a, err = z0.copy(), np.zeros(2), 0.0
    steps = int(round(1e-3 / timestep))
    for k in range(n):
        def rhs(s, w, k=k, a=a.copy()):
            tau = np.array([_simloop.lag(u[k, i], a[i], s, LAGGED.T_act) for i in range(2)])
            assert _simloop.forward_ext(np.ascontiguousarray(w), tau, np.zeros(3), 0.0, p, x, 1, zd) == 0
            return zd.copy()

        z = solve_ivp(rhs, (0.0, 1e-3), z, method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]
        a = np.array([_simloop.lag(u[k, i], a[i], 1e-3, LAGGED.T_act) for i in range(2)])
        rig.d.ctrl[:] = u[k]
        mujoco.mj_step(rig.m, rig.d, steps)
        err = max(err, np.abs(wrapped(rig.rho() - model.full_coordinates(z)[:6])).max())
    return err


def test_a_motion_driven_through_the_lag_agrees():
    err = _lagged_motion_error(DT_FINE)
    print(f"\n[mujoco extensions] 0.5 s driven through a 2 ms lag: {err:.1e} rad")
    assert err < 1e-5
