"""State estimation (sipfbm.estimation): the filtered difference, the steady-state Kalman filter, the EKF, and
the controller fed by them (Estimated).

The closed-loop runs use coarse encoders (512 and 1024 counts per revolution, rates from the sensors'
filtered difference) at 1 kHz. Each estimator is replayed on a run's measurements and torques, so that all
three see the same data; the margins asserted are below the ones measured (docs/estimation.md has the
numbers).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import sipfbm
from sipfbm import Parameters, SettingsError, StateError
from sipfbm.core import state as S
from sipfbm.control import LQRController
from sipfbm.control.lqr import zoh
from sipfbm.model.dynamics import SIPFBM
from sipfbm.estimation import (ESTIMATORS, VARIANCE_FLOOR, Estimated, Estimator, ExtendedKalman, SampleStep,
                               SteadyStateKalman, VelocityFilter, estimator_for, measurement_variance,
                               with_estimator)
from sipfbm.estimation.base import MAX_GAP_SAMPLES
from sipfbm.estimation.filters import C_ANGLES
from sipfbm.scenario.sensors import Sensors
from sipfbm.sim.simulation import simulate

DT = 1e-3
MODEL = SIPFBM()
PAPER = LQRController(sipfbm.PAPER_K)
#: A rig with every extension: viscous and Coulomb friction, rotor inertia, an actuator lag.
RIG = Parameters(b_q1=2e-3, b_q2=2e-3, b_phi=1e-4, b_theta=1e-4, Jr1=2e-4, Jr2=2e-4, Fc_q1=2e-3, Fc_q2=2e-3,
                 T_act=2e-3)


def start(phi_deg: float, theta_deg: float) -> np.ndarray:
    z = S.PAPER_EQUILIBRIUM.copy()
    z[S.PHI], z[S.THETA] = math.radians(phi_deg), math.radians(theta_deg)
    return z


def coarse(counts: int, seed: int = 11) -> Sensors:
    return Sensors(counts_per_rev=(counts,) * 4, velocity="filtered", seed=seed)


def replay(estimator, run) -> np.ndarray:
    """The estimates of ``estimator`` on the run's measurements, fed the torque applied over each last sample."""
    estimator.reset()
    out, tau = [], np.zeros(2)
    for i in range(len(run.t) - 1):
        out.append(estimator.update(run.t[i], run.y[i], tau))
        tau = run.tau[i]
    return np.array(out)


def rms(a: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(a ** 2, axis=0))


@pytest.fixture(scope="module")
def raw_runs():
    """The paper's LQR on the raw measurements from 3 deg / -2 deg, 3 s, at 512 and 1024 counts."""
    return {c: simulate(MODEL, PAPER, start(3, -2), 3.0, DT, sensors=coarse(c)) for c in (512, 1024)}


def test_velocity_filter_is_the_sensor_models_filter(raw_runs):
    """Fed the angles of a filtered-rate run, the baseline gives back the measurement, bit for bit."""
    run = raw_runs[1024]
    est = VelocityFilter(DT, coarse(1024))
    np.testing.assert_array_equal(replay(est, run), run.y[:-1])
    other = VelocityFilter(DT, coarse(1024), cutoff_hz=10.0)  # a different cutoff is a different filter
    assert not np.array_equal(replay(other, run)[:, S.VEL], run.y[:-1, S.VEL])


@pytest.mark.parametrize("counts", [512, 1024])
def test_kalman_and_ekf_rates_beat_the_filtered_difference(raw_runs, counts):
    """After 0.5 s, each rate's RMS error is at least 10x below the filtered difference's (measured: 16-51x)."""
    run = raw_runs[counts]
    assert run.status == "completed"
    truth = run.z[:-1]
    err = {name: rms((replay(estimator_for(name, None, DT, coarse(counts)), run) - truth)[500:])
           for name in ESTIMATORS}
    for name in ("kalman", "ekf"):
        assert np.all(err[name][S.VEL] < err["filter"][S.VEL] / 10), (name, err)


def test_measurement_noise_is_the_quantization_step():
    """R is q^2/12 per angle, plus the Gaussian noise's variance; exact angles sit at the floor."""
    s = Sensors(counts_per_rev=(512, 1024, 2048, 4096), noise_std=(0.0, 1e-3, 0.0, 2e-4))
    q = 2 * math.pi / np.array([512, 1024, 2048, 4096])
    np.testing.assert_allclose(measurement_variance(s), q ** 2 / 12 + np.array([0, 1e-6, 0, 4e-8]), rtol=1e-14)
    np.testing.assert_array_equal(measurement_variance(None), np.full(4, VARIANCE_FLOOR))
    kf = SteadyStateKalman(None, DT, s)
    np.testing.assert_allclose(np.diag(kf.R), measurement_variance(s), rtol=0)


