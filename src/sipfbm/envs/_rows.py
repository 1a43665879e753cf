"""Compiled per-row helpers shared by the single and the vectorised environment: one rule for both.

The sensor sample is :func:`sipfbm._sensing.measure` and the events are
:func:`sipfbm._events.check_events`, applied to each row.
"""

from __future__ import annotations

import numpy as np

from .. import _jitcache
from .._events import check_events
from .._sensing import measure
from ..stops import StopCode

_jit = _jitcache.njit(nogil=True)
_OK = int(StopCode.OK)
_UNREACHABLE = int(StopCode.UNREACHABLE)


@_jit
def stop_rows(z, status, P, branch, fall_limit, singularity_limit, q_bound, codes):
    """Why each row's episode ends (``StopCode``, OK: it goes on).

    The physics status of the step if it failed, else the events of the state
    reached (fell, near a singularity, cannot assemble), else UNREACHABLE when
    ``|q1|`` or ``|q2|`` reaches ``q_bound`` (the workspace of the observation).

    Parameters
    ----------
    z : numpy.ndarray, shape (N, 8)
        States after the step.
    status : numpy.ndarray of int64, shape (N,)
        Status of the physics step of each row.
    P : numpy.ndarray, shape (N, 18)
        Each row's ``Parameters.as_array()`` (a broadcast view of one rig will do).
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
    beta = np.empty(2)
    for n in range(z.shape[0]):
        c = status[n]
        if c == _OK:
            c = check_events(z[n], P[n], branch, fall_limit, singularity_limit, beta)
        if c == _OK and (abs(z[n, 0]) >= q_bound or abs(z[n, 3]) >= q_bound):
            c = _UNREACHABLE
        codes[n] = c


@_jit
def measure_rows(z, steps, noise, filtered, alpha, dt, first, y_prev, v, y):
    """:func:`sipfbm._sensing.measure` on each row.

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
        measure(z[n], steps, noise[n], filtered, alpha, dt, first[n], y_prev[n], v[n], y[n])


@_jit
def reward_rows(z, tau, z_eq, Q, G, cost_ref, out):
    """The reward of :mod:`sipfbm.envs.config` of each row: ``1 - min(c / cost_ref, 1)``, 0 for a non-finite c.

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
    e = np.empty(8)
    for n in range(z.shape[0]):
        for i in range(8):
            e[i] = z[n, i] - z_eq[i]
        c = 0.0
        for i in range(8):
            for j in range(8):
                c += e[i] * Q[i, j] * e[j]
        for i in range(2):
            for j in range(2):
                c += tau[n, i] * G[i, j] * tau[n, j]
        r = 1.0 - min(c / cost_ref, 1.0)
        out[n] = r if c == c else 0.0
