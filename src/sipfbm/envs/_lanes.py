"""Lanes with a rig of their own and knocks: the native vector env's physics when its copies differ.

:func:`sipfbm._lockstep.step_lanes` advances every lane with one parameter
vector and no external force; a vector env with domain randomization gives
each copy its own :class:`~sipfbm.params.Parameters`, and knocks push some
copies. :func:`step_lanes_p` is the same RK4 in blocks of :data:`LANES` lanes
with the parameters of each lane in the block's work array, and with the knock
force of each substep applied, as the generalized force ``J^T F`` of the point
``arm`` along the pendulum, to the lanes marked ``pushed``.

The dynamics of one lane are :func:`sipfbm._scalar_dynamics.accelerations`, the
one scalar implementation that every compiled path inlines (push included), so
the lanes agree with :func:`sipfbm._kernels.dynamics_rows` to round-off.
The statuses are those of :func:`~sipfbm._lockstep.step_lanes`: the first
failure of a lane is kept and the lane keeps the state before the step that failed.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .. import _jitcache
from .._scalar_dynamics import accelerations
from ..stops import StopCode

#: Lanes per block.
LANES = 32
_Z, _K, _ACC, _TAU, _ST, _P, _ARM, _PUSH = 0, 8, 16, 24, 26, 27, 45, 46
#: Rows of a block's work array: state, stage derivative, accumulator, torque, status, 18 parameters, arm, pushed.
ROWS = 47

_OK = float(StopCode.OK)
_NONFINITE = float(StopCode.NONFINITE)
_RK_C = (0.0, 0.5, 0.5, 1.0)
_RK_W = (1.0 / 6.0, 2.0 / 6.0, 2.0 / 6.0, 1.0 / 6.0)

_inl = numba.njit(inline="always", error_model="numpy", cache=False)
_jit = _jitcache.njit(nogil=True, error_model="numpy")
_par = _jitcache.njit(nogil=True, error_model="numpy", parallel=True)


@_inl
def _lane_params(wk, l):
    """The 18 parameters of lane ``l`` (rows 27-44) as a tuple."""
    r = _P
    return (wk[r, l], wk[r + 1, l], wk[r + 2, l], wk[r + 3, l], wk[r + 4, l], wk[r + 5, l], wk[r + 6, l],
            wk[r + 7, l], wk[r + 8, l], wk[r + 9, l], wk[r + 10, l], wk[r + 11, l], wk[r + 12, l],
            wk[r + 13, l], wk[r + 14, l], wk[r + 15, l], wk[r + 16, l], wk[r + 17, l])


@_inl
def _store(wk, l, st, z4, z5, z6, z7, x0, x1, x2, x3, wt):
    """Lane ``l``'s stage result: the first failure into row 26, k = (rates, accelerations), acc += wt k."""
    old = wk[_ST, l]
    wk[_ST, l] = st if old == _OK else old
    wk[_K, l] = z4
    wk[_K + 1, l] = z5
    wk[_K + 2, l] = z6
    wk[_K + 3, l] = z7
    wk[_K + 4, l] = x0
    wk[_K + 5, l] = x1
    wk[_K + 6, l] = x2
    wk[_K + 7, l] = x3
    for i in range(8):
        wk[_ACC + i, l] += wt * wk[_K + i, l]


@_inl
def _stage_free(wk, nl, branch, cs, wt):
    """One RK4 stage of lanes ``[0, nl)`` without force (branch-free over lanes, as ``_lockstep``'s)."""
    for l in range(nl):
        z0 = wk[0, l] + cs * wk[_K, l]
        z1 = wk[1, l] + cs * wk[_K + 1, l]
        z2 = wk[2, l] + cs * wk[_K + 2, l]
        z3 = wk[3, l] + cs * wk[_K + 3, l]
        z4 = wk[4, l] + cs * wk[_K + 4, l]
        z5 = wk[5, l] + cs * wk[_K + 5, l]
        z6 = wk[6, l] + cs * wk[_K + 6, l]
        z7 = wk[7, l] + cs * wk[_K + 7, l]
        t0 = wk[_TAU, l]
        t1 = wk[_TAU + 1, l]
        fin = math.isfinite(0.0 * z0 + 0.0 * z1 + 0.0 * z2 + 0.0 * z3 + 0.0 * z4 + 0.0 * z5 + 0.0 * z6
                            + 0.0 * z7 + 0.0 * t0 + 0.0 * t1)
        # A literal zero force: the push's branch folds away.
        x0, x1, x2, x3, st = accelerations(z0, z1, z2, z3, z4, z5, z6, z7, t0, t1, 0.0, 0.0, 0.0, 0.0,
                                           _lane_params(wk, l), branch)
        st = st if fin else _NONFINITE
        _store(wk, l, st, z4, z5, z6, z7, x0, x1, x2, x3, wt)