def test_kalman_gain_is_the_dare_solution():
    """Checked without SciPy: P solves the filter's Riccati equation, is positive definite and stabilizing,
    and the gain and covariances are the Kalman filter's."""
    s = coarse(512)
    kf = SteadyStateKalman(None, DT, s, torque_std=0.01, accel_std=0.0)  # the torque's noise alone
    Ad, Bd = zoh(*MODEL.linearize(), DT)
    np.testing.assert_allclose(kf.Ad, Ad, rtol=0, atol=0)
    np.testing.assert_allclose(kf.Qd, Bd @ np.diag([1e-4, 1e-4]) @ Bd.T, rtol=1e-14, atol=0)
    C, P, R = C_ANGLES, kf.P_prior, kf.R
    Sinv = np.linalg.inv(C @ P @ C.T + R)
    riccati = Ad @ P @ Ad.T - Ad @ P @ C.T @ Sinv @ C @ P @ Ad.T + kf.Qd
    assert np.abs(riccati - P).max() < 1e-9 * np.abs(P).max()
    assert np.linalg.eigvalsh(P).min() > 0
    np.testing.assert_allclose(kf.L, P @ C.T @ Sinv, rtol=1e-9, atol=1e-12)
    assert np.abs(np.linalg.eigvals(Ad @ (np.eye(8) - kf.L @ C))).max() < 1  # the error dynamics are stable
    np.testing.assert_allclose(kf.P, (np.eye(8) - kf.L @ C) @ P, rtol=1e-12, atol=1e-18)
    np.testing.assert_allclose(Ad @ kf.P @ Ad.T + kf.Qd, P, rtol=1e-7, atol=1e-12 * np.abs(P).max())


def test_ekf_agrees_with_the_kalman_filter_in_the_linear_regime():
    """From 0.5 deg with 4096-count encoders, after 1 s the EKF and the KF differ by under a tenth of their
    error (measured: 0.3-2.1 %), and the EKF's covariance has converged to the KF's (measured: 0.6 %)."""
    s = coarse(4096, seed=5)
    run = simulate(MODEL, PAPER, start(0.5, -0.3), 2.0, DT, sensors=s)
    kf, ekf = SteadyStateKalman(None, DT, s), ExtendedKalman(None, DT, s)
    a, b = replay(kf, run), replay(ekf, run)
    tail = slice(1000, None)
    assert np.all(rms((a - b)[tail]) < 0.1 * rms((a - run.z[:-1])[tail]))
    assert np.abs(np.diag(ekf.P) / np.diag(kf.P) - 1).max() < 0.05
    assert ekf.restarts == 0


def _rk4(model: SIPFBM, z: np.ndarray, tau: np.ndarray, h: float) -> np.ndarray:
    """The test's own classic RK4 of forward_dynamics (the oracle of SampleStep)."""
    f = model.forward_dynamics
    k1 = f(z, tau)
    k2 = f(z + h / 2 * k1, tau)
    k3 = f(z + h / 2 * k2, tau)
    k4 = f(z + h * k3, tau)
    return z + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


@pytest.mark.parametrize("params", [Parameters(), RIG.replace(T_act=0.0)], ids=["table1", "friction-rotors"])
def test_the_ekf_prediction_is_rk4_of_forward_dynamics(params):
    model = SIPFBM(params)
    Z = np.array([start(4, -3) + [0.01, 0, 0, -0.02, 0.3, -0.5, 0.4, 0.2], start(-2, 1)])
    TAU = np.array([[0.05, -0.02], [-0.1, 0.03]])
    for substeps in (1, 3):
        out, status, _ = SampleStep(model, DT, substeps)(Z, TAU, np.zeros(2))
        assert not status.any()
        for z, tau, got in zip(Z, TAU, out):
            want = z
            for _ in range(substeps):
                want = _rk4(model, want, tau, DT / substeps)
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("name", ["kalman", "ekf"])
def test_estimated_lqr_balances_with_512_count_encoders(name):
    """From 3 deg with 512-count encoders, 6 s: over the last 3 s the estimated loop's tilt RMS is below 0.8 of
    the raw LQR's (measured: 0.48-0.71 over four starts and seeds) and its torque RMS below a tenth (measured:
    1/65: the raw rates make the torque chatter by about 1 N m from sample to sample)."""
    s, z0 = coarse(512, seed=2), start(3, -3)
    raw = simulate(MODEL, PAPER, z0, 6.0, DT, sensors=s)
    est = simulate(MODEL, Estimated(PAPER, estimator_for(name, None, DT, s)), z0, 6.0, DT, sensors=s)
    assert raw.status == est.status == "completed"
    tail = raw.t >= 3.0
    assert rms(est.tilt[tail]) < 0.8 * rms(raw.tilt[tail])
    assert np.all(rms(est.tau[tail]) < 0.1 * rms(raw.tau[tail]))


