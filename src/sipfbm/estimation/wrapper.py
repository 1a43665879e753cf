"""A controller that sees an estimator's state (:class:`Estimated`), and the estimators by name
(:func:`estimator_for`)."""

from __future__ import annotations

import inspect

import numpy as np

from sipfbm.core import state as S
from sipfbm.control.controllers import check_torque
from sipfbm.core.errors import SettingsError
from sipfbm.estimation.base import Estimator, check_params, check_period, check_sensors
from sipfbm.estimation.ekf import ExtendedKalman
from sipfbm.estimation.filters import SteadyStateKalman, VelocityFilter

#: The estimators :func:`estimator_for` knows, by name.
ESTIMATORS = ("filter", "kalman", "ekf")


class Estimated:
    """A controller fed an estimator's state: ``tau = controller(t, estimator.update(t, y, tau_applied))``.

    Follows the controller protocol (``reset()``, ``__call__(t, y) -> tau``), so :func:`sipfbm.simulate`
    (sampled, ``dt`` given), the benchmark and the real-time loop take it unchanged, like
    :class:`sipfbm.scenario.excitation.Excited`. At each call the estimator gets the measurement ``y`` and the torque
    this wrapper returned ``1 + delay`` calls before (zero before there was one): the torque that acted over
    the last sample, the loop's own actuation delay counted. It is called once per sample, at the
    estimator's period; the estimators of this package bridge a missed deadline by prediction and refuse
    a time that goes backwards (the continuous simulation, ``dt=None``, cannot run them: a StateError).

    What this wrapper knows is its own output: a torque clipped further downstream (a real-time
    supervisor's limit) is not seen, so give the controller its own ``tau_limit`` at or below it.

    Parameters
    ----------
    controller : object
        Any controller (``reset()`` optional).
    estimator : Estimator
        An object with ``reset()`` and ``update(t, y, tau) -> z_hat`` (e.g. from :func:`estimator_for`).
    delay : int
        Samples between a returned torque and its first effect on the plant (``simulate(..., delay=)``):
        0 or more.

    Attributes
    ----------
    z_hat : numpy.ndarray, shape (8,) or None
        The last estimate (None before the first call).
    """

    def __init__(self, controller, estimator, *, delay: int = 0) -> None:
        if not callable(controller):
            raise SettingsError(f"controller must be callable as controller(t, y), got {controller!r}",
                                ("controller",))
        if not isinstance(estimator, Estimator):
            raise SettingsError(f"estimator must have reset() and update(t, y, tau), got {estimator!r}",
                                ("estimator",))
        if isinstance(delay, bool) or not isinstance(delay, (int, np.integer)) or not 0 <= delay <= 1000:
            raise SettingsError(f"delay must be an integer in [0, 1000] samples, got {delay!r}", ("delay",))
        period, dt = _declared_period(controller), getattr(estimator, "dt", None)
        if period is not None and isinstance(dt, float) and period > dt + 1e-9:
            raise SettingsError(f"controller {controller!r} updates every {period:g} s, but an estimated controller "
                                f"is called every sample of its estimator ({dt:g} s): wrap a controller that runs "
                                "every sample", ("estimator",))
        self.controller, self.estimator, self.delay = controller, estimator, int(delay)
        self.reset()

    def reset(self) -> None:
        """Reset the estimator and the wrapped controller; forget the torques returned."""
        self.estimator.reset()
        if hasattr(self.controller, "reset"):
            self.controller.reset()
        self._sent = np.zeros((self.delay + 1, S.N_INPUT))
        self._k = 0
        self.z_hat = None
        self._estimates: list[np.ndarray] = []

    def __call__(self, t: float, y) -> np.ndarray:
        """The wrapped controller's torque at the estimate of the state.

        Parameters
        ----------
        t : float
            Time, s.
        y : numpy.ndarray, shape (8,)
            Measured state (only its angles reach the estimators of :mod:`sipfbm.estimation`).

        Returns
        -------
        numpy.ndarray, shape (2,)
            The controller's torque, N m.
        """
        m = self.delay + 1
        # the output of call k - 1 - delay (index (k - m) % m == k % m) acted over the last sample
        applied = self._sent[self._k % m].copy() if self._k > self.delay else np.zeros(S.N_INPUT)
        z_hat = self.estimator.update(t, y, applied)
        tau = check_torque(self.controller(t, np.array(z_hat, dtype=float)), t, self.controller)
        self._sent[self._k % m] = tau
        self._k += 1
        self.z_hat = np.array(z_hat, dtype=float)
        self._estimates.append(self.z_hat)
        return tau

    def estimation_error(self, z) -> dict[str, float]:
        """RMS of the estimate minus the true state over the calls since :meth:`reset`, per state.

        Parameters
        ----------
        z : array_like, shape (n, 8)
            The true states at the calls' samples (a simulation's ``Trajectory.z``; extra rows ignored).

        Returns
        -------
        dict
            ``{state name: RMS}`` in the state's unit (rad, rad/s), :data:`sipfbm.core.state.STATE_NAMES`.
        """
        if not self._estimates:
            return {}
        est = np.array(self._estimates)
        true = np.asarray(z, dtype=float)[: len(est)]
        rms = np.sqrt(np.mean((est[: len(true)] - true) ** 2, axis=0))
        return {name: float(v) for name, v in zip(S.STATE_NAMES, rms)}

    @property
    def tau_limit(self):
        """The wrapped controller's ``tau_limit`` (AttributeError if it has none), N m."""
        return self.controller.tau_limit

    @property
    def z_eq(self):
        """The wrapped controller's ``z_eq`` (AttributeError if it has none)."""
        return self.controller.z_eq

    def __repr__(self) -> str:
        return f"Estimated({self.controller!r}, {self.estimator!r})"


