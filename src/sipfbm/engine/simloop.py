"""Compiled pieces of the sampled-data simulator (numba): the fast LQR loop, and the extended model's.

:func:`run_linear` is Table 1's model (:func:`sipfbm.engine.kernels.dynamics_core`). The model
extensions (friction, rotor inertia, actuator lag; :meth:`sipfbm.Parameters.extensions`) have
their own pieces here, used only for a rig that has them, so that Table 1's runs stay as they were:

* :func:`forward_ext`: ``zdot`` of one state under the applied torque;
* :func:`advance_ext`: one zero-order-hold sample, ``nsub`` classic RK4 steps;
* :func:`run_linear_ext`: :func:`run_linear`'s loop with :func:`advance_ext`.

**The actuator lag** ``T_act da/dt = u - a`` (commanded torque u, applied torque a) is integrated
exactly, not by RK4: over a sample u is held, so ``a(s) = u + (a0 - u) exp(-s / T_act)``; each
RK4 stage of the plant evaluates the dynamics at the applied torque of its own time ``s`` (0,
h/2, h within each step of h), and the sample ends with ``a(dt)``. The lag thus adds no error
of its own; the plant's RK4 sees a smooth known input (its error stays O(h^4)). With
``T_act = 0``, ``a = u``. The lag state lives in the loop (and in the simulated rig), not in the
8-dim state.
"""

from __future__ import annotations

import math

import numpy as np

from sipfbm.engine import jitcache as _jitcache
from sipfbm.engine.events import check_events
from sipfbm.engine.kernels import STATUS_OK, dynamics_core
from sipfbm.engine.scalar_dynamics import accelerations_ext_call, extensions_tuple, params_tuple
from sipfbm.engine.sensing import measure
from sipfbm.core.stops import StopCode

_jit = _jitcache.njit(nogil=True, error_model="numpy")
_leaf = _jitcache.njit(nogil=True, _nrt=False, error_model="numpy")
_OKF = float(StopCode.OK)
_NONFINITEF = float(StopCode.NONFINITE)


@_leaf
def lqr_torque(y, K, z_eq, tau_limit, u):
    """``u = clip(-K (y - z_eq), -tau_limit, tau_limit)``: the sampled loops' control law.

    Parameters
    ----------
    y : numpy.ndarray, shape (8,)
        Measured state, see :mod:`sipfbm.core.state`.
    K : numpy.ndarray, shape (2, 8)
        State-feedback gain.
    z_eq : numpy.ndarray, shape (8,)
        Operating point of the feedback.
    tau_limit : numpy.ndarray, shape (2,)
        Torque saturation, N m.
    u : numpy.ndarray, shape (2,)
        Receives the commanded torques, N m.
    """
    for r in range(2):
        s = 0.0
        for j in range(8):
            s -= K[r, j] * (y[j] - z_eq[j])
        u[r] = min(max(s, -tau_limit[r]), tau_limit[r])


