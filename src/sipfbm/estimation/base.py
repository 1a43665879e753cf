"""What every estimator shares: the protocol, the input checks and the noise model of the encoders.

What a controller receives (:func:`sipfbm.engine.sensing.measure`, the same rule in the simulator and the
real-time loop): ``y[:4]`` the encoder angles ``q1, phi, theta, q2`` (noise added, then rounded to the
nearest count), and ``y[4:]`` either the true rates (``Sensors(velocity="true")``, only possible in
simulation) or their first-order filtered backward difference (``velocity="filtered"``, what a rig
gives). The estimators of :mod:`sipfbm.estimation` read the measured **angles** ``y[:4]`` only and
estimate all eight states afresh; ``y[4:]`` is ignored.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.checks import setting
from sipfbm.core.errors import SettingsError, StateError
from sipfbm.core.params import Parameters
from sipfbm.scenario.sensors import Sensors

#: Floor of the variance of an angle measurement, rad^2: exact angles (no quantization, no noise) are
#: taken as a 2**24-count encoder's (std 1.1e-7 rad), so that the filters' Riccati equations stay
#: well posed (R > 0).
VARIANCE_FLOOR = (2.0 * math.pi / 2**24) ** 2 / 12.0
#: Longest gap between two updates that an estimator bridges by prediction, samples; after a longer one
#: (a stalled loop) it starts afresh from the measurement, as at its first update.
MAX_GAP_SAMPLES = 100


@runtime_checkable
class Estimator(Protocol):
    """What :class:`~sipfbm.estimation.Estimated` calls once per sample."""

    def reset(self) -> None:
        """Forget the estimate; the next :meth:`update` starts afresh from its measurement."""

    def update(self, t: float, y_measured: np.ndarray, tau_applied: np.ndarray) -> np.ndarray:
        """The state estimate at time ``t`` from the measurement and the torque applied since the previous sample.

        Parameters
        ----------
        t : float
            Time, s.
        y_measured : numpy.ndarray, shape (8,)
            What the sensors give (:mod:`sipfbm.estimation.base`); the estimators here read ``y[:4]``, rad.
        tau_applied : numpy.ndarray, shape (2,)
            The torque that acted over the last sample, N m (zero at the first update).

        Returns
        -------
        numpy.ndarray, shape (8,)
            ``z_hat``, rad and rad/s; finite.
        """


def measurement_variance(sensors: Sensors | None) -> np.ndarray:
    """Variance of each measured angle under ``sensors``, rad^2, shape (4,).

    A uniform rounding to a step ``q`` has variance ``q^2 / 12``; the Gaussian noise added before it has
    ``noise_std^2``; the two are independent. Never below :data:`VARIANCE_FLOOR`.

    Parameters
    ----------
    sensors : Sensors or None
        The sensor model (None: exact angles).

    Returns
    -------
    numpy.ndarray, shape (4,)
        ``steps^2 / 12 + noise_std^2`` on ``q1, phi, theta, q2``, rad^2.

    Raises
    ------
    SettingsError
        ``sensors`` is not a :class:`~sipfbm.scenario.sensors.Sensors` or None.
    """
    sensors = check_sensors(sensors)
    var = sensors.steps ** 2 / 12.0 + np.asarray(sensors.noise_std) ** 2
    return np.maximum(var, VARIANCE_FLOOR)


def check_sensors(sensors) -> Sensors:
    """``sensors`` as a :class:`~sipfbm.scenario.sensors.Sensors` (None: exact), else a SettingsError.

    Parameters
    ----------
    sensors : Sensors or None

    Returns
    -------
    Sensors
    """
    if sensors is None:
        return Sensors()
    if not isinstance(sensors, Sensors):
        raise SettingsError(f"sensors must be a sipfbm.Sensors or None, got {type(sensors).__name__}", ("sensors",))
    return sensors


def check_params(params) -> Parameters:
    """``params`` as a :class:`~sipfbm.core.params.Parameters` (None: Table 1), else a SettingsError.

    Parameters
    ----------
    params : Parameters or None

    Returns
    -------
    Parameters
    """
    if params is None:
        return Parameters()
    if not isinstance(params, Parameters):
        raise SettingsError(f"params must be a sipfbm.Parameters, got {type(params).__name__}", ("params",))
    return params


def check_period(dt) -> float:
    """The sampling period ``dt`` as a positive float, s, else a SettingsError naming ``dt``.

    Parameters
    ----------
    dt : float
        Sampling period, s.

    Returns
    -------
    float
    """
    return float(setting(dt, "dt", unit="s", positive=True))


def check_update(t, y_measured, tau_applied) -> tuple[float, np.ndarray, np.ndarray]:
    """The inputs of an :meth:`Estimator.update`, checked: a StateError for anything but finite numbers of the
    right shapes.

    Parameters
    ----------
    t : float
        Time, s.
    y_measured : array_like, shape (8,)
        The measurement (only ``y[:4]`` is used, but all eight must be finite).
    tau_applied : array_like, shape (2,)
        The torque applied since the previous sample, N m.

    Returns
    -------
    t : float
    angles : numpy.ndarray, shape (4,)
        A copy of ``y_measured[:4]``, rad.
    tau : numpy.ndarray, shape (2,)
        A copy of ``tau_applied``, N m.
    """
    if isinstance(t, bool) or not isinstance(t, (int, float, np.integer, np.floating)) or not math.isfinite(t):
        raise StateError(f"the time t of an estimator update must be a finite number of seconds, got {t!r}")
    from sipfbm.control.controllers import check_measurement

    if np.iscomplexobj(y_measured):
        raise StateError("the measured state y must be real, got a complex array")
    y = check_measurement(y_measured)  # the controllers' own check and message
    tau = _vector(tau_applied, "the applied torque tau", S.N_INPUT)
    return float(t), y[S.POS].copy(), tau


def _vector(value, name: str, n: int) -> np.ndarray:
    try:
        if np.iscomplexobj(value):
            raise TypeError("complex")
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        text = repr(value)
        raise StateError(f"{name} must be a real array of shape ({n},), got "
                         f"{text if len(text) <= 80 else text[:77] + '...'}") from None
    if arr.shape != (n,):
        raise StateError(f"{name} must have shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise StateError(f"{name} has non-finite entries: {arr.tolist()}")
    return arr


def samples_since(t: float, t_prev: float | None, dt: float, who: object) -> int:
    """The samples of ``dt`` s between two updates at ``t_prev`` and ``t`` (s): at least 1, 0 for the first.

    The real-time loop stamps each reading with its own clock: a cycle that missed its deadline is seen as a
    gap of several samples (bridged by prediction, the held torque acting over all of them), a repeated
    reading as one sample.

    Parameters
    ----------
    t : float
        Time of this update, s.
    t_prev : float or None
        Time of the previous one (None: this is the first).
    dt : float
        The estimator's period, s.
    who : object
        The estimator (its repr goes into the message, made only on an error).

    Returns
    -------
    int
        ``max(1, round((t - t_prev) / dt))``; 0 when ``t_prev`` is None.

    Raises
    ------
    StateError
        ``t`` before ``t_prev``: time went backwards (as it does inside the continuous simulation's integrator,
        ``dt=None``, where no estimator can run).
    """
    if t_prev is None:
        return 0
    if t < t_prev:
        raise StateError(f"{who!r}: an update at t = {t:g} s after one at t = {t_prev:g} s; an estimator runs "
                         "forward in time, once per sample (sampled control: give simulate a dt)")
    return max(1, int(round((t - t_prev) / dt)))


def check_estimate(z_hat: np.ndarray, who: object) -> np.ndarray:
    """``z_hat`` itself if finite, else a StateError naming the estimator ``who`` (an estimate is never NaN).

    Parameters
    ----------
    z_hat : numpy.ndarray, shape (8,)
        An estimate.
    who : object
        The estimator (its repr goes into the message, made only on an error).

    Returns
    -------
    numpy.ndarray, shape (8,)
    """
    if not np.all(np.isfinite(z_hat)):
        raise StateError(f"{who!r}: the state estimate is not finite ({z_hat.tolist()}); the filter diverged")
    return z_hat
