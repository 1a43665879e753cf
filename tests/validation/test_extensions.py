"""The model extensions (friction, rotor inertia, actuator lag) against independent formulations.

* the symbolic friction force is minus the gradient of the dissipation function, and its
  generated form equals ``-b v - Fc tanh(v / v_s)`` written here;
* the compiled extended dynamics equal the full-coordinate model assembled in NumPy
  (``Mbar = R^T (M + Mr) R``, ``R^T (B tau + f - C rhod - g - (M + Mr) Rdot qd)``);
  with zero extensions they equal Table 1's compiled dynamics bit for bit;
* ``M + Mr`` stays symmetric positive definite, and the reduced rotors' part is
  ``diag(Jr1, 0, 0, Jr2)``;
* along a simulated run the energy (with the rotors' kinetic energy) falls at the rate of
  the friction's dissipation, ``dE/dt = tau . qd_act + rhod . f``;
* the actuator lag: the applied torque is the closed-form step response, and the plant
  with its exact-lag RK4 equals ``solve_ivp`` with the lag as two extra states;
* the sampled fast path equals the reference (DOP853) path; the compiled continuous path
  equals ``solve_ivp`` of the same equations, with an actuator lag too (its two states added);
* paths that do not model the extensions refuse them by name.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import sipfbm
from sipfbm import Parameters
from sipfbm.core import state as S
from sipfbm.core.errors import ParameterError, SettingsError

#: A rig with every extension: Table 1 with five-bar inertia x 1.25, rotors, friction at every joint.
RIG = Parameters().replace(
    I1=0.0017 * 1.25, I4=0.0014 * 1.25, Jr1=4e-4, Jr2=3e-4,
    b_q1=2e-3, b_beta1=5e-4, b_phi=1e-4, b_theta=1.5e-4, b_q2=2.5e-3, b_beta2=4e-4,
    Fc_q1=3e-3, Fc_beta1=1e-3, Fc_phi=2e-4, Fc_theta=3e-4, Fc_q2=4e-3, Fc_beta2=1.2e-3,
)
RATES = np.array([0.8, -0.6, 0.5, -0.4])


def random_states(n, rng, spread=0.3, rate=2.0):
    z = np.tile(np.asarray(S.PAPER_EQUILIBRIUM), (n, 1))
    z[:, :4] += rng.uniform(-spread, spread, (n, 4))
    z[:, 4:] = rng.uniform(-rate, rate, (n, 4))
    return z


def friction_closed_form(params, rhod):
    b = np.array([getattr(params, "b_" + n) for n in S.RHO_NAMES])
    fc = np.array([getattr(params, "Fc_" + n) for n in S.RHO_NAMES])
    return -b * rhod - fc * np.tanh(rhod / params.v_s)


def full_coordinate_accelerations(params, z, tau):
    """qdd from the full-coordinate matrices (NumPy) of Table 1's terms, the extensions added at rho here."""
    from sipfbm.core.params import PARAM_NAMES

    model = sipfbm.SIPFBM(Parameters(**{n: getattr(params, n) for n in PARAM_NAMES}))
    f = model.full_matrices(z)
    rhod = model.full_coordinates(z)[6:]
    M = f.M.copy()
    M[S.RHO_Q1, S.RHO_Q1] += params.Jr1
    M[S.RHO_Q2, S.RHO_Q2] += params.Jr2
    e = friction_closed_form(params, rhod)
    e[S.RHO_Q1] += tau[0]
    e[S.RHO_Q2] += tau[1]
    qd = z[4:]
    Mbar = f.R.T @ M @ f.R
    rhs = f.R.T @ (e - f.C @ rhod - f.g - M @ (f.Rdot @ qd))
    return np.linalg.solve(Mbar, rhs), Mbar, M


def compiled(params, z, tau):
    from sipfbm.engine import simloop as _simloop

    out = np.empty(8)
    st = _simloop.forward_ext(np.ascontiguousarray(z, float), np.asarray(tau, float), np.zeros(3), 0.0,
                              params.as_array(), np.array(params.extensions()), 1, out)
    assert st == 0
    return out[4:]


