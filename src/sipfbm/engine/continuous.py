"""Continuous LQR control, compiled (numba): Dormand-Prince 5(4) with the controller in every stage.

The compiled counterpart of the ``solve_ivp`` path of :func:`sipfbm.sim.simulation.simulate`
with ``dt=None`` for an :class:`~sipfbm.control.LQRController`: the right-hand side is
``f(z, clip(-K (z - z_eq), +-tau_limit), F)`` evaluated at every stage, so the
controller is continuous as in the paper's simulation.

The integrator is Hairer and Wanner's DOPRI5 (*Solving Ordinary Differential
Equations I*, Sec. II.5 and the code ``dopri5``): the 5(4) embedded pair with
FSAL, the error norm ``sqrt(mean((err_i / (atol + rtol max(|y_i|, |ynew_i|)))^2))``,
the PI step-size controller (beta = 0.04, exponent 0.2 - 0.75 beta, factors in
[0.2, 10], safety 0.9) and Hairer's starting step; the output times are served
by its fourth-order dense output (``contd5``). A stage that fails (the five-bar
leaves its workspace, a singular mass matrix, an overflow) rejects the step as a
too-large error would; only when the step has shrunk to round-off of ``t``
does its status end the run.

The run is integrated in pieces between knock edges (a knock is a
piecewise-constant force, so the integration restarts at its edges and the
FSAL derivative is recomputed under the new force). After each accepted step
the events of :func:`sipfbm.engine.events.check_events` (the fall limit, the
parallel-singularity limit) are checked at its end; if one fired, its time is
located on the dense output by bisection to round-off of ``t`` (as
``solve_ivp``'s terminal events do with ``brentq``) and the run ends with a
last row at that time, past the limit.

Right-hand-side evaluations are counted against ``max_evals``
(``StopCode.STIFF`` beyond it), as the ``solve_ivp`` path does. The dynamics
are :func:`sipfbm.engine.scalar_dynamics.accelerations`, the same compiled code as
:func:`sipfbm.engine.kernels.dynamics_rows`.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba.extending import overload

from sipfbm.engine import jitcache as _jitcache
from sipfbm.engine.events import check_events
from sipfbm.engine.scalar_dynamics import accelerations_call, accelerations_ext_call, extensions_tuple, params_tuple
from sipfbm.core.stops import StopCode

_OK = int(StopCode.OK)
_NONFINITE = int(StopCode.NONFINITE)
_FELL = int(StopCode.FELL)
_NEAR_SINGULAR = int(StopCode.NEAR_SINGULAR)
_STIFF = int(StopCode.STIFF)

_jit = _jitcache.njit(nogil=True, error_model="numpy")
_inl = numba.njit(inline="always", error_model="numpy", cache=False)

# Dormand-Prince 5(4): the stages' coefficients (row s: stage s + 1 from k_0..k_{s-1}; row 6: the
# 5th-order weights, whose stage is f(ynew), FSAL), the error weights and the dense-output weights.
_A = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [1.0 / 5.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [19372.0 / 6561.0, -25360.0 / 2187.0, 64448.0 / 6561.0, -212.0 / 729.0, 0.0, 0.0],
    [9017.0 / 3168.0, -355.0 / 33.0, 46732.0 / 5247.0, 49.0 / 176.0, -5103.0 / 18656.0, 0.0],
    [35.0 / 384.0, 0.0, 500.0 / 1113.0, 125.0 / 192.0, -2187.0 / 6784.0, 11.0 / 84.0],
])
_E1, _E3, _E4, _E5, _E6, _E7 = (71.0 / 57600.0, -71.0 / 16695.0, 71.0 / 1920.0, -17253.0 / 339200.0,
                                22.0 / 525.0, -1.0 / 40.0)
_D1, _D3, _D4, _D5, _D6, _D7 = (-12715105075.0 / 11282082432.0, 87487479700.0 / 32700410799.0,
                                -10690763975.0 / 1880347072.0, 701980252875.0 / 199316789632.0,
                                -1453857185.0 / 822651844.0, 69997945.0 / 29380423.0)
# The PI controller of dopri5.
_BETA = 0.04
_EXPO1 = 0.2 - 0.75 * _BETA
_FACC1 = 1.0 / 0.2
_FACC2 = 1.0 / 10.0
_SAFE = 0.9
#: Factor of the step after a failed stage.
_SHRINK = 0.25


@_inl
def _torque(y, K, z_eq, lim):
    """clip(-K (y - z_eq), +-tau_limit), as ``simloop.run_linear``."""
    s0 = 0.0
    s1 = 0.0
    for j in range(8):
        d = y[j] - z_eq[j]
        s0 -= K[0, j] * d
        s1 -= K[1, j] * d
    return min(max(s0, -lim[0]), lim[0]), min(max(s1, -lim[1]), lim[1])


def _accelerations(q1, phi, th, q2, dq1, dphi, dth, dq2, t0, t1, fx, fy, fz, arm, p, x, branch):
    """The accelerations of Table 1's model (``x == ()``) or of the extended one (``x`` 16 floats).

    Only compiled code calls it: the choice is made at compile time from ``x``'s type
    (:func:`_accelerations_overload`).
    """
    raise NotImplementedError("compiled code only")  # pragma: no cover


@overload(_accelerations, jit_options={"error_model": "numpy"})
def _accelerations_overload(q1, phi, th, q2, dq1, dphi, dth, dq2, t0, t1, fx, fy, fz, arm, p, x, branch):
    """Numba's typing of :func:`_accelerations`: ``accelerations_call`` for an empty ``x``, else the extended."""
    if isinstance(x, numba.types.BaseTuple) and len(x) == 0:
        def table_1(q1, phi, th, q2, dq1, dphi, dth, dq2, t0, t1, fx, fy, fz, arm, p, x, branch):
            return accelerations_call(q1, phi, th, q2, dq1, dphi, dth, dq2, t0, t1, fx, fy, fz, arm, p, branch)
        return table_1

    def extended(q1, phi, th, q2, dq1, dphi, dth, dq2, t0, t1, fx, fy, fz, arm, p, x, branch):
        return accelerations_ext_call(q1, phi, th, q2, dq1, dphi, dth, dq2, t0, t1, fx, fy, fz, arm, p, x, branch)
    return extended


