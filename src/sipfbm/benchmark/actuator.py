"""What lies between a controller and the plant in the benchmark: delay, a first-order lag, torque noise.

The model has no actuator dynamics (yet), so the benchmark puts them in a
wrapper around the controller, sampled at the controller's period ``dt``.
At sample ``k`` the controller commands ``u_k``; the plant receives, held over
the sample,

.. math::

    d_k = u_{k - n_d} \\;(0 \\text{ for } k < n_d), \\qquad
    \\tau_k = d_k + b\\,(x_k - d_k) + w_k, \\qquad
    x_{k+1} = a\\,x_k + (1 - a)\\,d_k,

with ``n_d`` the delay in samples, ``x`` the state of the lag ``T x' = d - x``
(``a = exp(-dt/T)``, its exact discretisation for a held ``d``),
``b = (T/dt)(1 - a)`` so that ``d + b (x_k - d)`` is the lag's mean over the
sample (the plant gets the lag's exact impulse), and ``w_k`` white torque
noise. The compiled loop of the LQR family (:mod:`sipfbm.benchmark._lanes`)
applies the same rule; ``tests/benchmark`` pins the two together.
"""

from __future__ import annotations

import math

import numpy as np

from ..control.controllers import check_torque
from ..errors import SettingsError


#: Longest actuation delay, samples.
MAX_DELAY = 1000


def lag_coefficients(lag: float, dt: float) -> tuple[float, float]:
    """``(a, b)`` of the first-order lag ``T x' = u - x`` over one sample of a held command ``u``.

    ``x_{k+1} = a x_k + (1 - a) u_k`` with ``a = exp(-dt / T)`` (exact for a held ``u``),
    and the mean of ``x`` over the sample is ``u_k + b (x_k - u_k)`` with ``b = (T / dt)(1 - a)``.

    Parameters
    ----------
    lag : float
        Time constant T, s; 0 for no lag (``a = b = 0``: the command passes unchanged).
    dt : float
        Sample period, s.

    Returns
    -------
    a, b : float
    """
    if lag <= 0.0:
        return 0.0, 0.0
    a = math.exp(-dt / lag)
    return a, (lag / dt) * (1.0 - a)


class Actuator:
    """A controller seen through a delay, a first-order lag and torque noise (module docstring).

    Parameters
    ----------
    controller : callable ``controller(t, y) -> tau``
        The controller (any object of :class:`sipfbm.control.Controller`'s protocol).
    dt : float
        Sample period, s (the rate at which the simulator calls this).
    delay : int
        Samples between a command and its first effect, in ``[0, MAX_DELAY]``.
    lag : float
        Time constant of the first-order lag, s (0: none).
    torque_noise : numpy.ndarray, shape (n, 2), optional
        Added to the torque of sample ``k``, N m (no noise past its end).

    Attributes
    ----------
    peak_command : float
        Largest ``|u_i|`` the controller commanded since the last :meth:`reset`, N m.
    peak_before_last : float
        The same without the last command (a run whose last step failed does not count it).
    """

    def __init__(self, controller, dt: float, *, delay: int = 0, lag: float = 0.0, torque_noise=None) -> None:
        if not (isinstance(delay, (int, np.integer)) and 0 <= delay <= MAX_DELAY):
            raise SettingsError(f"delay must be an integer in [0, {MAX_DELAY}] samples, got {delay!r}", ("delay",))
        if not (np.isfinite(lag) and lag >= 0):
            raise SettingsError(f"lag must be a time constant >= 0 s, got {lag!r}", ("lag",))
        self.controller = controller
        self.dt = float(dt)
        self.delay = int(delay)
        self.lag = float(lag)
        self.torque_noise = np.zeros((0, 2)) if torque_noise is None else np.asarray(torque_noise, float)
        self._a, self._b = lag_coefficients(self.lag, self.dt)
        self.reset()

    def reset(self) -> None:
        """Empty the delay line, zero the lag, reset the wrapped controller."""
        self._queue = np.zeros((self.delay + 1, 2))
        self._x = np.zeros(2)
        self._k = 0
        self.peak_command = self.peak_before_last = 0.0
        if hasattr(self.controller, "reset"):
            self.controller.reset()

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        """The torque reaching the plant over the sample starting at ``t`` s, N m, shape (2,)."""
        u = check_torque(self.controller(t, y), t, self.controller)
        k, m = self._k, self.delay + 1
        self.peak_before_last = self.peak_command
        self.peak_command = max(self.peak_command, float(np.max(np.abs(u))))
        self._queue[k % m] = u
        d = self._queue[(k - self.delay) % m] if k >= self.delay else np.zeros(2)
        w = self.torque_noise[k] if k < len(self.torque_noise) else np.zeros(2)
        tau = d + self._b * (self._x - d) + w
        self._x = self._a * self._x + (1.0 - self._a) * d
        self._k += 1
        return tau

    def __repr__(self) -> str:
        return f"Actuator({self.controller!r}, delay={self.delay}, lag={self.lag:g})"
