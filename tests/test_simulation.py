"""Closed-loop simulation (Sec. 4.3): the paper's runs, integrators, sensors, knocks and events."""

import math

import numpy as np
import pytest

import sipfbm
from sipfbm import SettingsError, StateError
from sipfbm.core import state as S
from sipfbm.control import LQRController, ZeroController
from sipfbm.model.dynamics import SIPFBM
from sipfbm.scenario.sensors import Sensors
from sipfbm.scenario.disturbances import Knock
from sipfbm.sim.simulation import simulate
from sipfbm.core.columns import CSV_COLUMNS
from sipfbm.sim.trajectory import Trajectory

MODEL = SIPFBM()
PAPER = LQRController(sipfbm.PAPER_K)
Z0 = np.array([0, math.radians(5), -math.radians(5), math.pi / 2, 0, 0, 0, 0])


@pytest.fixture(scope="module")
def paper_runs():
    return {
        "continuous": simulate(MODEL, PAPER, Z0, 5.0, None),
        "zoh": simulate(MODEL, PAPER, Z0, 5.0, 1e-3),
        "reference": simulate(MODEL, PAPER, Z0, 5.0, 1e-3, method="reference"),
    }


def test_paper_gains_balance_the_paper_simulation(paper_runs):
    """From 5 deg / -5 deg, the printed gains bring the tilt below 1e-3 rad by 5 s."""
    for run in paper_runs.values():
        assert run.status == "completed"
        assert run.t[-1] == pytest.approx(5.0)
        assert run.tilt[-1] < 1e-3
        assert np.abs(run.errors[-1]).max() < 1e-3


def test_continuous_and_1ms_zoh_differ_by_little(paper_runs):
    """Sampling at 1 ms changes the response by at most 0.01 rad (measured: 5.2e-3 rad, 0.3 deg)."""
    cont, zoh = paper_runs["continuous"], paper_runs["zoh"]
    np.testing.assert_allclose(cont.t, zoh.t, atol=1e-12)
    assert np.abs(cont.z[:, S.POS] - zoh.z[:, S.POS]).max() < 1e-2


def test_fast_rk4_path_agrees_with_solve_ivp(paper_runs):
    """Classic RK4 at the 1 ms sample matches DOP853 at rtol 1e-10 to 1e-8 rad over 5 s (measured 3.6e-10)."""
    fast, ref = paper_runs["zoh"], paper_runs["reference"]
    assert np.abs(fast.z[:, S.POS] - ref.z[:, S.POS]).max() < 1e-8
    np.testing.assert_allclose(fast.tau, ref.tau, atol=1e-8)


def test_substeps_converge_at_fourth_order(paper_runs):
    ref = paper_runs["reference"]
    err = [np.abs(simulate(MODEL, PAPER, Z0, 2.0, 1e-3, substeps=n).z[:, S.POS] - ref.z[:2001, S.POS]).max()
           for n in (1, 2)]
    assert 8 < err[0] / err[1] < 32


def test_loop_closure_and_energy_are_reported(paper_runs):
    run = paper_runs["zoh"]
    assert run.closure.max() < 1e-12
    assert np.all(np.isfinite(run.energy))
    np.testing.assert_allclose(run.base[0], [MODEL.params.L, MODEL.params.L], atol=1e-15)


def test_free_fall_diverges_and_the_fall_event_fires():
    z0 = S.PAPER_EQUILIBRIUM.copy()
    z0[S.PHI] = math.radians(2.0)
    for dt in (None, 1e-3):
        run = simulate(MODEL, ZeroController(), z0, 3.0, dt)
        assert run.status == "fell"
        assert 0.2 < run.t_event < 1.0
        assert run.t[-1] == pytest.approx(run.t_event)
        assert run.tilt[-1] == pytest.approx(math.radians(30), abs=math.radians(1.0))
        assert np.all(np.diff(np.abs(run.z[:, S.PHI])[::50]) > 0)  # it only ever falls further
        # the free motion conserves energy up to the fall
        assert np.abs(run.energy - run.energy[0]).max() < 1e-6 * run.energy[0]