@_jit
def run_linear(z0, p, branch, dt, nsub, K, z_eq, tau_limit, delay, steps, noise, filtered, alpha,
               force, arm, fall_limit, singularity_limit, Z, TAU, Y):
    """Sampled LQR loop with zero-order hold, entirely compiled.

    Each sample k: measure y_k, tau = clip(-K (y_k - z_eq)), optionally delayed
    by one sample, held while the plant advances ``nsub`` RK4 steps of
    ``dt / nsub`` under the force ``force[k]`` at the pendulum point ``arm``.
    The run has ``n = force.shape[0]`` samples. States are in the order of
    :mod:`sipfbm.core.state` (rad, rad/s).

    Parameters
    ----------
    z0 : numpy.ndarray, shape (8,)
        Initial state.
    p : numpy.ndarray, shape (18,)
        Parameters, :meth:`sipfbm.Parameters.as_array` (SI units).
    branch : {1, -1}
        Assembly branch of the five-bar.
    dt : float
        Sampling period of the controller, s.
    nsub : int
        RK4 steps of the plant per sample, >= 1.
    K : numpy.ndarray, shape (2, 8)
        State-feedback gain, N m per unit of the state.
    z_eq : numpy.ndarray, shape (8,)
        Operating point of the feedback.
    tau_limit : numpy.ndarray, shape (2,)
        Torque saturation of each joint, N m (``inf`` for none).
    delay : bool
        Apply each torque one sample late (the first sample applies zero).
    steps : numpy.ndarray, shape (4,)
        Encoder quantization step of each angle, rad (0: exact); see
        :func:`sipfbm.engine.sensing.measure`.
    noise : numpy.ndarray, shape (n, 4)
        Angle noise of each sample, rad.
    filtered : bool
        Estimate the rates by a filtered difference (else measure them exactly).
    alpha : float
        Gain of that filter, :func:`sipfbm.scenario.sensors.filter_gain`.
    force : numpy.ndarray, shape (n, 3)
        Force on the pendulum in Sigma_0 during each sample, N.
    arm : float
        Where it acts: distance along the pendulum's axis from its base, m.
    fall_limit : float
        The run stops (``StopCode.FELL``) when ``|phi|`` or ``|theta|`` exceeds this, rad.
    singularity_limit : float
        The run stops (``StopCode.NEAR_SINGULAR``) when ``|sin(psi2 - psi1)|`` falls below this.
    Z : numpy.ndarray, shape (n + 1, 8)
        Output: the state at each sample time, ``Z[0] = z0``.
    TAU : numpy.ndarray, shape (n, 2)
        Output: the torque applied during each sample, N m.
    Y : numpy.ndarray, shape (n, 8)
        Output: the measurement at each sample.

    Returns
    -------
    done : int
        Samples done; rows ``Z[:done + 1]``, ``TAU[:done]``, ``Y[:done]`` (at
        least) are filled.
    code : int
        A :class:`sipfbm.core.stops.StopCode` value: ``OK`` when all ``n`` samples
        ran, else the event or the kernel status that stopped the run.
    """
    n = force.shape[0]
    z = z0.copy()
    y = np.empty(8)
    y_prev = np.empty(4)
    v = np.empty(4)
    u = np.empty(2)
    tau_prev = np.zeros(2)
    zrow = np.empty((1, 8))
    trow = np.empty((1, 2))
    frow = np.empty((1, 3))
    orow = np.empty((1, 8))
    st = np.zeros(1, dtype=np.int64)
    beta = np.empty(2)
    for i in range(8):
        Z[0, i] = z[i]
    for k in range(n):
        measure(z, steps, noise[k], filtered, alpha, dt, k == 0, y_prev, v, y)
        for i in range(8):
            Y[k, i] = y[i]
        lqr_torque(y, K, z_eq, tau_limit, u)
        for r in range(2):
            if delay:
                trow[0, r] = tau_prev[r]
                tau_prev[r] = u[r]
            else:
                trow[0, r] = u[r]
            TAU[k, r] = trow[0, r]
        for i in range(8):
            zrow[0, i] = z[i]
        for i in range(3):
            frow[0, i] = force[k, i]
        dynamics_core(zrow, trow, frow, arm, p, branch, dt / nsub, nsub, orow, st)
        if st[0] != STATUS_OK:
            return k, st[0]
        for i in range(8):
            z[i] = orow[0, i]
            Z[k + 1, i] = z[i]
        code = check_events(z, p, branch, fall_limit, singularity_limit, beta)
        if code != STATUS_OK:
            return k + 1, code
    return n, STATUS_OK