class Recorder:
    """A controller that remembers what it was given."""

    def __init__(self) -> None:
        self.seen: list[np.ndarray] = []

    def reset(self) -> None:
        self.seen = []

    def __call__(self, t, y):
        self.seen.append(np.array(y))
        return PAPER(t, y)


@pytest.mark.parametrize("delay", [0, 1])
def test_estimated_feeds_the_torque_that_acted_over_the_last_sample(raw_runs, delay):
    """The controller sees exactly the estimator's estimates of the run's measurements, the estimator fed the
    torque the plant got over each last sample (with the loop's delay counted)."""
    s = coarse(1024)
    rec = Recorder()
    run = simulate(MODEL, Estimated(rec, SteadyStateKalman(None, DT, s), delay=delay), start(3, -2), 1.0, DT,
                   sensors=s, delay=delay)
    assert run.status == "completed"
    np.testing.assert_array_equal(np.array(rec.seen), replay(SteadyStateKalman(None, DT, s), run))
    if delay:  # feeding the commands instead (the delay forgotten) gives other estimates
        est = SteadyStateKalman(None, DT, s)
        commands = run.tau[1:]  # with a delay of 1, the plant gets at sample i what was returned at call i - 1
        seen = [est.update(run.t[i], run.y[i], commands[i - 1] if i else np.zeros(2)) for i in range(len(run.t) - 1)]
        assert np.abs(np.array(seen) - np.array(rec.seen))[:, S.VEL].max() > 1e-4


@pytest.mark.parametrize("name", ESTIMATORS)
def test_reset_restores_the_initial_state(raw_runs, name):
    run = raw_runs[512]
    est = estimator_for(name, None, DT, coarse(512))
    first = replay(est, run)[:400]
    est.update(9.0, run.y[900] + 0.01, np.array([0.3, -0.3]))  # disturb it
    again = replay(est, run)[:400]  # replay resets
    np.testing.assert_array_equal(first, again)
    c = Estimated(PAPER, est)
    a = simulate(MODEL, c, start(3, -2), 0.3, DT, sensors=coarse(512)).tau
    b = simulate(MODEL, c, start(3, -2), 0.3, DT, sensors=coarse(512)).tau  # simulate resets the controller
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", ESTIMATORS)
def test_bad_measurements_are_state_errors(name):
    est = estimator_for(name, None, DT, coarse(1024))
    y = S.PAPER_EQUILIBRIUM.copy()
    est.update(0.0, y, np.zeros(2))
    bad = [(y[:7], np.zeros(2)), (np.r_[y, 0.0], np.zeros(2)), (np.where(np.arange(8) == 1, np.nan, y), np.zeros(2)),
           (np.where(np.arange(8) == 6, np.inf, y), np.zeros(2)), (y, np.array([np.nan, 0.0])), (y, np.zeros(3)),
           (y.astype(complex), np.zeros(2)), ("state", np.zeros(2))]
    for yb, tau in bad:
        with pytest.raises(StateError):
            est.update(1e-3, yb, tau)
    with pytest.raises(StateError, match="time"):
        est.update(float("nan"), y, np.zeros(2))
    z = est.update(1e-3, y, np.zeros(2))  # the refused calls left it usable
    assert z.shape == (8,) and np.all(np.isfinite(z))


def test_ekf_restarts_rather_than_returning_nan():
    """An estimate driven where the five-bar cannot assemble restarts the EKF from the measurement."""
    ekf = ExtendedKalman(None, DT, coarse(1024))
    far = S.PAPER_EQUILIBRIUM.copy()
    far[S.Q1], far[S.Q2] = 2.5, -2.5  # elbows too far apart
    outs = [ekf.update(k * DT, y, np.zeros(2)) for k, y in enumerate([S.PAPER_EQUILIBRIUM, far, far, far])]
    assert ekf.restarts >= 1
    assert all(np.all(np.isfinite(z)) for z in outs)
    np.testing.assert_array_equal(outs[-1], np.r_[far[S.POS], np.zeros(4)])


