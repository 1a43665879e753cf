"""Physics of the numeric SIP+FBM model: structure of M and C, constraints, projection,
an independent Lagrange-multiplier formulation, energy, and finite-difference checks."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from sipfbm import SingularityError, StateError, UnreachableError
from sipfbm.model import numeric_generated as gen
from sipfbm.core import state as S
from sipfbm.model.dynamics import SIPFBM

MODEL = SIPFBM()
P = MODEL.params.as_array()


def random_states(rng, n, spread=0.4, rate=2.0):
    """States around the paper's equilibrium with the five-bar well away from singularities."""
    z = np.empty((n, 8))
    z[:, S.Q1] = rng.uniform(-spread, spread, n)
    z[:, S.Q2] = math.pi / 2 + rng.uniform(-spread, spread, n)
    z[:, S.PHI] = rng.uniform(-0.6, 0.6, n)
    z[:, S.THETA] = rng.uniform(-0.6, 0.6, n)
    z[:, S.VEL] = rng.uniform(-rate, rate, (n, 4))
    return z


def full(z):
    rr = MODEL.full_coordinates(z)
    return rr[:6], rr[6:]


# ---------------------------------------------------------------- structure
def test_mass_matrix_is_symmetric_positive_definite(rng):
    for z in random_states(rng, 50):
        f = MODEL.full_matrices(z)
        np.testing.assert_allclose(f.M, f.M.T, rtol=0, atol=1e-15)
        assert np.linalg.eigvalsh(f.M).min() > 0
        r = MODEL.reduced_matrices(z)
        np.testing.assert_allclose(r.Mbar, r.Mbar.T, rtol=0, atol=1e-15)
        assert np.linalg.eigvalsh(r.Mbar).min() > 0


def _fd_along(fun, x, v, eps=1e-6):
    return (fun(x + eps * v) - fun(x - eps * v)) / (2 * eps)


def test_mdot_minus_2c_is_skew_symmetric(rng):
    for z in random_states(rng, 20):
        rho, rhod = full(z)
        f = MODEL.full_matrices(z)
        Mdot = _fd_along(lambda r: _M(r), rho, rhod)
        N = Mdot - 2 * f.C
        assert np.abs(N + N.T).max() < 1e-8 * np.abs(N).max()


def test_reduced_mdot_minus_2c_is_skew_symmetric(rng):
    for z in random_states(rng, 20):
        Mbar_dot = _fd_along(lambda zz: MODEL.reduced_matrices(zz).Mbar, z, np.r_[z[S.VEL], np.zeros(4)])
        N = Mbar_dot - 2 * MODEL.reduced_matrices(z).Cbar
        assert np.abs(N + N.T).max() < 1e-7 * np.abs(N).max()


def _M(rho):
    M = np.empty((6, 6))
    gen.mass_matrix(rho, P, M)
    return M


def test_coriolis_vector_is_the_christoffel_form(rng):
    """C rhod equals d/dt(M) rhod - 1/2 d(rhod^T M rhod)/d rho (Lagrange's equations)."""
    for z in random_states(rng, 10):
        rho, rhod = full(z)
        f = MODEL.full_matrices(z)
        dM = _fd_along(_M, rho, rhod)
        grad = np.array([
            rhod @ _fd_along(_M, rho, np.eye(6)[i]) @ rhod for i in range(6)
        ])
        np.testing.assert_allclose(f.C @ rhod, dM @ rhod - 0.5 * grad, rtol=1e-7, atol=1e-9)


# ---------------------------------------------------------------- constraints
def test_constraints_hold_and_d_annihilates_r(rng):
    for z in random_states(rng, 50):
        rho, rhod = full(z)
        gamma = np.empty(2)
        gen.constraint(rho, P, gamma)
        assert np.abs(gamma).max() < 1e-15
        f = MODEL.full_matrices(z)
        assert np.abs(f.D @ f.R).max() < 1e-14
        np.testing.assert_array_equal(f.R[list(S.RHO_OF_Q), :], np.eye(4))
        np.testing.assert_allclose(f.D @ rhod, 0.0, atol=1e-14)


def test_appendix_formula_and_psi_form_agree_with_r(rng):
    from sipfbm.symbolic import constrained as cc

    dalpha = np.zeros((4, 6))
    dalpha[range(4), list(S.RHO_OF_Q)] = 1.0
    for z in random_states(rng, 20):
        f = MODEL.full_matrices(z)
        R35 = cc.projection_matrix_appendix(f.D, dalpha)
        Rpsi = cc.projection_matrix_psi(f.D, dalpha)
        np.testing.assert_allclose(R35, Rpsi, atol=1e-12)
        np.testing.assert_allclose(R35, f.R, atol=1e-12)


