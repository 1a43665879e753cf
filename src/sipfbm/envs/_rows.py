"""Per-row rules shared by the single and the vectorised environment: one rule for both.

The rules are inline functions on scalars and rows (:func:`stop_code`,
:func:`reward_of`, :func:`row_measure`), compiled into the row kernels of the
single environment here (:func:`stop_rows`, :func:`reward_rows`,
:func:`measure_rows`) and into the vector env's one compiled step
(:func:`sipfbm.envs._lanes.step_envs`):

* the stop code is the rule of :func:`sipfbm.engine.events.check_events` written as
  :mod:`sipfbm.engine.lockstep`'s lanes write it (sines of the link angles from
  :func:`sipfbm.engine.sincos.sincos` and the links' unit vectors, no ``atan2``): the
  same codes, in the same order, up to round-off at a limit's edge
  (``tests/envs/test_rows.py`` pins the two);
* the sensor sample is :func:`sipfbm.engine.sensing.measure` itself (its Python source
  compiled inline), then clipped to the observation's bounds;
* the reward is the one of :mod:`sipfbm.envs.config`.
"""

from __future__ import annotations

from pathlib import Path

import numba

from sipfbm.engine import jitcache as _jitcache
from sipfbm.engine.scalar_dynamics import links, sincos
from sipfbm.engine.sensing import measure
from sipfbm.core.stops import StopCode

#: The files the env kernels are compiled from: the package's kernel sources and the envs' own two.
SOURCES = tuple(Path(_jitcache.__file__).resolve().parent.parent / name for name in _jitcache.KERNEL_SOURCES) + (
    Path(__file__).resolve().parent / "_rows.py", Path(__file__).resolve().parent / "_lanes.py")

_inl = numba.njit(inline="always", error_model="numpy", cache=False)
_jit = _jitcache.njit(sources=SOURCES, nogil=True, error_model="numpy")

_OK = float(StopCode.OK)
_FELL = float(StopCode.FELL)
_NEAR_SINGULAR = float(StopCode.NEAR_SINGULAR)
_UNREACHABLE = float(StopCode.UNREACHABLE)

#: :func:`sipfbm.engine.sensing.measure` inlined (the same source, so the same arithmetic).
_measure = _inl(measure.py_func)


@_inl
def stop_code(q1, phi, th, q2, status, branch, fall_limit, singularity_limit, q_bound):
    """Why an episode ends after a step (a ``StopCode`` as a float; OK: it goes on), branch-free.

    The physics status of the step if it failed; else FELL past the tilt limit; else
    the five-bar's closure status (UNREACHABLE, SINGULAR) or NEAR_SINGULAR within
    ``singularity_limit`` of a parallel singularity (``|sin(psi2 - psi1)|``, the cross
    product of the links' unit vectors); else UNREACHABLE when ``|q1|`` or ``|q2|``
    reaches ``q_bound`` (the workspace of the observation).

    Parameters
    ----------
    q1, phi, th, q2 : float
        The angles after the step, rad.
    status : float
        The physics status of the step (a ``StopCode`` value).
    branch : int
        Assembly branch, +1 or -1.
    fall_limit : float
        Largest |phi|, |theta|, rad.
    singularity_limit : float
        Smallest |sin(psi2 - psi1)|.
    q_bound : float
        Bound on |q1|, |q2|, rad.
    """
    s1, c1 = sincos(q1)
    s2, c2 = sincos(q2)
    u1x, u1y, u2x, u2y, ev = links(s1, c1, s2, c2, branch)
    ev = _NEAR_SINGULAR if (ev == _OK and abs(u1x * u2y - u1y * u2x) < singularity_limit) else ev
    ev = _FELL if (abs(phi) > fall_limit or abs(th) > fall_limit) else ev
    ev = _UNREACHABLE if (ev == _OK and (abs(q1) >= q_bound or abs(q2) >= q_bound)) else ev
    return ev if status == _OK else status


@_inl
def reward_of(e0, e1, e2, e3, e4, e5, e6, e7, t0, t1, Q, G, cost_ref):
    """The reward of :mod:`sipfbm.envs.config`: ``1 - min(c / cost_ref, 1)``, ``c = e'Qe + tau'G tau``; 0 for a NaN c.

    Parameters
    ----------
    e0, e1, e2, e3, e4, e5, e6, e7 : float
        The state after the step minus the equilibrium, rad and rad/s.
    t0, t1 : float
        The applied torques, N m.
    Q : numpy.ndarray, shape (8, 8)
        State weight.
    G : numpy.ndarray, shape (2, 2)
        Input weight.
    cost_ref : float
        The cost of a zero reward.
    """
    e = (e0, e1, e2, e3, e4, e5, e6, e7)
    t = (t0, t1)
    c = 0.0
    for i in range(8):
        for j in range(8):
            c += e[i] * Q[i, j] * e[j]
    for i in range(2):
        for j in range(2):
            c += t[i] * G[i, j] * t[j]
    r = 1.0 - min(c / cost_ref, 1.0)
    return r if c == c else 0.0


