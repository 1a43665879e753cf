"""The compiled continuous path (sipfbm.engine.continuous) against solve_ivp, the reference (DOP853, rtol 1e-10)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import sipfbm
from sipfbm.scenario import spec as scenario
from sipfbm.core import state as S
from sipfbm.control import LQRController
from sipfbm.scenario.disturbances import Knock
from sipfbm.sim.simulation import simulate

MODEL = sipfbm.SIPFBM()
PAPER = LQRController(sipfbm.PAPER_K)
Z0 = np.array([0, math.radians(5), -math.radians(5), math.pi / 2, 0, 0, 0, 0])
NO_GAIN = LQRController(np.zeros((2, 8)))


def _both(*args, **kwargs):
    fast = simulate(*args, **kwargs)
    ref = simulate(*args, method="solve_ivp", **kwargs)
    assert fast.meta["method"] == "dopri5" and ref.meta["method"] == "solve_ivp"
    return fast, ref


def test_the_paper_simulation_is_within_1e_9_rad_of_the_reference():
    sc = scenario.load("paper-simulation")
    model = sipfbm.SIPFBM(sc.params)
    ctrl = LQRController(sipfbm.PAPER_K)
    fast, ref = _both(model, ctrl, sc.z0, sc.t_final, None, rtol=1e-10, atol=1e-12)
    assert fast.status == ref.status == "completed" and fast.message == ref.message
    np.testing.assert_array_equal(fast.t, ref.t)  # the same output grid
    assert np.abs(fast.z[:, S.POS] - ref.z[:, S.POS]).max() <= 1e-9  # measured 3.1e-11 rad
    assert np.abs(fast.z[:, S.VEL] - ref.z[:, S.VEL]).max() <= 1e-7  # measured 1.5e-9 rad/s
    np.testing.assert_allclose(fast.tau, ref.tau, atol=1e-8)
    assert fast.t_event is None and ref.t_event is None


def test_a_knock_gives_the_reference_impulse():
    knocks = [Knock(0.3, 0.02, (0.3, -0.2))]
    z0 = S.PAPER_EQUILIBRIUM.copy()
    fast, ref = _both(MODEL, PAPER, z0, 1.0, None, knocks=knocks)
    quiet = simulate(MODEL, PAPER, z0, 1.0, None)
    assert fast.status == ref.status == "completed"
    after = int(round(0.33 / 1e-3))
    kick_fast = fast.z[after] - quiet.z[after]
    kick_ref = ref.z[after] - quiet.z[after]
    assert np.abs(kick_ref[S.VEL]).max() > 1e-2  # the knock pushed
    np.testing.assert_allclose(kick_fast, kick_ref, rtol=1e-6, atol=1e-9)
    assert np.abs(fast.z - ref.z).max() < 1e-8


@pytest.mark.parametrize("t0, duration", [(0.1234567, 0.0013), (0.3, 1e-4), (0.7, 0.02)])
def test_a_knock_between_output_times_keeps_the_grid(t0, duration):
    fast, ref = _both(MODEL, PAPER, Z0, 1.0, None, knocks=[Knock(t0, duration, (0.1, 0.0))])
    assert fast.status == "completed"
    np.testing.assert_array_equal(fast.t, ref.t)
    assert np.abs(fast.z[:, S.POS] - ref.z[:, S.POS]).max() < 1e-9


def test_a_fall_is_located_within_1e_6_s_of_the_reference():
    z0 = S.PAPER_EQUILIBRIUM.copy()
    z0[S.THETA] = math.radians(3)
    fast, ref = _both(MODEL, NO_GAIN, z0, 5.0, None)
    assert fast.status == ref.status == "fell"
    assert abs(fast.t_event - ref.t_event) < 1e-6
    assert fast.t[-1] == fast.t_event and fast.tilt[-1] >= math.radians(30.0) - 1e-12
    assert fast.message == ref.message  # "... at t = 0.xxxx s"
    assert np.all(np.diff(fast.t) > 0) and len(fast.t) == len(ref.t)


def test_a_singular_stop_is_located_as_the_reference():
    z0 = S.PAPER_EQUILIBRIUM.copy()
    z0[S.DQ1] = 1.0
    fast, ref = _both(MODEL, NO_GAIN, z0, 2.0, None, singularity_limit=0.99)
    assert fast.status == ref.status == "singular"
    assert "parallel singularity" in fast.message
    assert abs(fast.t_event - ref.t_event) < 1e-6
    np.testing.assert_allclose(fast.z[-1], ref.z[-1], atol=1e-6)


@pytest.mark.parametrize("scale", [1e6, 1e9, 1e12])
def test_absurd_gains_end_in_a_status_without_nan_or_warnings(scale):
    """RuntimeWarnings are errors in this suite; the evaluation budget stops a stiff loop."""
    run = simulate(MODEL, LQRController(scale * sipfbm.PAPER_K), Z0, 1.0, None)
    assert run.meta["method"] == "dopri5"
    assert run.status in {"unreachable", "singular", "non-finite", "stiff", "fell"}
    assert run.message and len(run.t) >= 1 and run.t_event == run.t[-1]
    assert np.all(np.isfinite(run.z)) and np.all(np.isfinite(run.tau))


def test_saturated_torques_follow_the_reference():
    ctrl = LQRController(sipfbm.PAPER_K, tau_limit=0.05)
    fast, ref = _both(MODEL, ctrl, Z0, 2.0, None)
    assert fast.status == ref.status
    assert np.abs(fast.tau).max() == pytest.approx(0.05)
    assert np.abs(fast.z[:, S.POS] - ref.z[:, S.POS]).max() < 1e-8


def test_other_controllers_and_the_option_keep_solve_ivp():
    class Tweaked(LQRController):
        def __call__(self, t, y):
            return super().__call__(t, y) * 1.0

    assert simulate(MODEL, Tweaked(sipfbm.PAPER_K), Z0, 0.05, None).meta["method"] == "solve_ivp"
    assert simulate(MODEL, PAPER, Z0, 0.05, None, method="reference").meta["method"] == "solve_ivp"
    assert simulate(MODEL, PAPER, Z0, 0.05, None).meta["method"] == "dopri5"
    assert simulate(MODEL, PAPER, Z0, 0.05, 1e-3, method="solve_ivp").meta["method"] == "reference"


def test_a_run_shorter_than_the_output_step_has_its_end_point():
    run = simulate(MODEL, PAPER, Z0, 1e-9, None)
    assert run.status == "completed" and run.t.tolist() == [0.0, 1e-9] and run.z.shape == (2, 8)
