"""Controllers of the benchmark tests, importable as ``tests.benchmark.helpers:<factory>`` (also by Dask workers)."""

import numpy as np

import sipfbm


class PythonLQR(sipfbm.LQRController):
    """The same feedback as LQRController, called from Python (the benchmark's Python-callback path)."""

    def __call__(self, t, y):
        return np.clip(-self.K @ (np.asarray(y, float) - self.z_eq), -self.tau_limit, self.tau_limit)


def python_paper(params, dt):
    return PythonLQR(sipfbm.PAPER_K)


def constant(params, dt):
    """A controller that always commands (1, -0.5) N m (for step responses)."""

    class Constant:
        def reset(self):
            pass

        def __call__(self, t, y):
            return np.array([1.0, -0.5])

    return Constant()


def not_a_controller(params, dt):
    return 42


def failing(params, dt):
    raise RuntimeError("no gains for this rig")