def test_friction_is_minus_the_gradient_of_the_dissipation_function():
    import sympy as sp

    from sipfbm.symbolic import extensions as ext
    from sipfbm.symbolic import model as mdl

    f = ext.friction_force()
    for j, n in enumerate(S.RHO_NAMES):
        v = mdl.rhod[j]
        want = -ext.X["b_" + n] * v - ext.X["Fc_" + n] * sp.tanh(v / ext.v_s)
        assert sp.simplify(f[j] - want) == 0
    power = (mdl.rhod.T * f)[0]
    # -rhod . f = sum b v^2 + Fc v tanh(v / v_s) >= 0 term by term
    assert sp.simplify(-power - sum(ext.X["b_" + n] * v ** 2 + ext.X["Fc_" + n] * v * sp.tanh(v / ext.v_s)
                                    for n, v in zip(S.RHO_NAMES, mdl.rhod))) == 0


def test_generated_extension_terms_equal_the_closed_form(rng):
    from sipfbm.model import numeric_generated as gen

    for _ in range(20):
        rhod = rng.uniform(-1, 1, 6) * rng.choice([0.01, 0.1, 3.0])
        out = gen.extension_terms_s(*rhod, RIG.extensions())
        np.testing.assert_allclose(out[:6], friction_closed_form(RIG, rhod), rtol=1e-14, atol=1e-18)
        assert out[6:] == (RIG.Jr1, 0.0, 0.0, 0.0, RIG.Jr2, 0.0)


def test_zero_extensions_equal_table_1_bit_for_bit(rng):
    from sipfbm.engine.scalar_dynamics import accelerations_call, accelerations_ext_call

    p = Parameters()
    P, X = tuple(p.as_array()), p.extensions()
    for z in random_states(50, rng):
        tau = rng.uniform(-0.5, 0.5, 2)
        a = accelerations_call(*z, *tau, 0.0, 0.0, 0.0, 0.0, P, 1)
        b = accelerations_ext_call(*z, *tau, 0.0, 0.0, 0.0, 0.0, P, X, 1)
        assert a == b


def test_extended_dynamics_equal_the_full_coordinate_model(rng):
    worst = 0.0
    for z in random_states(30, rng):
        tau = rng.uniform(-0.5, 0.5, 2)
        want, _, _ = full_coordinate_accelerations(RIG, z, tau)
        got = compiled(RIG, z, tau)
        worst = max(worst, np.abs(got - want).max() / np.abs(want).max())
    print(f"\n[extensions] compiled vs full-coordinate NumPy: {worst:.2e}")
    assert worst < 1e-11


def test_mass_matrix_stays_spd_and_rotors_reduce_to_the_actuated_diagonal(rng):
    for z in random_states(20, rng):
        _, Mbar, M = full_coordinate_accelerations(RIG, z, np.zeros(2))
        _, Mbar0, _ = full_coordinate_accelerations(RIG.replace(Jr1=0.0, Jr2=0.0), z, np.zeros(2))
        assert np.allclose(M, M.T, rtol=0, atol=1e-15) and np.linalg.eigvalsh(M).min() > 0
        assert np.linalg.eigvalsh(0.5 * (Mbar + Mbar.T)).min() > 0
        np.testing.assert_allclose(Mbar - Mbar0, np.diag([RIG.Jr1, 0, 0, RIG.Jr2]), atol=1e-15)


