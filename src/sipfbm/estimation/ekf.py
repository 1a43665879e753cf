"""The extended Kalman filter on the nonlinear model (:class:`ExtendedKalman`).

The prediction is the simulator's own compiled step: ``nsub`` classic RK4 steps of the reduced
model's forward dynamics (the function :meth:`sipfbm.SIPFBM.forward_dynamics` evaluates) with the
torque held over the sample -- :func:`sipfbm.engine.kernels.dynamics_rows` for Table 1's rig and
:func:`sipfbm.engine.simloop.advance_ext` for a rig with friction, rotor inertia or an actuator lag (the
lag integrated exactly over the sample, as the simulator does). No second integrator is written
here. The Jacobians are central finite differences of that step, all rows in one batch.
"""

from __future__ import annotations

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.checks import setting
from sipfbm.model.dynamics import SIPFBM
from sipfbm.estimation.base import (
    MAX_GAP_SAMPLES,
    check_estimate,
    check_params,
    check_period,
    check_sensors,
    check_update,
    samples_since,
)
from sipfbm.estimation.filters import (
    C_ANGLES,
    DEFAULT_ACCEL_STD,
    DEFAULT_TORQUE_STD,
    check_torque_std,
    noise_covariances,
)

#: Default standard deviation of the initial rate estimate (zero), rad/s.
DEFAULT_RATE_STD0 = 1.0
#: Central-difference perturbation of the state (rad, rad/s) and of the torque (N m).
EPS_STATE = 1e-6
EPS_TORQUE = 1e-4


