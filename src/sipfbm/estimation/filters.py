"""The linear estimators: today's filtered difference (:class:`VelocityFilter`) and the steady-state Kalman
filter on the model linearized upright (:class:`SteadyStateKalman`)."""

from __future__ import annotations

import warnings

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.checks import setting
from sipfbm.core.errors import SettingsError, StateError
from sipfbm.scenario.sensors import filter_gain
from sipfbm.estimation.base import (
    MAX_GAP_SAMPLES,
    check_estimate,
    check_params,
    check_period,
    check_sensors,
    check_update,
    measurement_variance,
    samples_since,
)

#: Default standard deviation of the torque noise the Kalman filters assume on each input channel, N m
#: (white, held over each sample): their main tuning knob. Smaller trusts the model more (smoother rates
#: while the model holds), larger follows the encoders more closely (noisier rates, quicker to follow what
#: the model lacks). Measured on Table 1's rig at 1 kHz with 1024-count encoders (docs/estimation.md): from
#: 0.001 to 0.02 N m the rates' RMS error grows about 3x (0.01 to 0.035 rad/s on dq1), still 15x or more
#: below the filtered difference's.
DEFAULT_TORQUE_STD = 0.005
#: Default white angular acceleration of the pendulum in the process noise, rad/s^2: what lets the
#: filters follow a knock (a force the torque noise cannot explain). With 0 the Kalman filter and the
#: EKF let the paper's experiment fall at its knocks; with 10 both hold it (peak tilt 4.5 and 4.4 deg).
DEFAULT_ACCEL_STD = 10.0
#: The measurement matrix of the encoders: the four angles of the state, shape (4, 8).
C_ANGLES = np.hstack([np.eye(S.N_Q), np.zeros((S.N_Q, S.N_Q))])
C_ANGLES.setflags(write=False)


class VelocityFilter:
    """Today's rates: the first-order filtered backward difference of the measured angles (the baseline).

    The very rule of the sensor model (:func:`sipfbm.engine.sensing.measure`, compiled, with the gain
    :func:`sipfbm.scenario.sensors.filter_gain`): ``v_k = v_{k-1} + alpha ((y_k - y_{k-1}) / dt - v_{k-1})``, ``v = 0`` at
    the first sample. Fed the angles of a ``Sensors(velocity="filtered")`` run at the same ``dt`` and
    cutoff, it returns the measurement itself, bit for bit. The torque is not used.

    Parameters
    ----------
    dt : float
        Sampling period, s: the time between two calls of :meth:`update`.
    sensors : Sensors, optional
        Gives the default cutoff (``sensors.cutoff_hz``); default ``Sensors()`` (50 Hz).
    cutoff_hz : float, optional
        Corner frequency of the filter, Hz, instead of the sensors'.

    Attributes
    ----------
    alpha : float
        The filter's gain at ``dt``, in (0, 1).
    """

    def __init__(self, dt: float = 1e-3, sensors=None, *, cutoff_hz: float | None = None) -> None:
        self.dt = check_period(dt)
        sensors = check_sensors(sensors)
        fc = sensors.cutoff_hz if cutoff_hz is None else setting(cutoff_hz, "cutoff_hz", unit="Hz", positive=True)
        self.cutoff_hz = float(fc)
        self.alpha = filter_gain(self.cutoff_hz, self.dt)
        self._zeros = np.zeros(S.N_Q)
        self._z_in, self._y_prev, self._v = np.zeros(S.N_STATE), np.zeros(S.N_Q), np.zeros(S.N_Q)
        self.reset()

    def reset(self) -> None:
        """Forget the previous angle and the rates: the next update's rates are zero."""
        self._first = True
        self._t_prev: float | None = None
        self._y_prev[:] = 0.0
        self._v[:] = 0.0

    def update(self, t: float, y_measured, tau_applied) -> np.ndarray:
        """The measured angles and their filtered difference.

        Parameters
        ----------
        t : float
            Time, s: a gap of ``k`` samples since the last update is a difference over ``k dt``.
        y_measured : array_like, shape (8,)
            The measurement; its angles ``y[:4]`` are read, rad.
        tau_applied : array_like, shape (2,)
            Torque applied since the previous sample, N m (checked, not used).

        Returns
        -------
        numpy.ndarray, shape (8,)
            ``[y[:4], v]``: rad and rad/s.
        """
        from sipfbm.engine.sensing import measure

        t, angles, _ = check_update(t, y_measured, tau_applied)
        k = samples_since(t, self._t_prev, self.dt, self)
        if k > MAX_GAP_SAMPLES:
            self.reset()
        h = self.dt * max(k, 1)
        alpha = self.alpha if k <= 1 else filter_gain(self.cutoff_hz, h)
        self._z_in[S.POS] = angles
        out = np.empty(S.N_STATE)
        measure(self._z_in, self._zeros, self._zeros, True, alpha, h, self._first, self._y_prev, self._v, out)
        self._first, self._t_prev = False, t
        return check_estimate(out, self)

    def __repr__(self) -> str:
        return f"VelocityFilter(dt={self.dt:g}, cutoff_hz={self.cutoff_hz:g})"