def _power_and_energy(params, traj):
    """Total energy (with the rotors) and the power of torque and friction at each row."""
    from sipfbm.engine import kernels as _kernels

    z = np.ascontiguousarray(traj.z)
    n = z.shape[0]
    rr, E, cl, base, st = np.empty((n, 12)), np.empty(n), np.empty(n), np.empty((n, 2)), np.zeros(n, np.int64)
    _kernels.observables_batch(z, params.as_array(), 1, rr, E, cl, base, st)
    assert not st.any()
    rhod = rr[:, 6:]
    E = E + 0.5 * params.Jr1 * z[:, S.DQ1] ** 2 + 0.5 * params.Jr2 * z[:, S.DQ2] ** 2
    power = (friction_closed_form(params, rhod) * rhod).sum(axis=1)
    power += traj.tau[:, 0] * z[:, S.DQ1] + traj.tau[:, 1] * z[:, S.DQ2]
    return E, power


@pytest.mark.parametrize("torque", [0.0, 0.02], ids=["free", "driven"])
def test_energy_falls_at_the_rate_of_the_dissipation(torque):
    """E(t) - E(0) = int (tau . qd_act + rhod . f) dt, Simpson on the 0.1 ms samples."""
    from scipy.integrate import cumulative_simpson

    model = sipfbm.SIPFBM(RIG)
    z0 = np.r_[S.PAPER_EQUILIBRIUM[:4], RATES]
    z0[S.PHI] = 0.02
    tau = np.array([torque, -torque])
    traj = sipfbm.simulate(model, lambda t, y: tau, z0, 0.3, dt=1e-4, substeps=1, fall_limit=1.4)
    assert traj.status == "completed"
    E, power = _power_and_energy(RIG, traj)
    work = cumulative_simpson(power, x=traj.t, initial=0.0)
    lost = E[0] - E[-1]
    err = np.abs((E - E[0]) - work).max()
    print(f"\n[extensions] energy {torque=}: change {E[-1] - E[0]:.4e} J, worst |dE - W| {err:.2e} J")
    assert abs(work[-1]) > 1e-3 * abs(E[0]) and (torque or lost > 0)
    assert err < 1e-6 * abs(work).max()


def test_actuator_lag_is_the_closed_form_step_response():
    from sipfbm.engine import simloop as _simloop

    T = 0.012
    p = Parameters().replace(T_act=T)
    z = np.r_[S.PAPER_EQUILIBRIUM]
    a, out, u = np.zeros(2), np.empty(8), np.array([0.05, -0.03])
    for k in range(1, 41):
        assert _simloop.advance_ext(z, u, a, np.zeros(3), 0.0, p.as_array(), np.array(p.extensions()), 1,
                                    1e-3, 1, out) == 0
        z = out.copy()
        np.testing.assert_allclose(a, u * (1 - math.exp(-k * 1e-3 / T)), rtol=1e-13)


def test_plant_with_lag_equals_solve_ivp_with_the_lag_as_states():
    """RK4 (0.1 ms) with the lag exact, against DOP853 on the 10-state system (lag integrated)."""
    from sipfbm.engine import simloop as _simloop
    from sipfbm.control import LQRController

    params = RIG.replace(T_act=0.008)
    model = sipfbm.SIPFBM(params)
    ctrl = LQRController(sipfbm.PAPER_K)
    z0 = np.r_[S.PAPER_EQUILIBRIUM]
    z0[S.PHI] = math.radians(3)
    traj = sipfbm.simulate(model, ctrl, z0, 0.5, dt=1e-3, substeps=10)
    p, x, zd = params.as_array(), np.array(params.extensions()), np.empty(8)
    z, a = z0.copy(), np.zeros(2)
    for k in range(traj.t.size - 1):
        u = traj.tau[k]

        def rhs(_t, w):
            assert _simloop.forward_ext(np.ascontiguousarray(w[:8]), np.ascontiguousarray(w[8:]), np.zeros(3),
                                        0.0, p, x, 1, zd) == 0
            return np.r_[zd, (u - w[8:]) / params.T_act]

        sol = solve_ivp(rhs, (0, 1e-3), np.r_[z, a], method="DOP853", rtol=1e-12, atol=1e-14)
        z, a = sol.y[:8, -1], sol.y[8:, -1]
        np.testing.assert_allclose(traj.z[k + 1], z, rtol=0, atol=1e-9)


