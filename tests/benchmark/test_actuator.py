"""The actuator between controller and plant: delay and torque noise (the lag is the plant's T_act)."""

import numpy as np
import pytest

import sipfbm
from sipfbm.benchmark.actuator import Actuator
from sipfbm.core.errors import SettingsError
from tests.benchmark.helpers import constant

DT = 1e-3


def _step(act, n):
    act.reset()
    return np.array([act(k * DT, np.zeros(8)) for k in range(n)])


def test_no_delay_passes_the_command_and_a_delay_shifts_it():
    assert np.array_equal(_step(Actuator(constant(None, DT), DT), 3), [[1.0, -0.5]] * 3)
    tau = _step(Actuator(constant(None, DT), DT, delay=4), 8)
    assert np.all(tau[:4] == 0.0) and np.all(tau[4:] == [1.0, -0.5])


def test_delay_of_a_varying_command_is_the_command_n_samples_earlier():
    class Ramp:
        def reset(self):
            pass

        def __call__(self, t, y):
            return np.array([t, -t])

    tau = _step(Actuator(Ramp(), DT, delay=3), 10)
    np.testing.assert_allclose(tau[3:, 0], np.arange(7) * DT, atol=1e-15)


def test_torque_noise_is_added_and_peak_counts_only_the_command():
    w = np.random.default_rng(1).standard_normal((5, 2))
    act = Actuator(constant(None, DT), DT, torque_noise=w)
    np.testing.assert_allclose(_step(act, 5), np.array([1.0, -0.5]) + w, rtol=1e-15)
    assert act.peak_command == 1.0


def test_bad_actuator_settings_are_refused():
    with pytest.raises(SettingsError, match="delay"):
        Actuator(sipfbm.ZeroController(), DT, delay=-1)
    with pytest.raises(TypeError, match="lag"):  # the lag is the plant's T_act, not the actuator's
        Actuator(sipfbm.ZeroController(), DT, lag=0.01)
