"""Controller factories for the tests of ``--controller module:factory`` (imported by name, as a user's would be)."""

from __future__ import annotations

import numpy as np

from sipfbm.control import design_controller


class PythonDLQR:
    """The discrete LQR of ``design_controller("dlqr")`` evaluated in plain Python, counting its calls.

    Not an LQRController: the simulator and the loop must call it from Python at every sample, so a run
    with it is a different code path from ``--gains dlqr`` that should give the same trajectory.
    """

    def __init__(self, params, dt) -> None:
        lqr = design_controller("dlqr", params, dt)
        self.K, self.z_eq = np.array(lqr.K), np.array(lqr.z_eq)
        self.calls = 0

    def reset(self) -> None:
        self.calls = 0

    def __call__(self, t, y):
        self.calls += 1
        return -self.K @ (np.asarray(y, dtype=float) - self.z_eq)

    def summary(self) -> dict:
        return {"calls": self.calls}


def python_dlqr(params, dt):
    return PythonDLQR(params, dt)


def not_a_controller(params, dt):
    return 42


def failing(params, dt):
    raise RuntimeError("this factory always fails")