def test_generic_controller_path_equals_the_compiled_loop():
    """A Python controller goes through the Python loop; the LQR through the compiled one: same numbers."""

    class PythonLQR:
        def reset(self):
            pass

        def __call__(self, t, y):
            return -sipfbm.PAPER_K @ (y - S.PAPER_EQUILIBRIUM)

    sensors = Sensors(counts_per_rev=(4096,) * 4, velocity="filtered", cutoff_hz=30.0)
    knocks = [Knock(0.5, 0.02, (0.2, -0.1))]
    a = simulate(MODEL, PAPER, Z0, 1.0, 1e-3, sensors=sensors, delay=1, knocks=knocks)
    b = simulate(MODEL, PythonLQR(), Z0, 1.0, 1e-3, sensors=sensors, delay=1, knocks=knocks)
    np.testing.assert_allclose(a.z, b.z, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.tau, b.tau, rtol=0, atol=1e-12)


# ------------------------------------------------------------------- sensors
def test_quantized_angles_are_multiples_of_the_encoder_step():
    counts = (4096.0, 2048.0, 1000.0, 4096.0)
    run = simulate(MODEL, PAPER, Z0, 1.0, 1e-3, sensors=Sensors(counts_per_rev=counts))
    steps = 2 * np.pi / np.array(counts)
    ratio = run.y[:, S.POS] / steps
    assert np.abs(ratio - np.round(ratio)).max() < 1e-6
    assert np.abs(run.y[:-1, S.POS] - run.z[:-1, S.POS]).max() <= steps.max() / 2 + 1e-12


def _rate_error_bound(run, dt, fc):
    """Lag of the filtered backward difference: max|qdd| (1/(2 pi fc) + dt)."""
    qdd = np.diff(run.z[:, S.VEL], axis=0) / dt
    return np.abs(qdd).max(axis=0) * (1 / (2 * np.pi * fc) + dt)


def test_filtered_difference_tracks_the_true_rates():
    dt, fc = 1e-3, 50.0
    exact = simulate(MODEL, PAPER, Z0, 3.0, dt, sensors=Sensors(velocity="filtered", cutoff_hz=fc))
    err = np.abs(exact.y[1:-1, S.VEL] - exact.z[1:-1, S.VEL])
    settle = int(5 / (2 * np.pi * fc) / dt)  # five filter time constants from the zero start
    assert np.all(err[settle:].max(axis=0) <= _rate_error_bound(exact, dt, fc))
    # With 4096-count encoders, add the quantization noise through the filter:
    # std of (step/dt) * uniform, low-passed: (step / dt) / sqrt(12) * sqrt(alpha / (2 - alpha)).
    s = Sensors(counts_per_rev=(4096,) * 4, velocity="filtered", cutoff_hz=fc)
    quant = simulate(MODEL, PAPER, Z0, 3.0, dt, sensors=s)
    step, alpha = 2 * np.pi / 4096, s.alpha(dt)
    noise = (step / dt) / math.sqrt(12) * math.sqrt(alpha / (2 - alpha))
    rms = np.sqrt(np.mean((quant.y[settle:-1, S.VEL] - quant.z[settle:-1, S.VEL]) ** 2, axis=0))
    assert np.all(rms < 2 * noise + _rate_error_bound(quant, dt, fc))


def test_noise_is_seeded_and_reproducible():
    s = Sensors(noise_std=(1e-3,) * 4, seed=7)
    a = simulate(MODEL, PAPER, Z0, 0.5, 1e-3, sensors=s)
    b = simulate(MODEL, PAPER, Z0, 0.5, 1e-3, sensors=s)
    np.testing.assert_array_equal(a.y, b.y)
    assert np.std(a.y[:-1, S.PHI] - a.z[:-1, S.PHI]) == pytest.approx(1e-3, rel=0.2)


def test_one_sample_delay_shifts_the_torque():
    a = simulate(MODEL, PAPER, Z0, 0.2, 1e-3)
    b = simulate(MODEL, PAPER, Z0, 0.2, 1e-3, delay=1)
    np.testing.assert_array_equal(b.tau[0], [0.0, 0.0])
    np.testing.assert_allclose(b.tau[1], a.tau[0], rtol=1e-12)


def test_torque_limit_saturates():
    ctrl = LQRController(sipfbm.PAPER_K, tau_limit=0.1)
    run = simulate(MODEL, ctrl, Z0, 1.0, 1e-3)
    assert np.abs(run.tau).max() == pytest.approx(0.1)


# --------------------------------------------------------------------- knocks
def _tip(z, arm):
    """Point at ``arm`` along the pendulum, from the kinematics and the pendulum's centre of mass."""
    from sipfbm.model import numeric_generated as gen

    rho = MODEL.full_coordinates(z)[:6]
    com = np.empty(3)
    gen.pendulum_com(rho, MODEL.params.as_array(), com)
    xb, yb = sipfbm.model.kinematics.direct(z[S.Q1], z[S.Q2])
    base = np.array([xb, yb, 0.0])
    return base + arm / MODEL.params.lcp * (com - base)


