"""A Python controller with its own ``summary()``, importable as ``tests.benchmark.plan_helpers:summarised``."""

import numpy as np

import sipfbm


class Summarised:
    """The paper's gains from Python, with a summary: whether it ran since its reset, and its label."""

    def __init__(self):
        self.K, self.z_eq = sipfbm.PAPER_K, sipfbm.core.state.PAPER_EQUILIBRIUM
        self.reset()

    def reset(self):
        self.ran = 0

    def __call__(self, t, y):
        self.ran = 1
        return np.clip(-self.K @ (np.asarray(y, float) - self.z_eq), -1.0, 1.0)

    def summary(self):
        return {"ran": self.ran, "label": "paper gains", "rate_hz": 1000.0}


def summarised(params, dt):
    return Summarised()