def _lag_of(x):
    """The actuator lag ``T_act`` of the extensions ``x`` (s), 0 for Table 1's model (``x == ()``).

    Only compiled code calls it (:func:`_lag_of_overload`).
    """
    raise NotImplementedError("compiled code only")  # pragma: no cover


@overload(_lag_of, jit_options={"error_model": "numpy"})
def _lag_of_overload(x):
    """Numba's typing of :func:`_lag_of`: the constant 0 for an empty ``x``, else ``x[14]``."""
    if isinstance(x, numba.types.BaseTuple) and len(x) == 0:
        return lambda x: 0.0
    return lambda x: x[14]


@_jit
def _rhs(y, kr, m):
    """kr = f(y) under the LQR torque and the piece's force; returns a StopCode (int).

    ``m`` is the model's tuple ``(p, branch, K, z_eq, tau_limit, force, x)``, ``force = (fx, fy, fz, arm)``,
    ``x`` the 16 extensions (``Parameters.extensions()``, a tuple) or ``()`` for Table 1's model: the
    choice is made by ``x``'s type at compile time (:func:`_accelerations`), so that Table 1's path
    never compiles the extended dynamics.
    Compiled as a function of its own, called by the stages (inlined at each of them, Numba's type
    inference of the loop took minutes). The dynamics are
    :func:`sipfbm.engine.scalar_dynamics.accelerations`, those of every compiled path.
    """
    p, branch, K, z_eq, lim, force, x = m
    u0, u1 = _torque(y, K, z_eq, lim)
    lag = _lag_of(x)
    # behind an actuator lag the applied torques are the states y[8], y[9]: T_act a' = u - a
    t0, t1 = (y[8], y[9]) if lag > 0.0 else (u0, u1)
    fin = 0.0 * t0 + 0.0 * t1
    for i in range(y.shape[0]):
        fin += 0.0 * y[i]
    if not math.isfinite(fin):
        return _NONFINITE
    fx, fy, fz, arm = force
    x0, x1, x2, x3, st = _accelerations(y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], t0, t1, fx, fy, fz, arm,
                                        params_tuple(p), x, branch)
    if st != 0.0:
        return int(st)
    for i in range(4):
        kr[i] = y[4 + i]
    kr[4] = x0
    kr[5] = x1
    kr[6] = x2
    kr[7] = x3
    if lag > 0.0:
        kr[8] = (u0 - t0) / lag
        kr[9] = (u1 - t1) / lag
    return _OK