@_leaf
def _f_ext(y, a0, a1, fx, fy, fz, arm, p, x, branch):
    """``(zdot, status)`` of the 8-tuple ``y`` under the applied torques ``a0, a1`` (the extended model)."""
    fin = math.isfinite(0.0 * y[0] + 0.0 * y[1] + 0.0 * y[2] + 0.0 * y[3] + 0.0 * y[4] + 0.0 * y[5]
                        + 0.0 * y[6] + 0.0 * y[7] + 0.0 * a0 + 0.0 * a1)
    q0, q1, q2, q3, st = accelerations_ext_call(y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], a0, a1, fx, fy,
                                                fz, arm, p, x, branch)
    return (y[4], y[5], y[6], y[7], q0, q1, q2, q3), (st if fin else _NONFINITEF)


@_leaf
def _axpy(y, c, k):
    """``y + c k`` of two 8-tuples."""
    return (y[0] + c * k[0], y[1] + c * k[1], y[2] + c * k[2], y[3] + c * k[3],
            y[4] + c * k[4], y[5] + c * k[5], y[6] + c * k[6], y[7] + c * k[7])


@_leaf
def lag(u, a0, s, T):
    """The applied torque ``s`` s after ``a0`` under the held command ``u`` (first-order lag of ``T`` s).

    Parameters
    ----------
    u : float
        Commanded torque, N m.
    a0 : float
        Applied torque at ``s = 0``, N m.
    s : float
        Time since then, s.
    T : float
        Time constant, s (0: no lag, ``u``).

    Returns
    -------
    float
        ``u + (a0 - u) exp(-s / T)``, N m.
    """
    return u if T == 0.0 else u + (a0 - u) * math.exp(-s / T)