def test_a_knock_changes_the_generalized_momentum_by_the_applied_impulse():
    """From rest at the equilibrium, a 1 ms pulse F at the tip gives Mbar qd = J_tip^T F dt."""
    arm, F, d = 0.31, np.array([4.0, -3.0, 0.0]), 1e-3
    z0 = S.PAPER_EQUILIBRIUM.copy()
    run = simulate(MODEL, ZeroController(), z0, 2e-3, 1e-4, knocks=[Knock(0.0, d, tuple(F[:2]), arm=arm)],
                   substeps=4)
    k = int(round(d / 1e-4))
    z1 = run.z[k]
    momentum = MODEL.reduced_matrices(z1).Mbar @ z1[S.VEL]
    eps = 1e-7
    J = np.column_stack([(_tip(z0 + eps * e, arm) - _tip(z0 - eps * e, arm)) / (2 * eps)
                         for e in np.eye(8)[:4]])
    impulse = J.T @ F * d
    np.testing.assert_allclose(momentum, impulse, rtol=2e-3, atol=1e-6 * np.abs(impulse).max())
    assert np.abs(impulse).max() > 1e-3  # the knock really pushed the pendulum
    # after the pulse the generalized momentum no longer receives the force
    assert not np.any(run.tau)


@pytest.mark.parametrize("t0, duration", [(0.1, 0.02), (0.1003, 0.0005), (0.10025, 0.0012), (0.0, 1e-3)])
def test_each_step_receives_exactly_the_knock_impulse_over_it(t0, duration):
    from sipfbm.scenario.disturbances import force_schedule

    dt = 1e-3
    t = np.arange(300) * dt
    F = force_schedule([Knock(t0, duration, (0.3, -0.2))], t, dt)
    np.testing.assert_allclose(F[:, :2].sum(axis=0) * dt, np.array([0.3, -0.2]) * duration, rtol=1e-12)
    on = np.flatnonzero(F[:, 0])
    assert t[on[0]] <= t0 + 1e-12 and t[on[-1]] + dt >= t0 + duration - 1e-12  # no force outside the knock
    assert np.all(np.abs(F[:, 0]) <= 0.3 + 1e-15)


def test_an_aligned_knock_gives_exactly_its_force_on_exactly_its_samples():
    # The paper-experiment knocks: 7.2 / 0.001 etc. are not exact in binary; each covered sample must
    # still get exactly the force (the quantized closed loop amplifies a 1e-16 difference).
    from sipfbm.scenario.disturbances import force_schedule

    dt = 1e-3
    t = np.arange(12001) * dt
    for start in (6.0, 7.2, 8.4, 9.6):
        F = force_schedule([Knock(start, 0.02, (0.3, -0.2))], t, dt)
        on = np.flatnonzero(F[:, 0])
        assert on.size == 20 and on[0] == round(start / dt)
        assert np.all(F[on, 0] == 0.3) and np.all(F[on, 1] == -0.2)


def test_a_knock_shorter_than_a_sample_is_not_lost():
    """A 0.5 ms knock between two 1 ms samples: the sampled run follows the exact (continuous) one."""
    knock = [Knock(0.1002, 0.0005, (0.3, 0.0))]
    z0 = S.PAPER_EQUILIBRIUM.copy()
    quiet = simulate(MODEL, ZeroController(), z0, 0.15, 1e-3)
    sampled = simulate(MODEL, ZeroController(), z0, 0.15, 1e-3, knocks=knock, substeps=4)
    exact = simulate(MODEL, ZeroController(), z0, 0.15, None, knocks=knock)
    assert exact.status == sampled.status == "completed"
    moved = exact.z[-1] - quiet.z[-1]
    assert np.abs(moved[S.VEL]).max() > 1e-3  # the knock pushed
    np.testing.assert_allclose(sampled.z[-1] - quiet.z[-1], moved, rtol=2e-2, atol=1e-9)
    np.testing.assert_allclose(np.diff(exact.t), 1e-3, rtol=1e-9)  # output stays on the 1 ms grid


