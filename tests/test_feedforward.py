"""Feedforward (issue 11): the reduced model's own solution along a reference; slow limit; point-mass closed form."""

import math

import numpy as np
import pytest

import sipfbm
from sipfbm import Parameters
from sipfbm.model import kinematics as kin
from sipfbm.core import state as S
from sipfbm.tracking import references as R
from sipfbm.tracking.feedforward import feedforward, pendulum_axis, pendulum_time_constant

P = Parameters()


class Parabola(R.Reference):
    """Constant acceleration ``a`` through ``p0`` at t = 0 (no holds: for the closed form only)."""

    kind = "parabola"

    def __init__(self, p0, v0, a, start, end):
        self.p0, self.v0, self.a = (np.asarray(v, float) for v in (p0, v0, a))
        self.start, self.end = start, end

    def evaluate(self, t):
        t = np.asarray(t, float)[..., None]
        one = np.ones_like(t)
        return R.ReferenceSample(self.p0 + self.v0 * t + self.a * t**2 / 2, self.v0 + self.a * t, self.a * one,
                                 0 * self.a * one)


def _model_residual(ff):
    """|f(z_ref, tau_ff) - d z_ref / dt| on the interior samples (central differences of z_ref in time)."""
    model = sipfbm.SIPFBM(ff.params)
    h = ff.t[1] - ff.t[0]
    zdot = model.forward_dynamics(ff.z, ff.tau)
    fd = (ff.z[2:] - ff.z[:-2]) / (2 * h)
    return np.abs(zdot[1:-1, S.VEL] - fd[:, S.VEL]).max(), np.abs(zdot[1:-1, S.POS] - fd[:, S.POS]).max()


def test_feedforward_solves_the_reduced_model_along_a_figure_eight():
    ref = R.FigureEight((0.127, 0.1), (0.09, 0.05), 6.0, cycles=1, ramp=3.0, start=1.5)
    ff = feedforward(ref, P)
    acc_err, rate_err = _model_residual(ff)
    # accelerations up to ~1 rad/s^2 (the joints), lean accelerations up to ~0.3: residual at the
    # level of the second-order differences of 5 ms samples
    assert acc_err < 2e-3 and rate_err < 2e-4
    assert ff.info["iterations"] >= 1 and ff.info["peak_lean_deg"] < 2.0
    z, tau = ff.at(4.0)  # the joints on the reference by inverse kinematics
    q1, q2 = kin.inverse(*ref.position(4.0), P)
    assert z[S.Q1] == pytest.approx(q1, abs=1e-9) and z[S.Q2] == pytest.approx(q2, abs=1e-9)


def test_a_hold_is_the_models_own_equilibrium():
    ff = feedforward(R.Hold((0.15, 0.1)), P)
    q1, q2 = kin.inverse(0.15, 0.1, P)
    np.testing.assert_allclose(ff.z, np.tile(S.upright_state(q1, q2), (len(ff.t), 1)), atol=1e-12)
    np.testing.assert_allclose(ff.tau, 0.0, atol=1e-12)


def test_slow_reference_gives_the_quasi_static_lean():
    """Along a slow circle the lean is the model's equilibrium lean for the base acceleration (quasi-static)."""
    slow = R.Circle((0.127, 0.127), 0.03, 40.0, cycles=0.5, ramp=20.0)
    ff = feedforward(slow, P)
    lean, qs = ff.z[:, [S.PHI, S.THETA]], ff.quasi_static
    assert np.abs(lean - qs).max() < 2e-3 * np.abs(qs).max()  # (omega / omega_p)^2 = 6e-4
    # and the quasi-static lean is what the model needs to hold still: with the feedforward torques, the
    # model's lean accelerations there are a hundredth of those of the pendulum held upright (measured 4.5e-4;
    # the lean is only 7.5e-5 rad here, so an absolute bound would not tell it from no lean at all)
    model = sipfbm.SIPFBM(P)

    def lean_acceleration(lean):
        z = ff.z.copy()
        z[:, [S.PHI, S.THETA]], z[:, [S.DPHI, S.DTHETA]] = lean, 0.0
        return np.abs(model.forward_dynamics(z, ff.tau)[:, [S.DPHI, S.DTHETA]]).max()

    assert lean_acceleration(qs) < 1e-2 * lean_acceleration(0.0 * qs)


def test_point_mass_under_constant_acceleration_leans_along_a_and_g():
    """Closed form: a point mass on a pivot accelerating at a leans along (a_x, a_y, g)."""
    pm = P.replace(Ipx=1e-12, Ipz=1e-12)
    a = np.array([0.1, -0.06])
    ref = Parabola((0.127, 0.127), -0.25 * a, a, -1.0, 1.5)
    ff = feedforward(ref, pm, preview=0.0, step=2e-3, margin=0.1)
    beta1, _ = kin.passive_angles(ff.z[:, S.Q1], ff.z[:, S.Q2], pm)
    axis = pendulum_axis(ff.z[:, S.PHI], ff.z[:, S.THETA], ff.z[:, S.Q1] + beta1)
    expected = np.r_[a, pm.g] / np.linalg.norm(np.r_[a, pm.g])
    inner = (ff.t > -0.2) & (ff.t < 0.7)  # 6 time constants from the ends of the samples (their boundary rows)
    np.testing.assert_allclose(axis[inner], np.tile(expected, (inner.sum(), 1)), atol=2e-5)
    assert math.degrees(ff.lean[inner].mean()) == pytest.approx(math.degrees(math.atan(np.hypot(*a) / pm.g)),
                                                                abs=2e-3)


def test_preview_leans_before_the_move():
    ref = R.Step((0.06, 0.08), (0.2, 0.12), 1.5, start=2.0)
    ff = feedforward(ref, P)
    tau_p = pendulum_time_constant(P)
    assert tau_p == pytest.approx(0.157, abs=1e-3)
    before = (ff.t > ref.start - 0.3) & (ff.t < ref.start)
    assert ff.lean[before].max() > 1e-3  # the pendulum starts to fall the way it will lean
    assert ff.lean[ff.t < ref.start - 1.2].max() < 2e-3 * ff.lean.max()


def test_too_much_lean_and_too_fast_are_refused():
    with pytest.raises(R.InfeasibleReferenceError) as info:
        feedforward(R.Circle((0.127, 0.127), 0.03, 1.2), P, lean_limit=math.radians(2.0))
    assert info.value.reason == "lean" and "deg" in str(info.value)
    with pytest.raises(R.InfeasibleReferenceError) as info:
        feedforward(R.Step((0.06, 0.08), (0.2, 0.12), 0.6), P)
    assert info.value.reason == "lean"
    with pytest.raises(R.InfeasibleReferenceError) as info:
        feedforward(R.Step((0.06, 0.08), (0.2, 0.12), 1.5), P, max_iterations=1, tol=1e-15)
    assert info.value.reason == "dynamics" and "did not converge" in str(info.value)