@_inl
def row_measure(z, n, steps, noise, filtered, alpha, dt, first, y_prev, v, y, low, high, obs):
    """:func:`sipfbm.engine.sensing.measure` of row ``n`` into ``y[n]``, clipped to ``[low, high]`` into ``obs[n]``.

    Parameters
    ----------
    z : numpy.ndarray, shape (N, 8)
        True states.
    n : int
        The row.
    steps : numpy.ndarray, shape (4,)
        Quantization steps, rad.
    noise : numpy.ndarray, shape (N, 4)
        Angle noise of each row, rad.
    filtered : bool
        Filtered-difference rates.
    alpha : float
        Filter gain.
    dt : float
        Sampling period, s.
    first : bool
        The first sample of an episode.
    y_prev, v : numpy.ndarray, shape (N, 4)
        The filter's memory of each row (updated in place).
    y : numpy.ndarray, shape (N, 8)
        Receives the measurement (float64).
    low, high : numpy.ndarray, shape (8,)
        Bounds of the observation.
    obs : numpy.ndarray, shape (N, 8)
        Receives the clipped measurement (float32 here; as ``numpy.clip`` then a cast).
    """
    _measure(z[n], steps, noise[n], filtered, alpha, dt, first, y_prev[n], v[n], y[n])
    for i in range(8):
        obs[n, i] = min(max(y[n, i], low[i]), high[i])


@_jit
def stop_rows(z, status, P, branch, fall_limit, singularity_limit, q_bound, codes):
    """:func:`stop_code` of each row.

    Parameters
    ----------
    z : numpy.ndarray, shape (N, 8)
        States after the step.
    status : numpy.ndarray of int64, shape (N,)
        Status of the physics step of each row.
    P : numpy.ndarray, shape (N, 18)
        Each row's ``Parameters.as_array()`` (unused: the closure rule needs no length; kept for the callers).
    branch : int
        Assembly branch.
    fall_limit : float
        Largest |phi|, |theta|, rad.
    singularity_limit : float
        Smallest |sin(psi2 - psi1)|.
    q_bound : float
        Bound on |q1|, |q2|, rad.
    codes : numpy.ndarray of int64, shape (N,)
        Output.
    """
    for n in range(z.shape[0]):
        codes[n] = int(stop_code(z[n, 0], z[n, 1], z[n, 2], z[n, 3], float(status[n]), branch, fall_limit,
                                 singularity_limit, q_bound))


@_jit
def measure_rows(z, steps, noise, filtered, alpha, dt, first, y_prev, v, y):
    """:func:`sipfbm.engine.sensing.measure` on each row.

    Parameters
    ----------
    z : numpy.ndarray, shape (N, 8)
        True states.
    steps : numpy.ndarray, shape (4,)
        Quantization steps, rad.
    noise : numpy.ndarray, shape (N, 4)
        Angle noise of each row, rad.
    filtered : bool
        Filtered-difference rates.
    alpha : float
        Filter gain.
    dt : float
        Sampling period, s.
    first : numpy.ndarray of bool, shape (N,)
        Rows whose sample is the first of an episode.
    y_prev, v : numpy.ndarray, shape (N, 4)
        The filter's memory of each row (updated in place).
    y : numpy.ndarray, shape (N, 8)
        Output.
    """
    for n in range(z.shape[0]):
        _measure(z[n], steps, noise[n], filtered, alpha, dt, first[n], y_prev[n], v[n], y[n])


@_jit
def reward_rows(z, tau, z_eq, Q, G, cost_ref, out):
    """:func:`reward_of` of each row.

    Parameters
    ----------
    z : numpy.ndarray, shape (N, 8)
        States after the step.
    tau : numpy.ndarray, shape (N, 2)
        Applied torques, N m.
    z_eq : numpy.ndarray, shape (8,)
        The equilibrium.
    Q : numpy.ndarray, shape (8, 8)
        State weight.
    G : numpy.ndarray, shape (2, 2)
        Input weight.
    cost_ref : float
        The cost of a zero reward.
    out : numpy.ndarray, shape (N,)
        Output.
    """
    for n in range(z.shape[0]):
        out[n] = reward_of(z[n, 0] - z_eq[0], z[n, 1] - z_eq[1], z[n, 2] - z_eq[2], z[n, 3] - z_eq[3],
                           z[n, 4] - z_eq[4], z[n, 5] - z_eq[5], z[n, 6] - z_eq[6], z[n, 7] - z_eq[7],
                           tau[n, 0], tau[n, 1], Q, G, cost_ref)