@_inl
def _dopri_step(y, h, k, ys, ynew, m):
    """Stages 2-7 of a step of ``h`` from y (k[0] = f(y) given): ynew and k[6] = f(ynew); a StopCode."""
    for s in range(1, 7):
        out = ys if s < 6 else ynew
        for i in range(y.shape[0]):
            acc = 0.0
            for j in range(s):
                acc += _A[s, j] * k[j, i]
            out[i] = y[i] + h * acc
        st = _rhs(out, k[s], m)
        if st != _OK:
            return st
    return _OK


@_inl
def _error(y, ynew, k, h, rtol, atol):
    """The scaled RMS norm of the embedded error estimate (1 is the tolerance)."""
    s = 0.0
    for i in range(y.shape[0]):
        e = h * (_E1 * k[0, i] + _E3 * k[2, i] + _E4 * k[3, i] + _E5 * k[4, i] + _E6 * k[5, i] + _E7 * k[6, i])
        sk = atol + rtol * max(abs(y[i]), abs(ynew[i]))
        s += (e / sk) * (e / sk)
    return math.sqrt(s / y.shape[0])


@_inl
def _dense_coefficients(y, ynew, k, h, rc):
    """The coefficients of the dense output of the step (``rcont1..5`` of dopri5) into rc (5, n)."""
    for i in range(y.shape[0]):
        ydiff = ynew[i] - y[i]
        bspl = h * k[0, i] - ydiff
        rc[0, i] = y[i]
        rc[1, i] = ydiff
        rc[2, i] = bspl
        rc[3, i] = ydiff - h * k[6, i] - bspl
        rc[4, i] = h * (_D1 * k[0, i] + _D3 * k[2, i] + _D4 * k[3, i] + _D5 * k[4, i] + _D6 * k[5, i]
                        + _D7 * k[6, i])


@_inl
def _dense(rc, th, out):
    """The state at the fraction ``th`` of the step, from its dense-output coefficients."""
    th1 = 1.0 - th
    for i in range(out.shape[0]):
        out[i] = rc[0, i] + th * (rc[1, i] + th1 * (rc[2, i] + th * (rc[3, i] + th1 * rc[4, i])))


@_inl
def _initial_step(y, k, ys, span, rtol, atol, m):
    """Hairer's starting step for a 5th-order method (``hinit`` of dopri5), at most ``span``."""
    dnf = 0.0
    dny = 0.0
    for i in range(y.shape[0]):
        sk = atol + rtol * abs(y[i])
        dnf += (k[0, i] / sk) ** 2
        dny += (y[i] / sk) ** 2
    h = 1e-6 if (dnf <= 1e-10 or dny <= 1e-10) else 0.01 * math.sqrt(dny / dnf)
    h = min(h, span)
    for i in range(y.shape[0]):
        ys[i] = y[i] + h * k[0, i]
    if _rhs(ys, k[1], m) != _OK:
        return h
    der2 = 0.0
    for i in range(y.shape[0]):
        sk = atol + rtol * abs(y[i])
        der2 += ((k[1, i] - k[0, i]) / sk) ** 2
    der12 = max(math.sqrt(der2) / h, math.sqrt(dnf))
    h1 = (0.01 / der12) ** 0.2 if der12 > 1e-15 else max(1e-6, h * 1e-3)
    return min(100.0 * h, h1, span)