def _declared_period(controller) -> float | None:
    """A controller's own update period, s (its ``control_period`` or ``options.period``), or None: the rule of
    :func:`sipfbm.realtime.multirate.slow_period`, which hosts such a controller beside the loop."""
    period = getattr(controller, "control_period", None)
    if period is None:
        period = getattr(getattr(controller, "options", None), "period", None)
    if isinstance(period, bool) or not isinstance(period, (int, float)) or not np.isfinite(period) or period <= 0:
        return None
    return float(period)


def with_estimator(controller, name: str | None, params=None, dt: float = 1e-3, sensors=None, *, delay: int = 0,
                   **options):
    """``controller`` fed the estimator ``name`` (:class:`Estimated`), or ``controller`` itself for None.

    The one call for a command-line option ``--estimator NAME``. The Kalman filter is linearized at the
    controller's ``z_eq`` when it has an upright one and no ``z_eq`` option is given.

    Parameters
    ----------
    controller : object
        The controller (``controller(t, y) -> tau``).
    name : {"filter", "kalman", "ekf"} or None
        The estimator (:func:`estimator_for`); None: no estimator, the controller sees the measurement.
    params : Parameters, optional
        The rig the estimator's model is for: the controller's design rig (default Table 1).
    dt : float
        Sampling period, s.
    sensors : Sensors, optional
        The run's encoders (default exact angles).
    delay : int
        The loop's actuation delay, samples.
    **options : dict
        Keyword arguments of the estimator's class.

    Returns
    -------
    object
        An :class:`Estimated`, or ``controller`` when ``name`` is None.
    """
    if name is None:
        return controller
    if name == "kalman" and "z_eq" not in options and _upright(getattr(controller, "z_eq", None)):
        options["z_eq"] = controller.z_eq  # linearized where the controller holds the pendulum
    return Estimated(controller, estimator_for(name, params, dt, sensors, **options), delay=delay)


def _upright(z_eq) -> bool:
    """Whether ``z_eq`` is an upright equilibrium (8 finite numbers, phi = theta = 0, no rates)."""
    try:
        z = np.asarray(z_eq, dtype=float)
    except (TypeError, ValueError):
        return False
    return (z.shape == (S.N_STATE,) and bool(np.all(np.isfinite(z))) and z[S.PHI] == 0.0 and z[S.THETA] == 0.0
            and not np.any(z[S.VEL]))


def estimator_for(name: str, params=None, dt: float = 1e-3, sensors=None, **options) -> Estimator:
    """The estimator called ``name`` for the rig ``params`` sampled at ``dt`` with the encoders ``sensors``.

    Parameters
    ----------
    name : {"filter", "kalman", "ekf"}
        ``filter``: :class:`~sipfbm.estimation.VelocityFilter` (today's rates); ``kalman``:
        :class:`~sipfbm.estimation.SteadyStateKalman`; ``ekf``: :class:`~sipfbm.estimation.ExtendedKalman`.
    params : Parameters, optional
        The rig (default Table 1; the filter does not use it).
    dt : float
        Sampling period, s.
    sensors : Sensors, optional
        The encoders (default exact angles).
    **options : dict
        Keyword arguments of the estimator's class (e.g. ``torque_std``, ``cutoff_hz``).

    Returns
    -------
    Estimator

    Raises
    ------
    SettingsError
        An unknown ``name`` (naming it and listing :data:`ESTIMATORS`, ``exc.settings == ("estimator",)``),
        or a bad setting.
    """
    if not (isinstance(name, str) and name in ESTIMATORS):
        raise SettingsError(f"unknown estimator {name!r}; the estimators are {', '.join(ESTIMATORS)}",
                            ("estimator",))
    params, dt, sensors = check_params(params), check_period(dt), check_sensors(sensors)
    cls = {"filter": VelocityFilter, "kalman": SteadyStateKalman, "ekf": ExtendedKalman}[name]
    known = [p.name for p in inspect.signature(cls).parameters.values() if p.kind is p.KEYWORD_ONLY]
    unknown = sorted(set(options) - set(known))
    if unknown:
        raise SettingsError(f"estimator {name!r} has no option {', '.join(unknown)}; its options are "
                            f"{', '.join(known)}", ("estimator",))
    if name == "filter":
        return VelocityFilter(dt, sensors, **options)
    return cls(params, dt, sensors, **options)