@_leaf
def rk4_ext(y, h, s, u0, u1, a0, a1, fx, fy, fz, arm, p, x, branch):
    """One RK4 step of ``h`` s starting ``s`` s into the sample: ``(ynew, status)`` (the extended model).

    Parameters
    ----------
    y : tuple of 8 float
        The state at the step's start (the state order of :mod:`sipfbm.core.state`).
    h : float
        Step, s.
    s : float
        Time since the held command was sent, s (where the lag's response starts).
    u0, u1 : float
        The held command, N m.
    a0, a1 : float
        The applied torques when the command was sent (the lag's start), N m.
    fx, fy, fz : float
        The knock's force, N.
    arm : float
        Where the knock acts along the pendulum, m.
    p : numpy.ndarray, shape (18,)
        Table 1's parameters.
    x : numpy.ndarray
        The rig's extension terms (:data:`sipfbm.core.params.EXTENSION_NAMES`; ``T_act`` among them).
    branch : int
        The five-bar's working mode.

    Returns
    -------
    ynew : tuple of 8 float
        The state after the step.
    status : float
        A :class:`~sipfbm.core.stops.StopCode` value (OK unless the step met a singularity or a NaN).
    """
    T = x[14]
    k, st = _f_ext(y, lag(u0, a0, s, T), lag(u1, a1, s, T), fx, fy, fz, arm, p, x, branch)
    acc = _axpy((0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 1.0 / 6.0, k)
    b0, b1 = lag(u0, a0, s + 0.5 * h, T), lag(u1, a1, s + 0.5 * h, T)
    if st == _OKF:
        k, st = _f_ext(_axpy(y, 0.5 * h, k), b0, b1, fx, fy, fz, arm, p, x, branch)
        acc = _axpy(acc, 2.0 / 6.0, k)
    if st == _OKF:
        k, st = _f_ext(_axpy(y, 0.5 * h, k), b0, b1, fx, fy, fz, arm, p, x, branch)
        acc = _axpy(acc, 2.0 / 6.0, k)
    if st == _OKF:
        k, st = _f_ext(_axpy(y, h, k), lag(u0, a0, s + h, T), lag(u1, a1, s + h, T), fx, fy, fz, arm, p, x,
                       branch)
        acc = _axpy(acc, 1.0 / 6.0, k)
    ynew = _axpy(y, h, acc)
    if st == _OKF and not math.isfinite(0.0 * ynew[0] + 0.0 * ynew[1] + 0.0 * ynew[2] + 0.0 * ynew[3]
                                        + 0.0 * ynew[4] + 0.0 * ynew[5] + 0.0 * ynew[6] + 0.0 * ynew[7]):
        st = _NONFINITEF
    return ynew, st


@_jit
def forward_ext(z, a, force, arm, p, x, branch, out):
    """``zdot`` of one state of the extended model under the applied torque ``a``, into ``out``; a status.

    Parameters
    ----------
    z : numpy.ndarray, shape (8,)
        State, see :mod:`sipfbm.core.state`.
    a : numpy.ndarray, shape (2,)
        Applied torques (after the actuator lag), N m.
    force : numpy.ndarray, shape (3,)
        Force on the pendulum, Sigma_0, N.
    arm : float
        Where it acts along the pendulum's axis, m.
    p : numpy.ndarray, shape (18,)
        ``Parameters.as_array()``.
    x : numpy.ndarray, shape (16,)
        ``Parameters.extensions()``.
    branch : {1, -1}
        Assembly branch.
    out : numpy.ndarray, shape (8,)
        Receives ``[qd, qdd]`` (rad/s, rad/s^2) when the status is OK.

    Returns
    -------
    int
        A :class:`~sipfbm.core.stops.StopCode` value.
    """
    y = (z[0], z[1], z[2], z[3], z[4], z[5], z[6], z[7])
    k, st = _f_ext(y, a[0], a[1], force[0], force[1], force[2], arm, params_tuple(p), extensions_tuple(x),
                   branch)
    if st == _OKF:
        for i in range(8):
            out[i] = k[i]
    return int(st)


@_jit
def advance_ext(z, u, a, force, arm, p, x, branch, dt, nsub, out):
    """One sample of ``dt`` s of the extended model: command ``u`` held, ``nsub`` RK4 steps, the lag exact.

    Parameters
    ----------
    z : numpy.ndarray, shape (8,)
        State at the sample's start.
    u : numpy.ndarray, shape (2,)
        Commanded torques, held over the sample, N m.
    a : numpy.ndarray, shape (2,)
        Applied torques at the sample's start, N m; overwritten with those at its end (when OK).
    force : numpy.ndarray, shape (3,)
        Force on the pendulum during the sample, Sigma_0, N.
    arm : float
        Where it acts along the pendulum's axis, m.
    p : numpy.ndarray, shape (18,)
        ``Parameters.as_array()``.
    x : numpy.ndarray, shape (16,)
        ``Parameters.extensions()`` (``x[14]`` is ``T_act``).
    branch : {1, -1}
        Assembly branch.
    dt : float
        The sample, s.
    nsub : int
        RK4 steps, >= 1.
    out : numpy.ndarray, shape (8,)
        Receives the state at the sample's end (when OK).

    Returns
    -------
    int
        A :class:`~sipfbm.core.stops.StopCode` value (the first failing stage's).
    """
    pt, xt = params_tuple(p), extensions_tuple(x)
    y = (z[0], z[1], z[2], z[3], z[4], z[5], z[6], z[7])
    u0, u1, a0, a1 = u[0], u[1], a[0], a[1]
    fin = math.isfinite(0.0 * u0 + 0.0 * u1 + 0.0 * a0 + 0.0 * a1 + 0.0 * force[0] + 0.0 * force[1]
                        + 0.0 * force[2])
    st = _OKF if fin else _NONFINITEF
    h = dt / nsub
    for j in range(nsub):
        if st != _OKF:
            break
        y, st = rk4_ext(y, h, j * h, u0, u1, a0, a1, force[0], force[1], force[2], arm, pt, xt, branch)
    if st == _OKF:
        for i in range(8):
            out[i] = y[i]
        a[0] = lag(u0, a0, dt, xt[14])
        a[1] = lag(u1, a1, dt, xt[14])
    return int(st)


@_jit
def run_linear_ext(z0, p, x, branch, dt, nsub, K, z_eq, tau_limit, delay, steps, noise, filtered, alpha,
                   force, arm, fall_limit, singularity_limit, Z, TAU, Y, A):
    """:func:`run_linear` for the extended model (``x = Parameters.extensions()``), :func:`advance_ext` per sample.

    The arguments are :func:`run_linear`'s, with ``x`` after ``p`` and ``A`` at the end.
    ``TAU`` holds the commands, what a rig logs.

    Parameters
    ----------
    z0 : numpy.ndarray, shape (8,)
        Initial state.
    p : numpy.ndarray, shape (18,)
        Parameters, :meth:`sipfbm.Parameters.as_array` (SI units).
    x : numpy.ndarray, shape (16,)
        The extensions, :meth:`sipfbm.Parameters.extensions`.
    branch : {1, -1}
        Assembly branch of the five-bar.
    dt : float
        Sampling period of the controller, s.
    nsub : int
        RK4 steps of the plant per sample, >= 1.
    K : numpy.ndarray, shape (2, 8)
        State-feedback gain.
    z_eq : numpy.ndarray, shape (8,)
        Operating point of the feedback.
    tau_limit : numpy.ndarray, shape (2,)
        Torque saturation of each joint, N m (``inf`` for none).
    delay : bool
        Apply each command one sample late (the first sample commands zero).
    steps : numpy.ndarray, shape (4,)
        Encoder quantization step of each angle, rad (0: exact).
    noise : numpy.ndarray, shape (n, 4)
        Angle noise of each sample, rad.
    filtered : bool
        Estimate the rates by a filtered difference (else measure them exactly).
    alpha : float
        Gain of that filter.
    force : numpy.ndarray, shape (n, 3)
        Force on the pendulum in Sigma_0 during each sample, N.
    arm : float
        Where it acts along the pendulum's axis, m.
    fall_limit : float
        Tilt limit, rad (``StopCode.FELL``).
    singularity_limit : float
        Smallest ``|sin(psi2 - psi1)|`` (``StopCode.NEAR_SINGULAR``).
    Z : numpy.ndarray, shape (n + 1, 8)
        Output: the state at each sample time.
    TAU : numpy.ndarray, shape (n, 2)
        Output: the torque commanded during each sample, N m.
    Y : numpy.ndarray, shape (n, 8)
        Output: the measurement at each sample.
    A : numpy.ndarray, shape (n + 1, 2)
        Output: the applied torque at each sample time, N m (``A[0] = 0``: the drives start at rest).

    Returns
    -------
    done : int
        Samples done, as :func:`run_linear`.
    code : int
        A :class:`sipfbm.core.stops.StopCode` value, as :func:`run_linear`.
    """
    n = force.shape[0]
    z = z0.copy()
    y, y_prev, v = np.empty(8), np.empty(4), np.empty(4)
    u, cmd, a = np.empty(2), np.zeros(2), np.zeros(2)
    tau_prev = np.zeros(2)
    znew, beta = np.empty(8), np.empty(2)
    for i in range(8):
        Z[0, i] = z[i]
    A[0, 0] = A[0, 1] = 0.0
    for k in range(n):
        measure(z, steps, noise[k], filtered, alpha, dt, k == 0, y_prev, v, y)
        for i in range(8):
            Y[k, i] = y[i]
        lqr_torque(y, K, z_eq, tau_limit, u)
        for r in range(2):
            if delay:
                cmd[r] = tau_prev[r]
                tau_prev[r] = u[r]
            else:
                cmd[r] = u[r]
            TAU[k, r] = cmd[r]
        st = advance_ext(z, cmd, a, force[k], arm, p, x, branch, dt, nsub, znew)
        if st != STATUS_OK:
            return k, st
        for i in range(8):
            z[i] = znew[i]
            Z[k + 1, i] = z[i]
        A[k + 1, 0], A[k + 1, 1] = a[0], a[1]
        code = check_events(z, p, branch, fall_limit, singularity_limit, beta)
        if code != STATUS_OK:
            return k + 1, code
    return n, STATUS_OK
