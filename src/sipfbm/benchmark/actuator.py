"""What lies between a controller and the plant in the benchmark: an actuation delay and torque noise.

Sampled at the controller's period ``dt``: at sample ``k`` the controller commands ``u_k``; the
plant is commanded, held over the sample,

.. math::

    \\tau_k = u_{k - n_d} \\;(0 \\text{ for } k < n_d) + w_k,

with ``n_d`` the delay in samples and ``w_k`` white torque noise. What the drives then apply is
the plant's business: an actuator lag is the plant's own ``T_act`` (the ``lag`` criterion runs a
plant with it, :class:`sipfbm.Parameters`), which the simulator integrates exactly over each held
sample (:func:`sipfbm.engine.simloop.advance_ext`). The compiled loop of the LQR family
(:mod:`sipfbm.benchmark._lanes`) applies the same rule; ``tests/benchmark`` pins the two together.
"""

from __future__ import annotations

import numpy as np

from sipfbm.control.controllers import check_torque
from sipfbm.core.errors import SettingsError


#: Longest actuation delay, samples.
MAX_DELAY = 1000


class Actuator:
    """A controller seen through a delay and torque noise (module docstring).

    Parameters
    ----------
    controller : callable ``controller(t, y) -> tau``
        The controller (any object of :class:`sipfbm.control.Controller`'s protocol).
    dt : float
        Sample period, s (the rate at which the simulator calls this).
    delay : int
        Samples between a command and its first effect, in ``[0, MAX_DELAY]``.
    torque_noise : numpy.ndarray, shape (n, 2), optional
        Added to the torque of sample ``k``, N m (no noise past its end).

    Attributes
    ----------
    peak_command : float
        Largest ``|u_i|`` the controller commanded since the last :meth:`reset`, N m.
    peak_before_last : float
        The same without the last command (a run whose last step failed does not count it).
    """

    def __init__(self, controller, dt: float, *, delay: int = 0, torque_noise=None) -> None:
        if not (isinstance(delay, (int, np.integer)) and 0 <= delay <= MAX_DELAY):
            raise SettingsError(f"delay must be an integer in [0, {MAX_DELAY}] samples, got {delay!r}", ("delay",))
        self.controller = controller
        self.dt = float(dt)
        self.delay = int(delay)
        self.torque_noise = np.zeros((0, 2)) if torque_noise is None else np.asarray(torque_noise, float)
        self.reset()

    def reset(self) -> None:
        """Empty the delay line, reset the wrapped controller."""
        self._queue = np.zeros((self.delay + 1, 2))
        self._k = 0
        self.peak_command = self.peak_before_last = 0.0
        if hasattr(self.controller, "reset"):
            self.controller.reset()

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        """The torque commanded to the plant over the sample starting at ``t`` s, N m, shape (2,)."""
        u = check_torque(self.controller(t, y), t, self.controller)
        k, m = self._k, self.delay + 1
        self.peak_before_last = self.peak_command
        self.peak_command = max(self.peak_command, float(np.max(np.abs(u))))
        self._queue[k % m] = u
        d = self._queue[(k - self.delay) % m] if k >= self.delay else np.zeros(2)
        w = self.torque_noise[k] if k < len(self.torque_noise) else np.zeros(2)
        self._k += 1
        return d + w

    def __repr__(self) -> str:
        return f"Actuator({self.controller!r}, delay={self.delay})"