def test_estimator_for_names_and_settings():
    s = coarse(1024)
    for name, cls in zip(ESTIMATORS, (VelocityFilter, SteadyStateKalman, ExtendedKalman)):
        est = estimator_for(name, None, DT, s)
        assert type(est) is cls and isinstance(est, Estimator)
    with pytest.raises(SettingsError, match=r"'kalmann'.*filter, kalman, ekf") as exc:
        estimator_for("kalmann", None, DT, s)
    assert exc.value.settings == ("estimator",)
    with pytest.raises(SettingsError) as exc:
        estimator_for("kalman", None, 0.0, s)
    assert exc.value.settings == ("dt",)
    for name, options, setting in [("kalman", {"torque_std": -1.0}, "torque_std"),
                                   ("ekf", {"torque_std": [0.1, float("nan")]}, "torque_std"),
                                   ("ekf", {"rate_std0": 0.0}, "rate_std0"), ("kalman", {"accel_std": -1.0}, "accel_std"),
                                   ("filter", {"cutoff_hz": -5.0}, "cutoff_hz"),
                                   ("kalman", {"no_such_option": 1}, "estimator")]:
        with pytest.raises(SettingsError) as exc:
            estimator_for(name, None, DT, s, **options)
        assert exc.value.settings == (setting,), (name, options)
    with pytest.raises(SettingsError) as exc:
        estimator_for("ekf", {"m": 1.0}, DT, s)
    assert exc.value.settings == ("params",)
    with pytest.raises(SettingsError) as exc:
        estimator_for("filter", None, DT, {"counts": 512})
    assert exc.value.settings == ("sensors",)


def test_estimated_is_a_controller():
    est = SteadyStateKalman(None, DT, coarse(1024))
    c = Estimated(LQRController(sipfbm.PAPER_K, tau_limit=0.5), est)
    assert isinstance(c, sipfbm.Controller)
    np.testing.assert_array_equal(c.tau_limit, [0.5, 0.5])
    np.testing.assert_array_equal(c.z_eq, S.PAPER_EQUILIBRIUM)
    assert "Estimated(LQRController" in repr(c) and "SteadyStateKalman" in repr(c)
    c(0.0, S.PAPER_EQUILIBRIUM)
    c(0.0, S.PAPER_EQUILIBRIUM)  # a repeated reading (the real-time loop's) is one sample on
    with pytest.raises(StateError, match="forward in time"):
        c(-1e-3, S.PAPER_EQUILIBRIUM)
    # the continuous simulation evaluates its controller inside the integrator: refused, not garbage
    with pytest.raises(StateError, match="sampled control"):
        simulate(MODEL, c, start(1, 0), 0.05, None)
    for bad in [dict(controller=None, estimator=est), dict(controller=PAPER, estimator=PAPER),
                dict(controller=PAPER, estimator=est, delay=-1), dict(controller=PAPER, estimator=est, delay=True)]:
        with pytest.raises(SettingsError):
            Estimated(bad.pop("controller"), bad.pop("estimator"), **bad)


def test_every_estimator_takes_a_rig_with_extensions():
    """Friction, rotors and a 2 ms actuator lag: the EKF (which models them all) has rates 10x better than the
    filtered difference (measured: 43-95x); the linear KF (no lag, no Coulomb friction) is still better
    (measured: 0.14-0.42 of the filter's error), and both balance the rig."""
    s, z0 = coarse(1024, seed=3), start(3, -2)
    K = sipfbm.design_controller("dlqr", RIG, DT)
    model = SIPFBM(RIG)
    raw = simulate(model, K, z0, 2.0, DT, sensors=s)
    err = {name: rms((replay(estimator_for(name, RIG, DT, s), raw) - raw.z[:-1])[500:])[S.VEL] for name in ESTIMATORS}
    assert np.all(err["ekf"] < err["filter"] / 10), err
    assert np.all(err["kalman"] < 0.7 * err["filter"]), err
    for name in ("kalman", "ekf"):
        assert simulate(model, Estimated(K, estimator_for(name, RIG, DT, s)), z0, 2.0, DT,
                        sensors=s).status == "completed"