def noise_covariances(Bd: np.ndarray, sensors, torque_std, accel_std: float = 0.0,
                      dt: float = 1e-3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Process and measurement noise of the Kalman filters.

    Parameters
    ----------
    Bd : numpy.ndarray, shape (8, 2)
        How a torque held over one sample moves the state (ZOH input matrix, or the Jacobian of the step
        in the torque).
    sensors : Sensors or None
        The encoders (:func:`~sipfbm.estimation.base.measurement_variance`).
    torque_std : float or array_like of 2 floats
        Standard deviation of the white torque noise on each channel, held over each sample, N m, >= 0.
    accel_std : float
        Standard deviation of a white angular acceleration of phi and theta, held over each sample, rad/s^2,
        >= 0: what a force on the pendulum (a knock) does, which no torque noise can explain.
    dt : float
        Sampling period, s (for ``accel_std``).

    Returns
    -------
    Qd : numpy.ndarray, shape (8, 8)
        ``Bd diag(torque_std^2) Bd^T + Ga diag(0, a^2, a^2, 0) Ga^T``, ``Ga = [dt^2/2 I; dt I]``: the state
        noise of one sample.
    R : numpy.ndarray, shape (4, 4)
        ``diag(q^2 / 12 + noise_std^2)``, rad^2.
    W : numpy.ndarray, shape (2, 2)
        ``diag(torque_std^2)``, (N m)^2.
    """
    W = np.diag(check_torque_std(torque_std) ** 2)
    a = float(setting(accel_std, "accel_std", unit="rad/s^2", minimum=0.0))
    Ga = np.vstack([0.5 * dt ** 2 * np.eye(S.N_Q), dt * np.eye(S.N_Q)])
    pendulum = Ga @ np.diag([0.0, a * a, a * a, 0.0]) @ Ga.T
    return Bd @ W @ Bd.T + pendulum, np.diag(measurement_variance(sensors)), W


def check_torque_std(torque_std) -> np.ndarray:
    """``torque_std`` as two non-negative finite floats, N m, else a SettingsError naming it.

    Parameters
    ----------
    torque_std : float or array_like of 2 floats
        N m.

    Returns
    -------
    numpy.ndarray, shape (2,)
    """
    try:
        arr = np.broadcast_to(np.asarray(torque_std, dtype=float), (S.N_INPUT,)).copy()
    except (TypeError, ValueError):
        arr = None
    if arr is None or np.iscomplexobj(torque_std) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise SettingsError(f"torque_std must be one or two non-negative numbers (N m), got {torque_std!r}",
                            ("torque_std",))
    return arr


def kalman_gain(Ad: np.ndarray, Qd: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The steady-state gain of the angle measurements, from SciPy's DARE on the dual problem.

    Parameters
    ----------
    Ad : numpy.ndarray, shape (8, 8)
        Discrete state matrix.
    Qd : numpy.ndarray, shape (8, 8)
        Process noise of one sample.
    R : numpy.ndarray, shape (4, 4)
        Measurement noise, rad^2.

    Returns
    -------
    L : numpy.ndarray, shape (8, 4)
        ``P C^T (C P C^T + R)^-1``.
    P : numpy.ndarray, shape (8, 8)
        The prior (predicted) error covariance, solution of
        ``P = Ad P Ad^T - Ad P C^T (C P C^T + R)^-1 C P Ad^T + Qd``.

    Raises
    ------
    SettingsError
        No stabilizing solution (e.g. a torque noise of zero).
    """
    import scipy.linalg

    C = C_ANGLES
    try:
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            P = scipy.linalg.solve_discrete_are(Ad.T, C.T, Qd, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise SettingsError(f"the Kalman filter's Riccati equation has no stabilizing solution ({exc}); "
                            "is torque_std positive?", ("torque_std",)) from None
    if not np.all(np.isfinite(P)):
        raise SettingsError("the Kalman filter's Riccati solution is not finite; is torque_std positive?",
                            ("torque_std",))
    P = 0.5 * (P + P.T)
    L = np.linalg.solve(C @ P @ C.T + R, C @ P).T
    return L, P


def _equilibrium(z_eq) -> np.ndarray:
    """``z_eq`` as 8 finite floats, else a SettingsError naming it (whether it is upright, linearize says)."""
    try:
        if np.iscomplexobj(z_eq):
            raise TypeError("complex")
        arr = np.array(z_eq, dtype=float)
    except (TypeError, ValueError, OverflowError):
        arr = None
    if arr is None or arr.shape != (S.N_STATE,) or not np.all(np.isfinite(arr)):
        raise SettingsError(f"z_eq must be 8 finite numbers (an upright equilibrium), got {z_eq!r}", ("z_eq",))
    return arr


class SteadyStateKalman:
    """Discrete steady-state Kalman filter on the model linearized at an upright equilibrium.

    Model, in the deviation ``x = z - z_eq``: ``x_k = Ad x_{k-1} + Bd (tau_{k-1} + w_{k-1})``, ``y_k = C x_k +
    v_k``, with ``Ad, Bd`` the ZOH discretization (:func:`sipfbm.control.lqr.zoh`) of
    ``SIPFBM(params).linearize(z_eq)``, ``C`` the four angles, ``w`` white torque noise of ``torque_std`` held
    over each sample (``Qd = Bd W Bd^T``), ``v`` the encoders' rounding and noise (``R = diag(q^2/12 +
    noise_std^2)``); optionally a white acceleration of the pendulum (``accel_std``,
    :func:`noise_covariances`). Per sample: predict with the applied torque, correct with the fixed gain
    ``L``::

        x- = Ad x + Bd tau;   x = x- + L (y[:4] - z_eq[:4] - C x-)

    The first update takes the measured angles and zero rates. Of a rig's extensions the linearization
    holds the rotor inertias and the viscous friction; Coulomb friction and an actuator lag are not modelled
    (:func:`sipfbm.model.linearization.design_notes`).

    Parameters
    ----------
    params : Parameters, optional
        The rig (default Table 1).
    dt : float
        Sampling period, s.
    sensors : Sensors, optional
        The encoders (their steps and noise give ``R``); default exact angles (``R`` at its floor).
    z_eq : array_like, shape (8,), optional
        The upright equilibrium linearized at; default the paper's.
    torque_std : float or array_like of 2 floats
        Process noise, N m (:data:`DEFAULT_TORQUE_STD`).
    accel_std : float
        Extra process noise on the pendulum's angular accelerations, rad/s^2 (:data:`DEFAULT_ACCEL_STD`:
        what lets the filter follow a knock; 0 trusts the model's torque alone, :func:`noise_covariances`).
    branch : {1, -1}
        Assembly branch of the model.

    Attributes
    ----------
    Ad, Bd, Qd, R, L, P_prior, P : numpy.ndarray
        The model, the noises, the gain (8, 4), and the prior and posterior error covariances (8, 8).
    """

    def __init__(self, params=None, dt: float = 1e-3, sensors=None, *, z_eq=None,
                 torque_std=DEFAULT_TORQUE_STD, accel_std: float = DEFAULT_ACCEL_STD, branch: int = 1) -> None:
        from sipfbm.control.lqr import zoh
        from sipfbm.model.dynamics import SIPFBM

        self.params, self.dt = check_params(params), check_period(dt)
        self.z_eq = S.PAPER_EQUILIBRIUM.copy() if z_eq is None else _equilibrium(z_eq)
        try:
            A, B = SIPFBM(self.params, branch=branch).linearize(self.z_eq)
        except StateError as exc:
            raise SettingsError(f"z_eq: {exc}", ("z_eq",)) from None
        self.Ad, self.Bd = zoh(A, B, self.dt)
        self.torque_std = check_torque_std(torque_std)
        self.accel_std = float(setting(accel_std, "accel_std", unit="rad/s^2", minimum=0.0))
        self.Qd, self.R, _ = noise_covariances(self.Bd, sensors, self.torque_std, self.accel_std, self.dt)
        self.L, self.P_prior = kalman_gain(self.Ad, self.Qd, self.R)
        self.P = (np.eye(S.N_STATE) - self.L @ C_ANGLES) @ self.P_prior
        for a in (self.z_eq, self.Ad, self.Bd, self.Qd, self.R, self.L, self.P_prior, self.P):
            a.setflags(write=False)
        self._x = np.zeros(S.N_STATE)
        self.reset()

    def reset(self) -> None:
        """Forget the estimate: the next update takes its measured angles and zero rates."""
        self._first = True
        self._t_prev: float | None = None
        self._x[:] = 0.0

    def update(self, t: float, y_measured, tau_applied) -> np.ndarray:
        """Predict with ``tau_applied``, correct with the measured angles.

        Parameters
        ----------
        t : float
            Time, s: a gap of ``k`` samples since the last update is ``k`` predictions (the torque held), then
            one correction; after more than :data:`~sipfbm.estimation.base.MAX_GAP_SAMPLES`, a fresh start.
        y_measured : array_like, shape (8,)
            The measurement; its angles ``y[:4]`` are read, rad.
        tau_applied : array_like, shape (2,)
            Torque applied over the last sample, N m.

        Returns
        -------
        numpy.ndarray, shape (8,)
            ``z_hat = z_eq + x``, rad and rad/s.
        """
        t, angles, tau = check_update(t, y_measured, tau_applied)
        k = samples_since(t, self._t_prev, self.dt, self)
        e = angles - self.z_eq[S.POS]
        if self._first or k > MAX_GAP_SAMPLES:
            self._x[:] = 0.0
            self._x[S.POS] = e
            self._first = False
        else:
            prior = self._x
            for _ in range(k):
                prior = self.Ad @ prior + self.Bd @ tau
            self._x = prior + self.L @ (e - prior[S.POS])
        self._t_prev = t
        return check_estimate(self.z_eq + self._x, self)

    def __repr__(self) -> str:
        return (f"SteadyStateKalman(dt={self.dt:g}, torque_std={self.torque_std.tolist()}, "
                f"accel_std={self.accel_std:g})")
