"""The compiled (numba) sensor sample, shared by the simulator and the real-time loop.

The sensor model's settings are :class:`sipfbm.scenario.sensors.Sensors`; the filter
gain ``alpha`` is :func:`sipfbm.scenario.sensors.filter_gain`.
"""

from __future__ import annotations

import numpy as np

from sipfbm.engine import jitcache as _jitcache

_jit = _jitcache.njit(nogil=True)


@_jit
def measure(z, steps, noise, filtered, alpha, dt, first, y_prev, v, y):
    """One sample of the sensor model: the measurement ``y`` (8,) of the state ``z`` (8,).

    Parameters
    ----------
    z : numpy.ndarray, shape (8,)
        State; only its angles are read when ``filtered``.
    steps : numpy.ndarray, shape (4,)
        Quantization step of each angle, rad (0: exact).
    noise : numpy.ndarray, shape (4,)
        Noise added to each angle before quantization, rad.
    filtered : bool
        Estimate the rates by a filtered difference (else copy the true rates).
    alpha : float
        Gain of the first-order filter on the difference.
    dt : float
        Time since the previous sample, s.
    first : bool
        First sample: the rate estimates start at zero.
    y_prev, v : numpy.ndarray, shape (4,)
        The previous measured angles and the rate estimate, carried between
        calls (updated in place).
    y : numpy.ndarray, shape (8,)
        Output.
    """
    for i in range(4):
        ang = z[i] + noise[i]
        if steps[i] > 0.0:
            ang = steps[i] * np.round(ang / steps[i])
        y[i] = ang
        if filtered:
            if first:
                v[i] = 0.0
            else:
                v[i] += alpha * ((ang - y_prev[i]) / dt - v[i])
            y[4 + i] = v[i]
        else:
            y[4 + i] = z[4 + i]
        y_prev[i] = ang