def test_pendulum_acceleration_noise_follows_a_knock():
    """A knock is a force on the pendulum, which torque noise cannot explain: with ``accel_std`` the Kalman
    filter's pendulum rates over the 0.3 s after a knock are closer (measured: 0.47 -> 0.15 and 0.60 -> 0.20
    rad/s at 10 rad/s^2), at a price in a quiet run."""
    s = coarse(1024)
    run = simulate(MODEL, PAPER, S.PAPER_EQUILIBRIUM, 1.5, DT, sensors=s,
                   knocks=[sipfbm.Knock(1.0, 0.02, (0.5, 0.3))])
    assert run.status == "completed"
    window = slice(1000, 1300)
    err = {a: rms((replay(SteadyStateKalman(None, DT, s, accel_std=a), run) - run.z[:-1])[window])
           for a in (0.0, 10.0)}
    assert np.all(err[10.0][[S.DPHI, S.DTHETA]] < 0.6 * err[0.0][[S.DPHI, S.DTHETA]]), err
    kf = SteadyStateKalman(None, DT, s, accel_std=10.0)
    Ga = np.vstack([DT ** 2 / 2 * np.eye(4), DT * np.eye(4)])
    want = SteadyStateKalman(None, DT, s, accel_std=0.0).Qd + Ga @ np.diag([0, 100.0, 100.0, 0]) @ Ga.T
    np.testing.assert_allclose(kf.Qd, want, rtol=1e-14, atol=0)


def test_with_estimator_wraps_by_name_or_not_at_all():
    s = coarse(1024)
    assert with_estimator(PAPER, None, None, DT, s) is PAPER
    c = with_estimator(PAPER, "ekf", None, DT, s, delay=1, torque_std=0.01)
    assert isinstance(c, Estimated) and isinstance(c.estimator, ExtendedKalman) and c.delay == 1
    np.testing.assert_array_equal(c.estimator.torque_std, [0.01, 0.01])
    with pytest.raises(SettingsError, match="'ekff'"):
        with_estimator(PAPER, "ekff", None, DT, s)

    class Slow(LQRController):
        control_period = 0.02

    with pytest.raises(SettingsError, match="every 0.02 s"):  # a slow controller cannot be fed every sample
        with_estimator(Slow(sipfbm.PAPER_K), "kalman", None, DT, s)


def test_a_missed_sample_is_bridged_by_prediction_and_a_stall_restarts():
    """The real-time loop stamps readings with its clock: a gap of k samples is k predictions under the held
    torque, then one correction; a gap over MAX_GAP_SAMPLES starts afresh, as the first update does."""
    kf = SteadyStateKalman(None, DT, coarse(1024))
    y0, y1 = S.PAPER_EQUILIBRIUM.copy(), S.PAPER_EQUILIBRIUM + [0.002, -0.003, 0.004, 0.001, 0, 0, 0, 0]
    tau = np.array([0.05, -0.04])
    kf.update(0.0, y0, np.zeros(2))
    got = kf.update(3 * DT, y1, tau)  # two samples missed
    x = np.zeros(8)
    for _ in range(3):
        x = kf.Ad @ x + kf.Bd @ tau
    want = S.PAPER_EQUILIBRIUM + x + kf.L @ (y1[S.POS] - S.PAPER_EQUILIBRIUM[S.POS] - x[S.POS])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
    for name in ESTIMATORS:
        est = estimator_for(name, None, DT, coarse(1024))
        est.update(0.0, y0, np.zeros(2))
        first = est.update(0.0 + (MAX_GAP_SAMPLES + 1) * DT, y1, tau)
        np.testing.assert_array_equal(first, np.r_[y1[S.POS], np.zeros(4)])


def test_estimated_runs_behind_the_benchmarks_actuator():
    """The benchmark's Python path wraps a controller in its Actuator (a delay of n samples): with the same
    delay, the estimator is fed exactly the torque the plant got."""
    from sipfbm.benchmark.actuator import Actuator

    s, rec = coarse(1024), Recorder()
    wrapped = Actuator(Estimated(rec, SteadyStateKalman(None, DT, s), delay=2), DT, delay=2)
    run = simulate(MODEL, wrapped, start(2, 1), 1.0, DT, sensors=s)
    assert run.status == "completed"
    np.testing.assert_array_equal(np.array(rec.seen), replay(SteadyStateKalman(None, DT, s), run))


def test_the_kalman_filter_is_linearized_where_the_controller_holds_the_pendulum():
    s = coarse(1024)
    z_eq = S.upright_state(0.2, math.pi / 2 + 0.1)
    c = with_estimator(LQRController(sipfbm.PAPER_K, z_eq=z_eq), "kalman", None, DT, s)
    np.testing.assert_array_equal(c.estimator.z_eq, z_eq)
    np.testing.assert_array_equal(c.estimator.Ad, zoh(*MODEL.linearize(z_eq), DT)[0])
    z = c.estimator.update(0.0, z_eq, np.zeros(2))
    np.testing.assert_array_equal(z, z_eq)
    for bad in (start(1, 0), [0.0] * 7, "upright"):  # tilted, short, not numbers
        with pytest.raises(SettingsError) as exc:
            SteadyStateKalman(None, DT, s, z_eq=bad)
        assert exc.value.settings == ("z_eq",)
