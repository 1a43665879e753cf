"""The signals of a log the equations are built from: the zero-order hold's kernels and weights, the torque
behind an actuator lag, the filtered angles' derivatives and the applied torques."""

from __future__ import annotations

import math

import numpy as np

from sipfbm.identification.errors import IdentificationError
from sipfbm.identification.filters import _filtered
from sipfbm.identification.logs import Log


def zoh_kernels(window: int, order: int) -> tuple[np.ndarray, np.ndarray]:
    """Weights on the intervals' torque moments that match a Savitzky-Golay second derivative.

    The filter's second derivative at sample k is ``sum_j c_j q_{k+j}`` (``c_j`` its coefficients).
    By Taylor's formula with integral remainder it is exactly ``sum_a int W_a(s) qdd(t_k + s) ds``
    over the window's intervals ``a = -m .. m-1``, where on ``[a, a+1)`` (in samples) the kernel is
    linear: ``sum_j c_j (j - s)`` over ``j > a >= 0`` and ``sum_j c_j (s - j)`` over ``j <= a < 0``.
    So it takes two numbers per interval: its mean ``M0_a = int qdd`` and first moment
    ``M1_a = int (s - a) qdd``, with weights ``P_a`` and ``Q_a``:
    ``sum_a P_a M0_a + Q_a M1_a``. The same weights on the applied torque's moments give the
    torque that this acceleration estimate belongs to.

    Parameters
    ----------
    window, order : int
        The Savitzky-Golay window (odd) and order.

    Returns
    -------
    P, Q : numpy.ndarray, shape (window - 1,)
        For ``a = -m .. m - 1``.
    """
    from scipy.signal import savgol_coeffs

    m = window // 2
    c = savgol_coeffs(window, order, deriv=2, delta=1.0, use="dot")
    P, Q = np.zeros(2 * m), np.zeros(2 * m)
    for j, cj in zip(range(-m, m + 1), c):
        for a in range(-m, m):
            if 0 <= a < j:
                P[a + m] += cj * (j - a)
                Q[a + m] -= cj
            elif j <= a < 0:
                P[a + m] += cj * (a - j)
                Q[a + m] += cj
    return P, Q


def zoh_weights(window: int, order: int) -> np.ndarray:
    """Weights on held torques (constant over each interval) matching a Savitzky-Golay second derivative.

    A held value ``u`` has moments ``M0 = u``, ``M1 = u / 2``, so the weight is ``P_a + Q_a / 2``
    (:func:`zoh_kernels`).

    Parameters
    ----------
    window, order : int
        The Savitzky-Golay window (odd) and order.

    Returns
    -------
    numpy.ndarray, shape (window - 1,)
        ``W_a`` for ``a = -m .. m - 1``; they sum to 1.
    """
    P, Q = zoh_kernels(window, order)
    return P + 0.5 * Q


