"""The CasADi model against the numeric one (numba kernels) and the kinematics: values to 1e-12, AD vs FD."""

import numpy as np
import pytest

import sipfbm
from sipfbm.model import kinematics as kin
from sipfbm.core import state as S
from sipfbm.model.casadi_form import casadi_model, linearize, rk4_step


def _random_states(rng, n):
    """States around the square (both actuated angles within 0.3 rad), tilted, with rates up to 3 rad/s."""
    z = np.tile(S.PAPER_EQUILIBRIUM, (n, 1))
    z[:, S.Q1] += rng.uniform(-0.3, 0.3, n)
    z[:, S.Q2] += rng.uniform(-0.3, 0.3, n)
    z[:, S.PHI] = rng.uniform(-0.6, 0.6, n)
    z[:, S.THETA] = rng.uniform(-0.6, 0.6, n)
    z[:, S.VEL] = rng.uniform(-3.0, 3.0, (n, 4))
    return z


def test_forward_dynamics_equals_the_numeric_model_to_1e_12(rng):
    model = sipfbm.SIPFBM()
    f = casadi_model(1).f
    p = model.params.as_array()
    z = _random_states(rng, 300)
    tau = rng.uniform(-1.0, 1.0, (300, 2))
    numeric = model.forward_dynamics(z, tau)
    cas = np.array(f.map(300)(z.T, tau.T, p)).T
    np.testing.assert_allclose(cas, numeric, rtol=1e-12, atol=1e-12)


def test_forward_dynamics_on_the_other_branch_and_another_rig(rng):
    params = sipfbm.Parameters(mp=0.2, lcp=0.2, m2=0.1)
    p = params.as_array()
    model = sipfbm.SIPFBM(params, branch=-1)
    f = casadi_model(-1).f
    # On branch -1 the tip is on the other side of C1 -> C2: the tip at (L, -1.2 L), working mode "--".
    q1, q2 = kin.inverse(0.127, -0.1524, mode="--")
    assert kin.branch_of(q1, q2, 0.127, -0.1524) == -1
    z = np.zeros((50, 8))
    z[:, S.Q1] = q1 + rng.uniform(-0.2, 0.2, 50)
    z[:, S.Q2] = q2 + rng.uniform(-0.2, 0.2, 50)
    z[:, S.PHI:S.THETA + 1] = rng.uniform(-0.3, 0.3, (50, 2))
    z[:, S.VEL] = rng.uniform(-2, 2, (50, 4))
    tau = rng.uniform(-1, 1, (50, 2))
    numeric = model.forward_dynamics(z, tau)
    np.testing.assert_allclose(np.array(f.map(50)(z.T, tau.T, p)).T, numeric, rtol=1e-12, atol=1e-12)


def test_ad_jacobians_match_finite_differences_of_the_numeric_model(rng):
    model = sipfbm.SIPFBM()
    p = model.params.as_array()
    jac = casadi_model(1).jacobians
    for z in _random_states(rng, 5):
        tau = rng.uniform(-0.5, 0.5, 2)
        A, B = (np.array(m) for m in jac(z, tau, p))
        eps = 1e-6
        A_fd = np.column_stack([(model.forward_dynamics(z + eps * e, tau) - model.forward_dynamics(z - eps * e, tau))
                                / (2 * eps) for e in np.eye(8)])
        B_fd = np.column_stack([(model.forward_dynamics(z, tau + eps * e) - model.forward_dynamics(z, tau - eps * e))
                                / (2 * eps) for e in np.eye(2)])
        np.testing.assert_allclose(A, A_fd, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(B, B_fd, rtol=1e-6, atol=1e-6)


def test_linearization_at_the_square_equals_the_paper_closed_form():
    A, B = linearize(S.PAPER_EQUILIBRIUM, np.zeros(2))
    A_ref, B_ref = sipfbm.model.linearization.paper_closed_form()
    np.testing.assert_allclose(A, A_ref, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(B, B_ref, rtol=1e-10, atol=1e-10)


def test_passive_angles_measures_base_and_energy_match_the_kinematics(rng):
    model = sipfbm.SIPFBM()
    cm = casadi_model(1)
    p = model.params.as_array()
    for z in _random_states(rng, 20):
        rr = model.full_coordinates(z)
        m = kin.singularity_measure(z[S.Q1], z[S.Q2])
        got = np.array(cm.measures(z, p)).ravel()
        assert min(got[0], got[1]) == pytest.approx(m.serial, abs=1e-12)
        assert got[2] == pytest.approx(m.parallel, abs=1e-12)
        beta = (rr[S.RHO_BETA1], rr[S.RHO_BETA2])
        assert np.sin(beta[0]) == pytest.approx(got[0], abs=1e-12)
        xb, yb = kin.direct(z[S.Q1], z[S.Q2])
        np.testing.assert_allclose(np.array(cm.base(z, p)).ravel(), [xb, yb], atol=1e-14)
        assert float(cm.energy(z, p)) == pytest.approx(model.energy(z), rel=1e-12, abs=1e-14)


def test_the_generated_passive_angles_close_the_loop(rng):
    """The SymPy closed form (derived in codegen_casadi) satisfies the model's loop constraint gamma = 0."""
    from sipfbm.model import casadi_generated as gen

    p = sipfbm.Parameters().as_array()
    for z in _random_states(rng, 20):
        b1, b2 = gen.passive_angles([z[S.Q1], z[S.Q2]], 1, p)[0]
        rho = np.zeros(6)
        rho[list(S.RHO_OF_Q)] = z[S.POS]
        rho[S.RHO_BETA1], rho[S.RHO_BETA2] = float(b1), float(b2)
        gamma = [float(v) for v in gen.constraint(rho, p)[0]]
        np.testing.assert_allclose(gamma, 0.0, atol=1e-15)


def test_rk4_step_converges_to_the_numeric_solution():
    """One 10 ms interval by RK4 of the CasADi model against scipy's DOP853 on the numeric model."""
    from scipy.integrate import solve_ivp

    model = sipfbm.SIPFBM()
    p = model.params.as_array()
    z0 = S.PAPER_EQUILIBRIUM.copy()
    z0[S.PHI], z0[S.THETA], z0[S.DQ1] = 0.1, -0.05, 0.5
    tau = np.array([0.2, -0.1])
    ref = solve_ivp(lambda t, z: model.forward_dynamics(z, tau), (0, 0.01), z0, method="DOP853",
                    rtol=1e-12, atol=1e-14).y[:, -1]
    errors = [np.max(np.abs(np.array(rk4_step(casadi_model(1), n)(z0, tau, p, 0.01)).ravel() - ref))
              for n in (1, 2, 4)]
    # Fourth order: the error falls by about 2**4 = 16 per halving of the step.
    assert 12 < errors[0] / errors[1] < 20 and 12 < errors[1] / errors[2] < 20, errors