@_inl
def _stage_pushed(wk, nl, branch, cs, wt, fx, fy, fz):
    """As :func:`_stage_free`, with the force ``(fx, fy, fz)`` on the lanes marked pushed."""
    for l in range(nl):
        z0 = wk[0, l] + cs * wk[_K, l]
        z1 = wk[1, l] + cs * wk[_K + 1, l]
        z2 = wk[2, l] + cs * wk[_K + 2, l]
        z3 = wk[3, l] + cs * wk[_K + 3, l]
        z4 = wk[4, l] + cs * wk[_K + 4, l]
        z5 = wk[5, l] + cs * wk[_K + 5, l]
        z6 = wk[6, l] + cs * wk[_K + 6, l]
        z7 = wk[7, l] + cs * wk[_K + 7, l]
        t0 = wk[_TAU, l]
        t1 = wk[_TAU + 1, l]
        fin = math.isfinite(0.0 * z0 + 0.0 * z1 + 0.0 * z2 + 0.0 * z3 + 0.0 * z4 + 0.0 * z5 + 0.0 * z6
                            + 0.0 * z7 + 0.0 * t0 + 0.0 * t1)
        on = wk[_PUSH, l]
        x0, x1, x2, x3, st = accelerations(z0, z1, z2, z3, z4, z5, z6, z7, t0, t1, on * fx, on * fy, on * fz,
                                           wk[_ARM, l], _lane_params(wk, l), branch)
        st = st if fin else _NONFINITE
        _store(wk, l, st, z4, z5, z6, z7, x0, x1, x2, x3, wt)


@_jit
def _block(z, tau, P, force, arm, pushed, branch, h, out, status, lo, nl):
    """Rows ``[lo, lo + nl)`` of :func:`step_lanes_p` in one work array (its shape known to the compiler)."""
    wk = np.zeros((ROWS, LANES))
    any_push = False
    for l in range(nl):
        for i in range(8):
            wk[i, l] = z[lo + l, i]
        wk[_TAU, l] = tau[lo + l, 0]
        wk[_TAU + 1, l] = tau[lo + l, 1]
        for i in range(18):
            wk[_P + i, l] = P[lo + l, i]
        wk[_ARM, l] = arm[lo + l]
        wk[_PUSH, l] = 1.0 if pushed[lo + l] else 0.0
        any_push = any_push or pushed[lo + l]
    for sub in range(force.shape[0]):
        f = force[sub]
        push = any_push and (f[0] != 0.0 or f[1] != 0.0 or f[2] != 0.0)
        for l in range(nl):
            for i in range(16):
                wk[_K + i, l] = 0.0
        for stage in range(4):
            if push:
                _stage_pushed(wk, nl, branch, _RK_C[stage] * h, _RK_W[stage], f[0], f[1], f[2])
            else:
                _stage_free(wk, nl, branch, _RK_C[stage] * h, _RK_W[stage])
        for l in range(nl):
            ok = wk[_ST, l] == _OK
            t = 0.0
            for i in range(8):
                wk[i, l] = wk[i, l] + h * wk[_ACC + i, l] if ok else wk[i, l]
                t += 0.0 * wk[i, l]
            wk[_ST, l] = _NONFINITE if (ok and not math.isfinite(t)) else wk[_ST, l]
    for l in range(nl):
        for i in range(8):
            out[lo + l, i] = wk[i, l]
        status[lo + l] = int(wk[_ST, l])


@_par
def step_lanes_p(z, tau, P, force, arm, pushed, branch, h, out, status):
    """Advance each row of ``z`` by ``force.shape[0]`` RK4 steps of ``h`` s under its torque, rig and push.

    Parameters
    ----------
    z : numpy.ndarray, shape (N, 8)
        States, see :mod:`sipfbm.state`.
    tau : numpy.ndarray, shape (N, 2)
        Joint torques held during the steps, N m.
    P : numpy.ndarray, shape (N, 18)
        Each row's parameters, :meth:`sipfbm.Parameters.as_array` (SI units).
    force : numpy.ndarray, shape (nsub, 3)
        The knock force (Fx, Fy, Fz) in Sigma_0 held over each RK4 step, N (one row per step, >= 1 rows).
    arm : numpy.ndarray, shape (N,)
        Each row's point of application, m from the universal joint along the pendulum.
    pushed : numpy.ndarray of bool, shape (N,)
        The rows that feel ``force`` (the others feel none).
    branch : {1, -1}
        Assembly branch.
    h : float
        RK4 step, s.
    out : numpy.ndarray, shape (N, 8)
        Receives the advanced states (may be ``z``); a row whose status is not OK holds
        the state before the step that failed.
    status : numpy.ndarray of int64, shape (N,)
        Receives a ``StopCode`` per row: OK, or the first failure (as
        :func:`sipfbm._lockstep.step_lanes`).
    """
    n = z.shape[0]
    nblocks = (n + LANES - 1) // LANES
    for b in numba.prange(nblocks):
        lo = b * LANES
        _block(z, tau, P, force, arm, pushed, branch, h, out, status, lo, min(LANES, n - lo))