def lag_moments(u: np.ndarray, T: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Mean and first moment over each held interval of the torque applied behind a first-order lag.

    The command ``u[k]`` is held over ``[t_k, t_k+1)``; the applied torque follows
    ``T da/dt = u - a`` from ``a = 0`` at the log's start (as the simulator's), so over an interval
    ``a(s) = u + (a_k - u) exp(-s / T)``. In units of the sample period, with ``r = T / dt``:
    ``M0 = u + (a_k - u) r (1 - e)`` and ``M1 = u / 2 + (a_k - u) (r^2 (1 - e) - r e)``,
    ``e = exp(-1 / r)``.

    Parameters
    ----------
    u : numpy.ndarray, shape (n, 2)
        Commanded torques, N m.
    T : float
        Time constant, s (0: the held command itself).
    dt : float
        Sample period, s.

    Returns
    -------
    M0, M1 : numpy.ndarray, shape (n, 2)
        N m (the first moment per sample period).
    """
    if T == 0.0:
        return u.copy(), 0.5 * u
    from scipy.signal import lfilter

    r = T / dt
    one_minus_e = -math.expm1(-1.0 / r)
    e = 1.0 - one_minus_e
    start = lfilter([0.0, one_minus_e], [1.0, -e], u, axis=0)   # a_k: a_{k+1} = e a_k + (1 - e) u_k
    d = start - u
    return u + d * (r * one_minus_e), 0.5 * u + d * (r * r * one_minus_e - r * e)


def zoh_torque(tau: np.ndarray, window: int, order: int, T_act: float = 0.0, dt: float = 1.0) -> np.ndarray:
    """The applied torque each sample's acceleration estimate belongs to, shape (n, 2), N m.

    Held commands (``tau[k]`` over ``[t_k, t_k+1)``), behind a first-order lag of ``T_act`` s if
    given, weighted over each window by :func:`zoh_kernels`.

    Parameters
    ----------
    tau : numpy.ndarray, shape (n, 2)
        Commanded torques, N m.
    window, order : int
    T_act : float
        Actuator lag, s (0: none).
    dt : float
        Sample period, s (used only with ``T_act``).

    Returns
    -------
    numpy.ndarray, shape (n, 2)
        Edges (``window // 2`` samples) keep the mid-interval value; they are trimmed anyway.
    """
    P, Q = zoh_kernels(window, order)
    M0, M1 = lag_moments(tau, T_act, dt)
    m = window // 2
    out = M0.copy()
    out[1:] = 0.5 * (M0[1:] + M0[:-1])
    for c in range(tau.shape[1]):
        # out[k] = sum_a P[a + m] M0[k + a] + Q[a + m] M1[k + a], a = -m .. m-1
        full = np.correlate(M0[:, c], P, mode="valid") + np.correlate(M1[:, c], Q, mode="valid")
        out[m:m + len(full), c] = full
    return out


def derivatives(log: Log, *, cutoff_hz: float | None = None, window: int = 9,
                order: int = 6, T_act: float = 0.0) -> tuple[np.ndarray, ...]:
    """Zero-phase filtered angles, rates, accelerations and torques of a log, its edges trimmed.

    Parameters
    ----------
    log : Log
    cutoff_hz : float, optional
        Butterworth (4th order, run forward and backward) cut-off applied to q and tau alike, Hz;
        None: unfiltered (clean logs).
    window, order : int
        Savitzky-Golay window (samples, odd) and polynomial order of the derivatives.
    T_act : float
        Actuator lag, s: ``tau`` is then the torque applied behind it (held logs only).

    Returns
    -------
    t (m,), q (m, 4), qd (m, 4), qdd (m, 4), tau (m, 2)
        In s, rad, rad/s, rad/s^2, N m.
    """
    q, qd, qdd = _angle_derivatives(log, cutoff_hz, window, order)
    tau = applied_torque(log, cutoff_hz=cutoff_hz, window=window, order=order, T_act=T_act)
    return log.t[_kept(log, cutoff_hz, window)], q, qd, qdd, tau


def _angle_derivatives(log: Log, cutoff_hz: float | None, window: int, order: int) -> tuple[np.ndarray, ...]:
    """The angles, rates and accelerations of :func:`derivatives` (rad, rad/s, rad/s^2), edges trimmed."""
    from scipy.signal import savgol_filter

    dt = _dt(log)
    q = _filtered(np.unwrap(log.q, axis=0), dt, cutoff_hz)
    qd = savgol_filter(q, window, order, deriv=1, delta=dt, axis=0)
    qdd = savgol_filter(q, window, order, deriv=2, delta=dt, axis=0)
    keep = _kept(log, cutoff_hz, window)
    return q[keep], qd[keep], qdd[keep]


def _dt(log: Log) -> float:
    return float(np.median(np.diff(log.t)))


def _kept(log: Log, cutoff_hz: float | None, window: int) -> slice:
    """The samples :func:`derivatives` keeps: the filters' edges trimmed."""
    cut = window + (0 if cutoff_hz is None else int(3.0 / (cutoff_hz * _dt(log))))
    return slice(cut, len(log.t) - cut)


def applied_torque(log: Log, *, cutoff_hz: float | None = None, window: int = 9, order: int = 6,
                   T_act: float = 0.0) -> np.ndarray:
    """The torques of :func:`derivatives` (its edges trimmed), shape (m, 2), N m.

    Parameters
    ----------
    log : Log
    cutoff_hz : float, optional
        Zero-phase low-pass, Hz (as in :func:`derivatives`).
    window : int
        Savitzky-Golay window, samples.
    order : int
        Savitzky-Golay order.
    T_act : float
        Actuator lag, s (0: none).

    Raises
    ------
    IdentificationError
        An actuator lag on a log whose torque was not held (continuous control).
    """
    dt = _dt(log)
    if log.zoh:
        tau = zoh_torque(log.tau, window, order, T_act, dt)
    elif T_act > 0:
        raise IdentificationError(f"{log.name}: an actuator lag needs a sampled log (torques held per sample); "
                                  f"this one is continuous")
    else:
        tau = log.tau.copy()
    return _filtered(tau, dt, cutoff_hz)[_kept(log, cutoff_hz, window)]


def _deriv_settings(settings: dict) -> dict:
    return {k: settings[k] for k in ("cutoff_hz", "window", "order")}