def test_constraint_jacobian_is_derivative_of_constraint(rng):
    def gamma(r):
        out = np.empty(2)
        gen.constraint(r, P, out)
        return out

    for z in random_states(rng, 10):
        rho, _ = full(z)
        D = MODEL.full_matrices(z).D
        fd = np.column_stack([_fd_along(gamma, rho, e) for e in np.eye(6)])
        np.testing.assert_allclose(D, fd, rtol=1e-8, atol=1e-11)


def test_constraint_bias_is_ddot_rhod(rng):
    def D(r):
        out = np.empty((2, 6))
        gen.constraint_jacobian(r, P, out)
        return out

    for z in random_states(rng, 10):
        rho, rhod = full(z)
        f = MODEL.full_matrices(z)
        np.testing.assert_allclose(f.Ddot_rhod, _fd_along(D, rho, rhod) @ rhod, rtol=1e-7, atol=1e-10)


def test_projection_matrix_is_derivative_of_full_coordinates(rng):
    for z in random_states(rng, 10):
        R = MODEL.full_matrices(z).R
        for i in range(4):
            e = np.zeros(8)
            e[i] = 1.0
            fd = _fd_along(lambda zz: full(zz)[0], z, e)
            np.testing.assert_allclose(R[:, i], fd, rtol=1e-7, atol=1e-9)


def test_projection_rate_is_time_derivative_of_projection(rng):
    def R(r):
        out = np.empty((6, 4))
        gen.projection(r, P, out)
        return out

    for z in random_states(rng, 10):
        rho, rhod = full(z)
        f = MODEL.full_matrices(z)
        np.testing.assert_allclose(f.Rdot, _fd_along(R, rho, rhod), rtol=1e-7, atol=1e-9)


def test_gravity_is_gradient_of_potential_and_its_jacobian(rng):
    def U(r):
        out = np.empty(2)
        gen.energy(r, np.zeros(6), P, out)
        return out[1]

    def g(r):
        out = np.empty(6)
        gen.gravity(r, P, out)
        return out

    for z in random_states(rng, 10):
        rho, _ = full(z)
        fd = np.array([_fd_along(U, rho, e) for e in np.eye(6)])
        np.testing.assert_allclose(g(rho), fd, rtol=1e-7, atol=1e-10)
        G = np.empty((6, 6))
        gen.gravity_jacobian(rho, P, G)
        fdG = np.column_stack([_fd_along(g, rho, e) for e in np.eye(6)])
        np.testing.assert_allclose(G, fdG, rtol=1e-7, atol=1e-9)


# ------------------------------------------------ independent formulation
def lagrange_multiplier_accelerations(z, tau):
    """Eq. (7) with multipliers and the acceleration-level constraint D rhodd + Ddot rhod = 0."""
    f = MODEL.full_matrices(z)
    rho, rhod = full(z)
    tau_rho = np.zeros(6)
    tau_rho[S.RHO_Q1] = tau[0]
    tau_rho[S.RHO_Q2] = tau[1]
    KKT = np.block([[f.M, -f.D.T], [f.D, np.zeros((2, 2))]])
    rhs = np.r_[tau_rho - f.C @ rhod - f.g, -f.Ddot_rhod]
    sol = np.linalg.solve(KKT, rhs)
    return sol[:6]


def test_reduced_model_agrees_with_lagrange_multipliers(rng):
    zs = random_states(rng, 100)
    taus = rng.uniform(-0.5, 0.5, (100, 2))
    for z, tau in zip(zs, taus):
        rhodd = lagrange_multiplier_accelerations(z, tau)
        qdd = MODEL.forward_dynamics(z, tau)[S.VEL]
        expected = rhodd[list(S.RHO_OF_Q)]
        assert np.abs(qdd - expected).max() <= 1e-9 * np.abs(expected).max()


def test_power_balance_de_dt_equals_motor_power(rng):
    """dE/dt along the motion equals tau1 dq1 + tau2 dq2 (energy and dynamics are written independently)."""
    for z in random_states(rng, 20):
        tau = rng.uniform(-0.5, 0.5, 2)
        zdot = MODEL.forward_dynamics(z, tau)
        dE = _fd_along(MODEL.energy, z, zdot, eps=1e-7)
        power = tau[0] * z[S.DQ1] + tau[1] * z[S.DQ2]
        assert dE == pytest.approx(power, rel=1e-6, abs=1e-9)