class SampleStep:
    """The state one sample later under a held torque, for many rows at once (the simulator's RK4).

    Parameters
    ----------
    model : SIPFBM
        The plant model (any :class:`~sipfbm.Parameters` rig).
    dt : float
        The sample, s.
    substeps : int
        RK4 steps per sample, >= 1.
    """

    def __init__(self, model: SIPFBM, dt: float, substeps: int = 1) -> None:
        self.model, self.dt = model, float(dt)
        self.substeps = int(setting(substeps, "substeps", integer=True, minimum=1, maximum=1000))
        self._x = np.array(model.params.extensions()) if model.params.extended else None

    def __call__(self, Z: np.ndarray, TAU: np.ndarray, a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Advance each row of ``Z`` by one sample under its torque.

        Parameters
        ----------
        Z : numpy.ndarray, shape (N, 8)
            States at the sample's start.
        TAU : numpy.ndarray, shape (N, 2)
            Commanded torques, held, N m.
        a : numpy.ndarray, shape (2,)
            Applied torque at the sample's start (the actuator lag's state; unused without a lag), N m.

        Returns
        -------
        out : numpy.ndarray, shape (N, 8)
            States at the sample's end (rows whose status is not 0 are undefined).
        status : numpy.ndarray of int64, shape (N,)
            0 or a :class:`~sipfbm.core.stops.StopCode` value per row.
        a_end : numpy.ndarray, shape (2,)
            The applied torque at the end of row 0's sample, N m.
        """
        n, h = Z.shape[0], self.dt / self.substeps
        Z, TAU = np.ascontiguousarray(Z, dtype=float), np.ascontiguousarray(TAU, dtype=float)
        out, status = np.zeros((n, S.N_STATE)), np.zeros(n, dtype=np.int64)
        m = self.model
        if self._x is None:
            from sipfbm.engine import kernels as k

            k.dynamics_rows(Z, TAU, np.zeros((n, 3)), 0.0, m.parameter_array, m.branch, h, self.substeps, out, status,
                            k.new_work())
            return out, status, TAU[0].copy()
        from sipfbm.engine import simloop as _simloop

        force, a_end = np.zeros(3), a.copy()
        for row in range(n):
            a_row = a.copy()
            status[row] = _simloop.advance_ext(Z[row], TAU[row], a_row, force, 0.0, m.parameter_array, self._x, m.branch,
                                               self.dt, self.substeps, out[row])
            if row == 0:
                a_end = a_row
        return out, status, a_end


class ExtendedKalman:
    """Extended Kalman filter on the nonlinear reduced model, sampled at ``dt``.

    Per sample: predict with the held applied torque through :class:`SampleStep` (RK4 of the forward
    dynamics), propagate the covariance with its central-difference Jacobians ``F = d step / d z`` and ``G =
    d step / d tau``: ``P- = F P F^T + G W G^T (+ the pendulum's acceleration noise)``, the same noise as
    :class:`SteadyStateKalman`'s,
    then correct with the measured angles (``R`` from the encoders; the Joseph form keeps ``P`` symmetric).
    The first update takes the measured angles, zero rates, and ``P0 = diag(R, rate_std0^2)``.

    A prediction that fails (the estimate wandered where the five-bar cannot assemble, or is singular)
    restarts the filter from the measurement, as the first update does, and counts it in
    :attr:`restarts`; the estimate is never NaN.

    Parameters
    ----------
    params : Parameters, optional
        The rig (default Table 1); its friction, rotors and actuator lag are all in the prediction.
    dt : float
        Sampling period, s.
    sensors : Sensors, optional
        The encoders (``R``); default exact angles (``R`` at its floor).
    torque_std : float or array_like of 2 floats
        Process noise, N m (:data:`~sipfbm.estimation.filters.DEFAULT_TORQUE_STD`).
    accel_std : float
        Extra process noise on the pendulum's angular accelerations, rad/s^2
        (:data:`~sipfbm.estimation.filters.DEFAULT_ACCEL_STD`; :func:`~sipfbm.estimation.filters.noise_covariances`).
    rate_std0 : float
        Standard deviation of the initial (zero) rate estimate, rad/s.
    substeps : int
        RK4 steps per sample in the prediction.
    branch : {1, -1}
        Assembly branch of the model.

    Attributes
    ----------
    P : numpy.ndarray, shape (8, 8)
        The current (posterior) error covariance.
    restarts : int
        Predictions that failed since the last :meth:`reset`.
    """

    def __init__(self, params=None, dt: float = 1e-3, sensors=None, *, torque_std=DEFAULT_TORQUE_STD,
                 accel_std: float = DEFAULT_ACCEL_STD, rate_std0: float = DEFAULT_RATE_STD0, substeps: int = 1,
                 branch: int = 1) -> None:
        self.params, self.dt = check_params(params), check_period(dt)
        self.step = SampleStep(SIPFBM(self.params, branch=branch), self.dt, substeps)
        self.torque_std = check_torque_std(torque_std)
        self.accel_std = float(setting(accel_std, "accel_std", unit="rad/s^2", minimum=0.0))
        # the pendulum's share of the process noise (a constant matrix); the torque's is G W G^T at each sample
        self.Q_pendulum, self.R, self.W = noise_covariances(np.zeros((S.N_STATE, S.N_INPUT)), check_sensors(sensors),
                                                            self.torque_std, self.accel_std, self.dt)
        self.rate_std0 = float(setting(rate_std0, "rate_std0", unit="rad/s", positive=True))
        self.P0 = np.diag(np.r_[np.diag(self.R), np.full(S.N_Q, self.rate_std0 ** 2)])
        n = S.N_STATE
        self._dZ = np.vstack([np.zeros(n), EPS_STATE * np.eye(n), -EPS_STATE * np.eye(n), np.zeros((4, n))])
        dU = EPS_TORQUE * np.eye(S.N_INPUT)
        self._dU = np.vstack([np.zeros((1 + 2 * n, S.N_INPUT)), dU, -dU])
        self.reset()

    def reset(self) -> None:
        """Forget the estimate: the next update starts from its measurement (and ``P0``); restarts to 0."""
        self._first = True
        self._t_prev: float | None = None
        self.z = np.zeros(S.N_STATE)
        self.P = self.P0.copy()
        self._a = np.zeros(S.N_INPUT)
        self.restarts = 0

    def _start(self, angles: np.ndarray) -> None:
        self.z = np.zeros(S.N_STATE)
        self.z[S.POS] = angles
        self.P = self.P0.copy()
        self._a = np.zeros(S.N_INPUT)
        self._first = False

    def update(self, t: float, y_measured, tau_applied) -> np.ndarray:
        """Predict over the last sample with ``tau_applied``, correct with the measured angles.

        Parameters
        ----------
        t : float
            Time, s: a gap of ``k`` samples since the last update is ``k`` predictions (the torque held), then
            one correction; after more than :data:`~sipfbm.estimation.base.MAX_GAP_SAMPLES`, a fresh start.
        y_measured : array_like, shape (8,)
            The measurement; its angles ``y[:4]`` are read, rad.
        tau_applied : array_like, shape (2,)
            Torque commanded over the last sample, N m.

        Returns
        -------
        numpy.ndarray, shape (8,)
            ``z_hat``, rad and rad/s.
        """
        t, angles, tau = check_update(t, y_measured, tau_applied)
        k = samples_since(t, self._t_prev, self.dt, self)
        self._t_prev = t
        if self._first or k > MAX_GAP_SAMPLES:
            self._start(angles)
            return self.z.copy()
        for _ in range(k):
            if not self._predict(tau):
                self.restarts += 1
                self._start(angles)
                return self.z.copy()
        C = C_ANGLES
        K = np.linalg.solve(C @ self.P @ C.T + self.R, C @ self.P).T
        self.z = self.z + K @ (angles - self.z[S.POS])
        IKC = np.eye(S.N_STATE) - K @ C
        P = IKC @ self.P @ IKC.T + K @ self.R @ K.T
        self.P = 0.5 * (P + P.T)
        return check_estimate(self.z.copy(), self)

    def _predict(self, tau: np.ndarray) -> bool:
        """``z, P`` one sample on under ``tau`` (the prior); False where the step fails (nothing changed)."""
        n = S.N_STATE
        out, status, a_end = self.step(self.z + self._dZ, tau + self._dU, self._a)
        if np.any(status):
            return False
        F = (out[1:1 + n] - out[1 + n:1 + 2 * n]).T / (2.0 * EPS_STATE)
        G = (out[1 + 2 * n:3 + 2 * n] - out[3 + 2 * n:5 + 2 * n]).T / (2.0 * EPS_TORQUE)
        self.z = out[0].copy()
        self.P = F @ self.P @ F.T + G @ self.W @ G.T + self.Q_pendulum
        self._a = a_end
        return True

    def __repr__(self) -> str:
        return (f"ExtendedKalman(dt={self.dt:g}, torque_std={self.torque_std.tolist()}, "
                f"accel_std={self.accel_std:g}, substeps={self.step.substeps})")