def test_fast_and_reference_sampled_paths_agree():
    from sipfbm.control import LQRController

    params = RIG.replace(T_act=0.005)
    model = sipfbm.SIPFBM(params)
    ctrl = LQRController(sipfbm.PAPER_K)
    z0 = np.r_[S.PAPER_EQUILIBRIUM]
    z0[S.THETA] = math.radians(4)
    fast = sipfbm.simulate(model, ctrl, z0, 0.3, dt=1e-3, substeps=8)
    ref = sipfbm.simulate(model, ctrl, z0, 0.3, dt=1e-3, method="reference")
    assert fast.status == ref.status == "completed"
    np.testing.assert_allclose(fast.z, ref.z, rtol=0, atol=1e-9)


def _continuous_against_solve_ivp(params):
    """1 s of continuous LQR control from 5 deg, compiled, and ``solve_ivp`` (DOP853) of the same
    equations, with the lag's two applied torques as states when ``params`` has one."""
    from sipfbm.engine import simloop as _simloop
    from sipfbm.control import LQRController

    ctrl = LQRController(sipfbm.PAPER_K)
    z0 = np.r_[S.PAPER_EQUILIBRIUM]
    z0[S.PHI] = math.radians(5)
    traj = sipfbm.simulate(sipfbm.SIPFBM(params), ctrl, z0, 1.0, dt=None)
    p, x, zd = params.as_array(), np.array(params.extensions()), np.empty(8)
    T = params.T_act

    def rhs(t, w):
        u = np.asarray(ctrl(t, w[:8]), float)
        tau = np.ascontiguousarray(w[8:]) if T > 0 else u
        assert _simloop.forward_ext(np.ascontiguousarray(w[:8]), tau, np.zeros(3), 0.0, p, x, 1, zd) == 0
        return np.r_[zd, (u - w[8:]) / T] if T > 0 else zd.copy()

    w0 = np.r_[z0, 0.0, 0.0] if T > 0 else z0
    sol = solve_ivp(rhs, (0, 1.0), w0, method="DOP853", rtol=1e-11, atol=1e-13, t_eval=traj.t)
    return traj, sol.y.T[:, :8], ctrl, z0


def test_continuous_compiled_equals_solve_ivp_of_the_same_equations():
    traj, ref, _, _ = _continuous_against_solve_ivp(RIG)
    np.testing.assert_allclose(traj.z, ref, rtol=0, atol=1e-7)


def test_continuous_control_behind_a_lag_equals_solve_ivp_with_the_lag_as_states():
    """The compiled DOPRI5 carries the applied torques as two more states (0 at the start), the
    LQR command continuous in every stage; the logged torque is the command."""
    traj, ref, ctrl, z0 = _continuous_against_solve_ivp(RIG.replace(T_act=0.005))
    assert traj.status == "completed"
    np.testing.assert_allclose(traj.z, ref, rtol=0, atol=1e-7)
    np.testing.assert_allclose(traj.tau, np.array([ctrl(0.0, z) for z in traj.z]), rtol=0, atol=1e-12)
    # the lag matters here: without it the run differs by far more than the tolerance
    plain = sipfbm.simulate(sipfbm.SIPFBM(RIG), ctrl, z0, 1.0, dt=None)
    assert np.abs(plain.z - traj.z).max() > 1e-3


def test_paths_without_the_extensions_refuse_them():
    z0 = np.r_[S.PAPER_EQUILIBRIUM]
    fr = sipfbm.SIPFBM(Parameters().replace(b_phi=1e-4))
    with pytest.raises(SettingsError, match="b_phi"):
        sipfbm.simulate(fr, lambda t, y: np.zeros(2), z0, 0.1, dt=None)
    with pytest.raises(ParameterError, match="Fc_q2.*lockstep"):
        Parameters().replace(Fc_q2=1e-3).require_table_model("the lockstep lanes")