@_inl
def _fired(code):
    return code == _FELL or code == _NEAR_SINGULAR


@_inl
def _locate(rc, t, h, m, limits, yd, beta):
    """The earliest fraction of the step at which an event fires (bisection on the dense output).

    Returns ``(th, code)``: the event has fired at ``th`` and not at some
    fraction within round-off of ``t`` before it; ``code`` is its StopCode.
    """
    p, branch = m[0], m[1]
    lo, hi = 0.0, 1.0
    for _ in range(200):
        if (hi - lo) * h <= 4.0 * 2.220446049250313e-16 * max(1.0, abs(t)):
            break
        mid = 0.5 * (lo + hi)
        _dense(rc, mid, yd)
        if _fired(check_events(yd, p, branch, limits[0], limits[1], beta)):
            hi = mid
        else:
            lo = mid
    _dense(rc, hi, yd)
    code = check_events(yd, p, branch, limits[0], limits[1], beta)
    return hi, code if _fired(code) else _FELL


@_inl
def _record(t, y, out, rows, m):
    """Row ``rows`` of the output: time, state and the LQR torque at that state."""
    T, Z, TAU = out
    T[rows] = t
    for i in range(8):
        Z[rows, i] = y[i]
    TAU[rows, 0], TAU[rows, 1] = _torque(y, m[2], m[3], m[4])
    return rows + 1


@_inl
def _emit(t_grid, gi, until, t, h, tn, ynew, rc, yd, out, rows, m):
    """Output the grid times in ``(t, until]`` of the accepted step ``[t, tn]``; the new (gi, rows)."""
    while gi < t_grid.shape[0] and t_grid[gi] <= until:
        tg = t_grid[gi]
        if tg == tn:
            rows = _record(tg, ynew, out, rows, m)
        else:
            _dense(rc, (tg - t) / h, yd)
            rows = _record(tg, yd, out, rows, m)
        gi += 1
    return gi, rows


@_inl
def _control(err, facold, h, rejected):
    """The next step after an accepted step with error ``err`` (the PI controller), and the new facold."""
    fac11 = err ** _EXPO1
    fac = max(_FACC2, min(_FACC1, fac11 / facold ** _BETA / _SAFE))
    hnew = h / fac
    if rejected:
        hnew = min(hnew, h)
    return hnew, max(err, 1e-4)


@_inl
def _piece(b, t, y, h, k, ys, ynew, rc, yd, beta, t_grid, gi, out, rows, nevals, facold, m, opts):
    """Integrate from ``t`` to the piece's end ``b`` (k[0] = f(y) given), with output and events.

    Returns ``(code, t, h, gi, rows, nevals, facold)``; ``code`` is OK at ``b``,
    else the event (its row written) or the failure that ended the run.
    """
    rtol, atol, max_evals, fall_limit, singularity_limit = opts
    rejected = False
    while t < b:
        if nevals > max_evals:
            return _STIFF, t, h, gi, rows, nevals, facold
        last = t + 1.01 * h >= b
        hh = b - t if last else h
        st = _dopri_step(y, hh, k, ys, ynew, m)
        nevals += 6
        err = _error(y, ynew, k, hh, rtol, atol) if st == _OK else math.inf
        if not (err <= 1.0):
            if hh <= 10.0 * (np.nextafter(t, math.inf) - t):
                return (st if st != _OK else _STIFF), t, h, gi, rows, nevals, facold
            h = hh * _SHRINK if st != _OK else hh / min(_FACC1, err ** _EXPO1 / _SAFE)
            rejected = True
            continue
        hnew, facold = _control(err, facold, hh, rejected)
        rejected = False
        tn = b if last else t + hh
        _dense_coefficients(y, ynew, k, hh, rc)
        if _fired(check_events(ynew, m[0], m[1], fall_limit, singularity_limit, beta)):
            th, code = _locate(rc, t, hh, m, (fall_limit, singularity_limit), yd, beta)
            te = tn if th == 1.0 else t + th * hh
            gi, rows = _emit(t_grid, gi, te, t, hh, tn, ynew, rc, yd, out, rows, m)
            _dense(rc, th, yd)
            rows = _record(te, ynew if th == 1.0 else yd, out, rows, m)
            return code, te, hh, gi, rows, nevals, facold
        gi, rows = _emit(t_grid, gi, tn, t, hh, tn, ynew, rc, yd, out, rows, m)
        for i in range(y.shape[0]):
            y[i] = ynew[i]
            k[0, i] = k[6, i]
        t = tn
        h = hnew
    return _OK, t, h, gi, rows, nevals, facold