# ----------------------------------------------------------- rollouts
def test_free_motion_conserves_energy_and_closure():
    """tau = 0 from phi = 5 deg, theta = 0, base at the equilibrium, for 2 s (the pendulum falls and swings)."""
    z0 = S.PAPER_EQUILIBRIUM.copy()
    z0[S.PHI] = math.radians(5.0)
    rr0 = MODEL.full_coordinates(z0)
    # Integrate the passive angles alongside (betad = J_beta qd) to test the projection itself:
    y0 = np.r_[z0, rr0[list(S.RHO_OF_BETA)]]

    def rhs(t, y):
        z = y[:8]
        zdot = MODEL.forward_dynamics(z, np.zeros(2))
        betad = MODEL.full_coordinates(z)[6:][list(S.RHO_OF_BETA)]
        return np.r_[zdot, betad]

    sol = solve_ivp(rhs, (0.0, 2.0), y0, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=False,
                    t_eval=np.linspace(0, 2, 401))
    assert sol.success
    E = MODEL.energy(sol.y[:8].T)
    assert np.abs(E - E[0]).max() < 1e-8 * abs(E[0])
    # the pendulum really moved: it fell past horizontal
    assert np.abs(sol.y[S.PHI]).max() > math.pi / 2
    residual = []
    for y in sol.y.T:
        rho = np.r_[y[S.Q1], y[8], y[S.PHI], y[S.THETA], y[S.Q2], y[9]]
        gamma = np.empty(2)
        gen.constraint(rho, P, gamma)
        residual.append(np.abs(gamma).max())
    assert max(residual) < 1e-9


# ----------------------------------------------------------------- API
def test_batch_equals_single_calls(rng):
    zs = random_states(rng, 30)
    taus = rng.uniform(-1, 1, (30, 2))
    batch = MODEL.forward_dynamics(zs, taus)
    for z, tau, row in zip(zs, taus, batch):
        np.testing.assert_array_equal(MODEL.forward_dynamics(z, tau), row)
    np.testing.assert_allclose(MODEL.energy(zs), [MODEL.energy(z) for z in zs], rtol=1e-15)


def test_energy_at_the_equilibrium_is_the_pendulum_height():
    p = MODEL.params
    assert MODEL.energy(S.PAPER_EQUILIBRIUM) == pytest.approx(p.mp * p.g * p.lcp, rel=1e-14)


def test_full_coordinates_at_equilibrium():
    rr = MODEL.full_coordinates(S.PAPER_EQUILIBRIUM)
    np.testing.assert_allclose(rr[:6], [0, math.pi / 2, 0, 0, math.pi / 2, math.pi / 2], atol=1e-15)
    np.testing.assert_array_equal(rr[6:], 0.0)


@pytest.mark.parametrize(
    "z, tau, error, words",
    [
        (np.zeros(7), np.zeros(2), StateError, "shape"),
        (np.r_[0, math.nan, 0, 1.5, 0, 0, 0, 0], np.zeros(2), StateError, "non-finite state"),
        (S.PAPER_EQUILIBRIUM, [math.inf, 0.0], StateError, "non-finite input"),
        (S.PAPER_EQUILIBRIUM, np.zeros(3), StateError, "tau"),
        (np.r_[math.pi, 0, 0, 0, 0, 0, 0, 0], np.zeros(2), UnreachableError, "q1"),
    ],
)
def test_bad_input_raises_named_errors(z, tau, error, words):
    with pytest.raises(error, match=words):
        MODEL.forward_dynamics(z, tau)


def test_singular_five_bar_raises():
    # q1 = 0, q2 = pi: elbows at (L, 0) and (L, 0)... use elbows exactly 2L apart instead:
    # C1 = (-L, 0) (q1 = pi), C2 = (L, 0) (q2 = pi): links 2, 3 collinear.
    z = np.r_[math.pi, 0, 0, math.pi, 0, 0, 0, 0]
    with pytest.raises(SingularityError):
        MODEL.forward_dynamics(z, np.zeros(2))


def test_batch_error_names_the_row(rng):
    zs = random_states(rng, 5)
    zs[3, S.PHI] = math.nan
    with pytest.raises(StateError, match="row 3"):
        MODEL.forward_dynamics(zs, np.zeros(2))
