"""Controllers: one interface for the simulator and the real-time loop.

A controller maps what the rig measures to joint torques::

    controller.reset()                 # before a run
    tau = controller(t, y)             # t in s, y (8,) measured state, tau (2,) N m

``y`` is ordered like the state (see :mod:`sipfbm.core.state`); on a rig or in a
simulation with a sensor model its angles are quantized and its rates estimated.

The package's controllers derive from :class:`BaseController`: its ``__call__`` checks the
measurement once (:func:`check_measurement`, one message for every controller), calls the
subclass's :meth:`~BaseController.law` and clips the torque to ``tau_limit``. A user's controller
needs only the :class:`Controller` protocol; deriving from the base gives it the same checks.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np

from sipfbm.core.checks import real_array
from sipfbm.core import state as S
from sipfbm.core.errors import SettingsError, StateError


@runtime_checkable
class Controller(Protocol):
    """What the simulator and the real-time loop call."""

    def reset(self) -> None:
        """Forget any internal state before a run."""

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        """Torques [tau1, tau2], N m, for the measurement ``y`` (8,) at time ``t`` s."""


def check_measurement(y) -> np.ndarray:
    """The measured state as 8 finite floats, else a :class:`StateError` (the one check of every controller).

    Parameters
    ----------
    y : array_like, shape (8,)
        Measured state, :mod:`sipfbm.core.state`.

    Returns
    -------
    numpy.ndarray, shape (8,)

    Raises
    ------
    StateError
        Not 8 real numbers, or a NaN or an infinity among them.
    """
    try:
        arr = np.asarray(y, dtype=float)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (S.N_STATE,) or not np.all(np.isfinite(arr)):
        text = repr(y) if arr is None else np.array2string(arr, max_line_width=200)
        text = text if len(text) <= 120 else text[:117] + "..."
        if arr is not None:
            text = (f"shape {arr.shape}, expected (8,): {text}" if arr.shape != (S.N_STATE,)
                    else f"non-finite entries: {text}")
        raise StateError(f"the measured state y must be 8 finite numbers (the state of sipfbm.core.state), got {text}")
    return arr


class BaseController:
    """The template of the package's controllers: check the measurement, apply the law, clip.

    A subclass sets ``tau_limit`` (N m per joint, (2,); default no limit) and implements
    :meth:`law`; ``reset`` does nothing unless overridden. ``__call__`` is the one place that
    checks ``y`` (:func:`check_measurement`) and saturates the torque.
    """

    tau_limit: np.ndarray = np.full(S.N_INPUT, np.inf)

    def reset(self) -> None:
        """Forget any internal state before a run (nothing, unless a subclass keeps some)."""

    def law(self, t: float, y: np.ndarray) -> np.ndarray:
        """The unclipped torque [tau1, tau2], N m, for a checked measurement.

        Parameters
        ----------
        t : float
            Time, s.
        y : numpy.ndarray, shape (8,)
            Measured state, finite.

        Returns
        -------
        numpy.ndarray, shape (2,)
        """
        raise NotImplementedError(f"{type(self).__name__} must implement law(t, y)")

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        """Torques [tau1, tau2], N m, within ``+-tau_limit``, for the measurement ``y`` (8,) at ``t`` s.

        Parameters
        ----------
        t : float
            Time, s.
        y : array_like, shape (8,)
            Measured state.

        Returns
        -------
        numpy.ndarray, shape (2,)

        Raises
        ------
        StateError
            A measurement that is not 8 finite numbers.
        """
        return np.clip(self.law(t, check_measurement(y)), -self.tau_limit, self.tau_limit)


class LQRController(BaseController):
    """State feedback ``tau = -K (y - z_eq)``, clipped to ``+-tau_limit``.

    Parameters
    ----------
    K : array_like, shape (2, 8)
        Gain, e.g. :data:`sipfbm.PAPER_K` or ``sipfbm.lqr(A, B).K``.
    z_eq : array_like, shape (8,), optional
        Set point; default the paper's equilibrium ``[0, 0, 0, pi/2, 0, 0, 0, 0]``.
    tau_limit : float or array_like of 2 floats, optional
        Torque limit, N m, per joint; default None (no saturation). The paper
        gives no gear ratio for its Faulhaber 2224U006 motors, so no joint
        torque limit can be derived from the prototype; set one for your rig.

    Notes
    -----
    The paper writes ``tau = -K z``; with its errors defined as desired minus
    actual, the stable reading is ``tau = -K (z - z_eq) = K z~`` (docs/errata.md).
    """

    def __init__(self, K, z_eq=None, tau_limit=None) -> None:
        K = real_array(K, "K", (S.N_INPUT, S.N_STATE))
        z_eq = S.PAPER_EQUILIBRIUM.copy() if z_eq is None else real_array(z_eq, "z_eq", (S.N_STATE,))
        if tau_limit is None:
            limit = np.full(S.N_INPUT, np.inf)
        else:
            limit = real_array(tau_limit, "tau_limit", (S.N_INPUT,), broadcast=True, allow_inf=True)
            if not np.all(limit > 0):
                raise SettingsError(f"tau_limit must be positive (N m), got {tau_limit!r}", ("tau_limit",))
        self.K = K
        self.z_eq = z_eq
        self.tau_limit = limit
        for a in (self.K, self.z_eq, self.tau_limit):
            a.setflags(write=False)

    def law(self, t: float, y: np.ndarray) -> np.ndarray:
        """``-K (y - z_eq)``, N m, (2,) (the compiled loops apply the same law: :func:`sipfbm.engine.simloop.lqr_torque`).

        Parameters
        ----------
        t : float
            Time, s (unused: the law is static).
        y : numpy.ndarray, shape (8,)
            Measured state, checked by the base's ``__call__``.
        """
        return -self.K @ (y - self.z_eq)

    def __repr__(self) -> str:
        lim = None if np.all(np.isinf(self.tau_limit)) else self.tau_limit.tolist()
        return f"LQRController(K={self.K.tolist()}, tau_limit={lim})"


class ZeroController(LQRController):
    """No torque at all (free motion of the mechanism)."""

    def __init__(self) -> None:
        super().__init__(np.zeros((S.N_INPUT, S.N_STATE)))

    def __repr__(self) -> str:
        return "ZeroController()"


def check_torque(tau, t: float, controller) -> np.ndarray:
    """Validate a controller's output ``tau`` at time ``t``: shape (2,) and finite, else
    :class:`StateError` naming the ``controller``.

    Parameters
    ----------
    tau : array_like
        What the controller returned; expected shape (2,), N m.
    t : float
        Time of the call, s (for the message).
    controller : object
        The controller that returned it (its repr goes into the message).

    Returns
    -------
    numpy.ndarray, shape (2,)
        ``tau`` as floats.

    Raises
    ------
    StateError
        Wrong shape or non-finite entries.
    """
    try:
        arr = np.asarray(tau, dtype=float)
    except (TypeError, ValueError):  # a string, a dict, a ragged list: no torque at all
        text = repr(tau)
        raise StateError(f"controller {controller!r} returned {text if len(text) <= 80 else text[:77] + '...'} "
                         f"at t = {t:g} s, not a torque of shape (2,), N m") from None
    if arr.shape != (S.N_INPUT,):
        raise StateError(f"controller {controller!r} returned shape {arr.shape} at t = {t:g} s; expected (2,)")
    if not (math.isfinite(arr[0]) and math.isfinite(arr[1])):
        raise StateError(f"controller {controller!r} returned non-finite torque {arr.tolist()} at t = {t:g} s")
    return arr