@_jit
def run_lqr(z0, p, branch, K, z_eq, tau_limit, edges, forces, arm, t_grid, fall_limit, singularity_limit,
            rtol, atol, max_evals, T, Z, TAU):
    """Continuous LQR control from ``z0`` over ``[edges[0], edges[-1]]``, output at ``t_grid``.

    Parameters
    ----------
    z0 : numpy.ndarray, shape (8,)
        Initial state, see :mod:`sipfbm.core.state` (checked by the caller: no event at it).
    p : numpy.ndarray, shape (18,)
        Parameters, :meth:`sipfbm.Parameters.as_array` (SI units).
    branch : {1, -1}
        Assembly branch.
    K : numpy.ndarray, shape (2, 8)
        State-feedback gain: ``tau = clip(-K (z - z_eq), +-tau_limit)`` at every stage.
    z_eq : numpy.ndarray, shape (8,)
        Operating point of the feedback.
    tau_limit : numpy.ndarray, shape (2,)
        Torque saturation, N m (``inf`` for none).
    edges : numpy.ndarray, shape (n_pieces + 1,)
        Increasing times, s: the run's start, the knock edges, its end.
    forces : numpy.ndarray, shape (n_pieces, 3)
        The force on the pendulum (Sigma_0, N) during each piece.
    arm : float
        Where it acts: distance along the pendulum's axis from its base, m.
    t_grid : numpy.ndarray, shape (n,)
        Output times, increasing, ``t_grid[0] == edges[0]``.
    fall_limit : float
        Tilt limit, rad (``StopCode.FELL``).
    singularity_limit : float
        Smallest ``|sin(psi2 - psi1)|`` (``StopCode.NEAR_SINGULAR``).
    rtol, atol : float
        Tolerances of the local error.
    max_evals : int
        Budget of right-hand-side evaluations (``StopCode.STIFF`` beyond it).
    T : numpy.ndarray, shape (n + 1,)
        Receives the output times: ``t_grid`` up to the end or the stop, then an event's time.
    Z : numpy.ndarray, shape (n + 1, 8)
        Receives the states at those times.
    TAU : numpy.ndarray, shape (n + 1, 2)
        Receives the controller's torque at those states, N m.

    Returns
    -------
    rows : int
        Rows of ``T``, ``Z``, ``TAU`` filled (at least 1: the start).
    code : int
        ``StopCode.OK`` at the end; else the event (its time is ``T[rows - 1]``)
        or the failure (``NONFINITE``, ``UNREACHABLE``, ``SINGULAR``, ``NOT_PD``, ``STIFF``).
    nevals : int
        Right-hand-side evaluations used.
    """
    return _run(z0, p, branch, K, z_eq, tau_limit, edges, forces, arm, t_grid, fall_limit, singularity_limit,
                rtol, atol, max_evals, T, Z, TAU, ())


