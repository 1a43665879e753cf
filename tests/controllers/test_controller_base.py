"""One controller base: every controller of the package checks the measurement once, with one message."""

import math

import numpy as np
import pytest

import sipfbm
from sipfbm import Parameters
from sipfbm.core import state as S
from sipfbm.engine.simloop import lqr_torque
from sipfbm.scenario import controllers as registry
from sipfbm.control.controllers import BaseController, LQRController, check_measurement
from sipfbm.core.errors import StateError

BUILT_IN = ["paper", "lqr", "dlqr", "zero", "ppo"]


def _controllers():
    out = [registry.build(name, Parameters(), 0.01) for name in BUILT_IN]
    try:
        out.append(registry.build("nmpc", Parameters(), 0.01))
    except sipfbm.SipfbmError:  # without CasADi the NMPC is refused; the others still share the base
        pass
    return out


@pytest.mark.parametrize("bad", [np.full(8, np.nan), np.zeros(7), "eight", [1.0] * 7 + [math.inf]])
def test_every_built_in_controller_refuses_a_bad_measurement_with_one_message(bad):
    messages = set()
    for controller in _controllers():
        assert isinstance(controller, BaseController), controller
        with pytest.raises(StateError) as info:
            controller(0.0, bad)
        messages.add(str(info.value))
    assert len(messages) == 1, messages
    assert messages.pop().startswith("the measured state y must be 8 finite numbers")


def test_the_compiled_lqr_law_equals_lqr_controller(rng):
    K = sipfbm.PAPER_K
    limit = np.array([0.3, 0.5])
    controller = LQRController(K, tau_limit=limit)
    u = np.empty(2)
    for _ in range(200):
        y = S.PAPER_EQUILIBRIUM + rng.normal(0, 0.2, 8)
        lqr_torque(y, np.asarray(K, float), S.PAPER_EQUILIBRIUM, limit, u)
        np.testing.assert_array_equal(controller(0.0, y), u)


def test_a_subclass_with_its_own_law_is_not_taken_for_the_compiled_lqr():
    class Biased(LQRController):
        def law(self, t, y):
            return super().law(t, y) + 0.01

    biased = Biased(sipfbm.PAPER_K)
    assert registry.is_linear(LQRController(sipfbm.PAPER_K)) and not registry.is_linear(biased)
    z0 = S.PAPER_EQUILIBRIUM.copy()
    z0[S.PHI] = 0.02
    plain = sipfbm.simulate(sipfbm.SIPFBM(), LQRController(sipfbm.PAPER_K), z0, 0.5, dt=0.01)
    other = sipfbm.simulate(sipfbm.SIPFBM(), biased, z0, 0.5, dt=0.01)
    np.testing.assert_allclose(other.tau[0], plain.tau[0] + 0.01, rtol=0, atol=1e-12)  # the same first measurement
    assert np.abs(other.tau - plain.tau).max() > 1e-3  # the bias was applied, not the compiled law


def test_check_measurement_returns_floats():
    y = check_measurement([0, 0, 0, 1, 0, 0, 0, 0])
    assert y.dtype == float and y.shape == (8,)