def test_a_continuous_run_shorter_than_the_output_step_has_its_end_point():
    run = simulate(MODEL, PAPER, Z0, 1e-9, None)
    assert run.status == "completed" and run.t.tolist() == [0.0, 1e-9] and run.z.shape == (2, 8)


def test_knocked_experiment_recovers():
    knocks = [Knock(1.0, 0.02, (0.3, 0.0)), Knock(2.0, 0.02, (0.0, -0.3))]
    run = simulate(MODEL, PAPER, S.PAPER_EQUILIBRIUM, 4.0, 1e-3, knocks=knocks)
    assert run.status == "completed"
    assert run.tilt[int(1.0 / 1e-3)] == 0.0 and run.tilt.max() > math.radians(1)
    assert run.tilt[-1] < math.radians(0.1)


# ---------------------------------------------------------- results and errors
def test_trajectory_csv_round_trip(tmp_path):
    run = simulate(MODEL, PAPER, Z0, 0.1, 1e-3)
    path = run.to_csv(tmp_path / "trajectory.csv")
    header = path.read_text().splitlines()[0]
    assert header == ",".join(CSV_COLUMNS)
    assert header == "t,q1,phi,theta,q2,dq1,dphi,dtheta,dq2,beta1,beta2,tau1,tau2,xb,yb"
    back = Trajectory.from_csv(path)
    np.testing.assert_array_equal(back.z, run.z)
    np.testing.assert_array_equal(back.tau, run.tau)


def test_a_run_that_falls_keeps_its_trajectory():
    z0 = S.PAPER_EQUILIBRIUM.copy()
    z0[S.THETA] = math.radians(3)
    run = simulate(MODEL, ZeroController(), z0, 5.0, 1e-3)
    assert run.status == "fell" and "fell past 30 deg" in run.message
    assert len(run.t) == len(run.z) == len(run.tau) > 100
    assert run.summary()["status"] == "fell"


def test_a_controller_that_returns_nan_is_named():
    class Broken:
        def __call__(self, t, y):
            return np.array([np.nan, 0.0])

    with pytest.raises(StateError, match="non-finite torque"):
        simulate(MODEL, Broken(), Z0, 0.1, 1e-3)


@pytest.mark.parametrize(
    "kwargs, words",
    [
        (dict(t_final=-1.0), "t_final"),
        (dict(dt=0.0), "dt"),
        (dict(delay=2), "delay"),
        (dict(method="euler"), "method"),
        (dict(substeps=0), "substeps"),
        (dict(fall_limit=1e-300), "fall_limit"),
        (dict(rtol=0.0), "rtol"),
        (dict(knocks=[{"t": 0}]), "duration"),
    ],
)
def test_bad_settings_are_settings_errors_that_name_the_setting(kwargs, words):
    args = dict(model=MODEL, controller=PAPER, z0=Z0, t_final=1.0, dt=1e-3)
    args.update(kwargs)
    with pytest.raises(SettingsError, match=words) as info:
        simulate(**args)
    assert words in info.value.settings


def test_a_bad_start_is_a_state_error():
    with pytest.raises(StateError, match="z0"):
        simulate(MODEL, PAPER, np.r_[Z0[:7], np.nan], 1.0, 1e-3)


@pytest.mark.parametrize("t0, duration", [(0.7, 0.02), (6.0, 0.02), (0.1234567, 0.0013), (0.3, 1e-4)])
def test_a_continuous_run_with_a_knock_completes_on_its_output_grid(t0, duration):
    # A knock edge within round-off of an output time put that time outside both pieces' spans
    # (solve_ivp: "Values in t_eval are not within t_span"): 72 of 499 start times failed.
    t_final = max(1.0, t0 + 0.5)
    run = simulate(MODEL, PAPER, Z0, t_final, None, knocks=[Knock(t0, duration, (0.1, 0.0))])
    assert run.status == "completed"
    np.testing.assert_allclose(run.t, np.linspace(0.0, t_final, len(run.t)), atol=1e-12)
    assert len(run.t) == int(round(t_final / 1e-3)) + 1


@pytest.mark.parametrize("dt", [None, 1e-3])
def test_a_start_past_the_fall_limit_is_reported_at_t_0_in_both_paths(dt):
    # Continuous runs reported 'fell' at 0.83 s, when the tilt came back under the limit.
    run = simulate(MODEL, PAPER, Z0, 1.0, dt, fall_limit=math.radians(1.0))
    assert run.status == "fell" and run.t_event == 0.0 and len(run.t) == 1
    assert "1 deg" in run.message