@_jit
def run_lqr_ext(z0, p, branch, K, z_eq, tau_limit, edges, forces, arm, t_grid, fall_limit,
                singularity_limit, rtol, atol, max_evals, T, Z, TAU, x):
    """:func:`run_lqr` for a rig with friction and rotor inertia: ``x`` (shape (16,)) is ``Parameters.extensions()``.

    The dynamics are :func:`sipfbm.engine.scalar_dynamics.accelerations_ext`; the other arguments and the
    results are :func:`run_lqr`'s. An actuator lag (``x[14]`` > 0) adds the two applied torques to the
    integrator's state (``T_act a' = u - a``, ``a = 0`` at the start); ``TAU`` receives the commands.

    Parameters
    ----------
    z0 : numpy.ndarray, shape (8,)
        Initial state (checked by the caller: no event at it).
    p : numpy.ndarray, shape (18,)
        Parameters, :meth:`sipfbm.Parameters.as_array` (SI units).
    branch : {1, -1}
        Assembly branch.
    K : numpy.ndarray, shape (2, 8)
        State-feedback gain.
    z_eq : numpy.ndarray, shape (8,)
        Operating point of the feedback.
    tau_limit : numpy.ndarray, shape (2,)
        Torque saturation, N m.
    edges : numpy.ndarray, shape (n_pieces + 1,)
        The run's start, the knock edges, its end, s.
    forces : numpy.ndarray, shape (n_pieces, 3)
        The force on the pendulum during each piece, N.
    arm : float
        Where it acts along the pendulum's axis, m.
    t_grid : numpy.ndarray, shape (n,)
        Output times, s.
    fall_limit : float
        Tilt limit, rad.
    singularity_limit : float
        Smallest ``|sin(psi2 - psi1)|``.
    rtol, atol : float
        Tolerances of the local error.
    max_evals : int
        Budget of right-hand-side evaluations.
    T : numpy.ndarray, shape (n + 1,)
        Receives the output times.
    Z : numpy.ndarray, shape (n + 1, 8)
        Receives the states.
    TAU : numpy.ndarray, shape (n + 1, 2)
        Receives the controller's torque, N m.
    x : numpy.ndarray, shape (16,)
        The extensions, :meth:`sipfbm.Parameters.extensions`.

    Returns
    -------
    rows, code, nevals : int
        As :func:`run_lqr`.
    """
    return _run(z0, p, branch, K, z_eq, tau_limit, edges, forces, arm, t_grid, fall_limit, singularity_limit,
                rtol, atol, max_evals, T, Z, TAU, extensions_tuple(x))


@_jit
def _run(z0, p, branch, K, z_eq, tau_limit, edges, forces, arm, t_grid, fall_limit, singularity_limit,
         rtol, atol, max_evals, T, Z, TAU, x):
    """The body of :func:`run_lqr` and :func:`run_lqr_ext`.

    The integrator's state is the 8-dim state, and behind an actuator lag also the two applied
    torques (zero at the start, as on the sampled path).
    """
    n = 10 if _lag_of(x) > 0.0 else 8
    y, ys, ynew, yd, beta = np.zeros(n), np.empty(n), np.empty(n), np.empty(n), np.empty(2)
    y[:8] = z0
    k, rc = np.zeros((7, n)), np.zeros((5, n))
    out = (T, Z, TAU)
    opts = (rtol, atol, max_evals, fall_limit, singularity_limit)
    m0 = (p, branch, K, z_eq, tau_limit, (0.0, 0.0, 0.0, arm), x)
    rows = _record(t_grid[0], y, out, 0, m0)
    t, h, gi, nevals, facold = edges[0], 0.0, 1, 0, 1e-4
    for piece in range(edges.shape[0] - 1):
        m = (p, branch, K, z_eq, tau_limit, (forces[piece, 0], forces[piece, 1], forces[piece, 2], arm), x)
        st = _rhs(y, k[0], m)
        nevals += 1
        if st != _OK:
            return rows, st, nevals
        if piece == 0:
            h = _initial_step(y, k, ys, edges[-1] - edges[0], rtol, atol, m)
            nevals += 1
        code, t, h, gi, rows, nevals, facold = _piece(edges[piece + 1], t, y, h, k, ys, ynew, rc, yd, beta,
                                                      t_grid, gi, out, rows, nevals, facold, m, opts)
        if code != _OK:
            return rows, code, nevals
    return rows, _OK, nevals
