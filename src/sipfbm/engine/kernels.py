"""Compiled (numba) kernels of the SIP+FBM: forward dynamics, energy, full coordinates.

This module imports numba and JIT-compiles the generated functions of
:mod:`sipfbm.model.numeric_generated`; it is imported lazily, on the first call that needs it,
so that ``import sipfbm`` and ``sipfbm gains`` stay fast. Compiled code is cached
on disk (:func:`sipfbm.engine.jitcache.njit`, whose stamp also covers ``numeric_generated.py``
and ``kinematics.py``): the first run on a machine, and the first after any
change to the compiled chain, pays the compilation once.

Status codes returned by the kernels (translated to exceptions by
:mod:`sipfbm.model.dynamics`): see ``STATUS_*``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sipfbm.model import numeric_generated as gen
from sipfbm.engine import jitcache as _jitcache
from sipfbm.engine.scalar_dynamics import accelerations_call, params_tuple
from sipfbm.model.kinematics import W_COINCIDE, W_MERGED, W_UNREACHABLE, elbow_distance_sq
from sipfbm.core.stops import StopCode

# The kernels' codes are StopCode values, as plain integers inside compiled code.
STATUS_OK = int(StopCode.OK)
STATUS_NONFINITE = int(StopCode.NONFINITE)
STATUS_UNREACHABLE = int(StopCode.UNREACHABLE)
STATUS_SINGULAR = int(StopCode.SINGULAR)
STATUS_NOT_PD = int(StopCode.NOT_PD)

# error_model="numpy": division by zero gives inf/NaN (the checks turn it into a status), as the
# inlined scalar dynamics of sipfbm.engine.scalar_dynamics require.
_jit = _jitcache.njit(nogil=True, error_model="numpy")
# Functions that allocate nothing are compiled without Numba's reference counting (NRT): called
# from compiled code, each would otherwise incref and decref every array it is passed. The pieces
# of dynamics_core are also inlined into it in Numba's IR (``_piece``). Measured on 10,000 states
# (benchmarks/bench_model.py's batch): split into plain compiled calls, dynamics_core took twice
# the time per evaluation; without NRT, 14 % more; inlined and without NRT, the time of the
# single 95-line function it replaced (0.38 us per evaluation), with bit-identical results.
_leaf = _jitcache.njit(nogil=True, _nrt=False, error_model="numpy")
_piece = _jitcache.njit(nogil=True, _nrt=False, inline="always", error_model="numpy")

forward_terms = _leaf(gen.forward_terms)
pendulum_axis_jacobians = _leaf(gen.pendulum_axis_jacobians)
projection = _leaf(gen.projection)
energy_terms = _leaf(gen.energy)
constraint = _leaf(gen.constraint)
# The closure rule is sipfbm.model.kinematics's: the same function for w, the same bounds.
_elbow_distance_sq = _leaf(elbow_distance_sq)


@_leaf
def passive_angles(q1, q2, L, branch, out):
    """beta1, beta2 into out[0:2] on ``branch`` (+1/-1: sign of sin(psi2 - psi1)); returns a status.

    Whether the elbows assemble is the closure rule of :mod:`sipfbm.model.kinematics`
    (its module docstring): ``w = |C2 - C1|^2 / L^2`` from
    :func:`sipfbm.model.kinematics.elbow_distance_sq` against ``W_UNREACHABLE``
    (STATUS_UNREACHABLE, also for a NaN), ``W_MERGED`` and ``W_COINCIDE``
    (STATUS_SINGULAR: links 2 and 3 stretched collinear at ``|C2 - C1| = 2 L``
    within ``REACH_TOL``, or the elbows closer than ``COINCIDE_TOL * L``, where
    the tip is ill-conditioned), so that
    :func:`sipfbm.model.kinematics.passive_angles` gives the same status; the
    property test ``tests/test_closure_rule.py`` pins them together.

    Each relative angle is the atan2 of the cross and dot products of the unit
    vectors of its two links, so it lands in (-pi, pi] without wrapping. The
    angles do not depend on ``L`` (all four links have that length); ``L`` is
    accepted for the callers' uniform signature.

    Parameters
    ----------
    q1, q2 : float
        Actuated angles, rad.
    L : float
        Link length, m (unused, see above).
    branch : {1, -1}
        Assembly branch, as in :func:`sipfbm.model.kinematics.direct`.
    out : numpy.ndarray, shape (2,)
        Receives ``beta1, beta2``, rad, when the status is STATUS_OK.

    Returns
    -------
    int
        STATUS_OK, STATUS_UNREACHABLE or STATUS_SINGULAR.
    """
    c1 = math.cos(q1)
    s1 = math.sin(q1)
    c2 = math.cos(q2)
    s2 = math.sin(q2)
    w = _elbow_distance_sq(c1, s1, c2, s2)
    if not (w <= W_UNREACHABLE):
        return STATUS_UNREACHABLE
    if w >= W_MERGED or w < W_COINCIDE:
        return STATUS_SINGULAR
    # (C2 - C1) / L, the half-chord h / L, and the tip's offset along the normal.
    dx = 2.0 + c2 - c1
    dy = s2 - s1
    k = branch * math.sqrt(1.0 - 0.25 * w) / math.sqrt(w)
    # Link 2 vector (tip - C1) and link 3 vector (tip - C2), each of length 1 (in units of L).
    u1x = 0.5 * dx - k * dy
    u1y = 0.5 * dy + k * dx
    u2x = u1x - dx
    u2y = u1y - dy
    out[0] = math.atan2(c1 * u1y - s1 * u1x, c1 * u1x + s1 * u1y)
    out[1] = math.atan2(c2 * u2y - s2 * u2x, c2 * u2x + s2 * u2y)
    return STATUS_OK


@_piece
def _finite_sum(x, n):
    """``0.0`` when ``x[:n]`` is all finite, NaN otherwise (``0 * inf`` and ``0 * NaN`` are NaN)."""
    t = 0.0
    for i in range(n):
        t += 0.0 * x[i]
    return t


@_jit
def full_coordinates_one(z, p, branch, rho, rhod, R):
    """rho, rhod (and R) from the state z; returns a status.

    Parameters
    ----------
    z : numpy.ndarray, shape (8,)
        State, see :mod:`sipfbm.core.state`.
    p : numpy.ndarray, shape (18,)
        Parameters, :meth:`sipfbm.Parameters.as_array` (SI units).
    branch : {1, -1}
        Assembly branch, as in :func:`sipfbm.model.kinematics.direct`.
    rho : numpy.ndarray, shape (6,)
        Receives ``[q1, beta1, phi, theta, q2, beta2]``, rad.
    rhod : numpy.ndarray, shape (6,)
        Receives their rates ``R qd``, rad/s.
    R : numpy.ndarray, shape (6, 4)
        Receives the projection matrix ``R(rho)``.

    Returns
    -------
    int
        STATUS_OK; STATUS_NONFINITE for a non-finite ``z`` or rates ``R qd``
        that overflow; else the status of :func:`passive_angles`.
    """
    if not math.isfinite(_finite_sum(z, 8)):
        return STATUS_NONFINITE
    status = passive_angles(z[0], z[3], p[0], branch, rho[1:6:4])  # beta1, beta2 into rho[1], rho[5]
    if status != STATUS_OK:
        return status
    rho[0] = z[0]
    rho[2] = z[1]
    rho[3] = z[2]
    rho[4] = z[3]
    projection(rho, p, R)
    for i in range(6):
        s = 0.0
        for j in range(4):
            s += R[i, j] * z[4 + j]
        rhod[i] = s
    if not math.isfinite(_finite_sum(rhod, 6)):
        return STATUS_NONFINITE
    return STATUS_OK


#: RK4 stage coefficients: stage s evaluates f at z + _RK_C[s] h k_{s-1}; weights _RK_W.
_RK_C = (0.0, 0.5, 0.5, 1.0)
_RK_W = (1.0 / 6.0, 2.0 / 6.0, 2.0 / 6.0, 1.0 / 6.0)
_OKF = float(STATUS_OK)
_NONFINITEF = float(STATUS_NONFINITE)


@_jit
def new_work():
    """The scratch of :func:`dynamics_rows`: none any more (kept for its callers); an empty tuple.

    Returns
    -------
    tuple
        ``()``.
    """
    return ()


@_jit
def dynamics_rows(z, tau, force, arm, p, branch, h, nsub, out, status, work):
    """Forward dynamics row by row, evaluated (``nsub == 0``) or integrated (``nsub >= 1``).

    Parameters
    ----------
    z : numpy.ndarray, shape (N, 8)
        States, see :mod:`sipfbm.core.state`.
    tau : numpy.ndarray, shape (N, 2)
        Joint torques, N m.
    force : numpy.ndarray, shape (N, 3)
        A force in Sigma_0, N, applied at the point ``arm`` along the pendulum's axis.
    arm : float
        Distance of that point from the pendulum's base, m.
    p : numpy.ndarray, shape (18,)
        Parameters, :meth:`sipfbm.Parameters.as_array` (SI units).
    branch : {1, -1}
        Assembly branch, as in :func:`sipfbm.model.kinematics.direct`.
    h : float
        RK4 step, s (unused when ``nsub == 0``).
    nsub : int
        With ``nsub == 0``, ``out[n] = f(z[n], tau[n], force[n])``; with
        ``nsub >= 1``, ``out[n]`` is ``z[n]`` advanced by ``nsub`` classic RK4
        steps of ``h`` s with tau and force held.
    out : numpy.ndarray, shape (N, 8)
        Receives the results, in the rows whose status is STATUS_OK (the
        others are left as they were).
    status : numpy.ndarray of int64, shape (N,)
        Receives a status per row, see ``STATUS_*``: STATUS_NONFINITE for a
        non-finite input and also for a result (or an RK4 stage) that
        overflows to inf or NaN from finite inputs, so that no OK row holds a
        non-finite number.
    work : tuple
        From :func:`new_work` (unused: the kernel needs no scratch arrays).
    """
    dynamics_core(z, tau, force, arm, p, branch, h, nsub, out, status)


@_piece
def _f(y, t0, t1, fx, fy, fz, arm, p, branch):
    """``(zdot, status)`` at the 8-tuple ``y`` (any values), the status a float; NONFINITE for a non-finite y."""
    fin = math.isfinite(0.0 * y[0] + 0.0 * y[1] + 0.0 * y[2] + 0.0 * y[3] + 0.0 * y[4] + 0.0 * y[5]
                        + 0.0 * y[6] + 0.0 * y[7])
    a0, a1, a2, a3, st = accelerations_call(y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7], t0, t1, fx, fy,
                                            fz, arm, p, branch)
    return (y[4], y[5], y[6], y[7], a0, a1, a2, a3), (st if fin else _NONFINITEF)


@_piece
def _axpy(y, c, k):
    """``y + c k`` of two 8-tuples."""
    return (y[0] + c * k[0], y[1] + c * k[1], y[2] + c * k[2], y[3] + c * k[3],
            y[4] + c * k[4], y[5] + c * k[5], y[6] + c * k[6], y[7] + c * k[7])


@_piece
def _rk4(y, h, t0, t1, fx, fy, fz, arm, p, branch):
    """One classic RK4 step of ``h`` s from the finite 8-tuple y: ``(ynew, status)`` (the first failure)."""
    k, st = _f(y, t0, t1, fx, fy, fz, arm, p, branch)
    acc = _axpy((0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), _RK_W[0], k)
    for stage in range(1, 4):
        if st != _OKF:
            break
        k, st = _f(_axpy(y, _RK_C[stage] * h, k), t0, t1, fx, fy, fz, arm, p, branch)
        acc = _axpy(acc, _RK_W[stage], k)
    ynew = _axpy(y, h, acc)
    if st == _OKF:
        st = _OKF if math.isfinite(0.0 * ynew[0] + 0.0 * ynew[1] + 0.0 * ynew[2] + 0.0 * ynew[3] + 0.0 * ynew[4]
                                   + 0.0 * ynew[5] + 0.0 * ynew[6] + 0.0 * ynew[7]) else _NONFINITEF
    return ynew, st


@_leaf
def dynamics_core(z, tau, force, arm, p, branch, h, nsub, out, status):
    """The body of :func:`dynamics_rows` (the same arguments but ``work``).

    Parameters
    ----------
    z, tau, force, arm, p, branch, h, nsub, out, status :
        As in :func:`dynamics_rows`.

    Notes
    -----
    Per row: the inputs are checked; each stage of each of the ``nsub`` RK4
    steps (or the one evaluation) is :func:`sipfbm.engine.scalar_dynamics.accelerations`
    (one compiled call): on scalars, no scratch arrays, no allocation (compiled
    without NRT). A non-finite stage, derivative or step is STATUS_NONFINITE.
    """
    p = params_tuple(p)
    for n in range(z.shape[0]):
        t0 = tau[n, 0]
        t1 = tau[n, 1]
        fx = force[n, 0]
        fy = force[n, 1]
        fz = force[n, 2]
        y = (z[n, 0], z[n, 1], z[n, 2], z[n, 3], z[n, 4], z[n, 5], z[n, 6], z[n, 7])
        fin = math.isfinite(0.0 * t0 + 0.0 * t1 + 0.0 * fx + 0.0 * fy + 0.0 * fz)
        st = _OKF if fin else _NONFINITEF
        if nsub == 0:
            k, sk = _f(y, t0, t1, fx, fy, fz, arm, p, branch)
            st = sk if st == _OKF else st
            y = k
        for _ in range(nsub):
            if st != _OKF:
                break
            y, st = _rk4(y, h, t0, t1, fx, fy, fz, arm, p, branch)
        status[n] = int(st)
        if st == _OKF:
            for i in range(8):
                out[n, i] = y[i]


@_jit
def forward_dynamics_batch(z, tau, p, branch, out, status):
    """zdot = [qd, Mbar^-1 (taubar - Cbar qd - gbar)] for (N, 8) states and (N, 2) torques.

    Parameters
    ----------
    z : numpy.ndarray, shape (N, 8)
        States, see :mod:`sipfbm.core.state`.
    tau : numpy.ndarray, shape (N, 2)
        Joint torques, N m.
    p : numpy.ndarray, shape (18,)
        Parameters, :meth:`sipfbm.Parameters.as_array` (SI units).
    branch : {1, -1}
        Assembly branch.
    out : numpy.ndarray, shape (N, 8)
        Receives ``[qd, qdd]``, rad/s and rad/s^2, in the rows whose status is STATUS_OK.
    status : numpy.ndarray of int64, shape (N,)
        Receives a status per row, as :func:`dynamics_rows`.
    """
    p = params_tuple(p)
    for n in range(z.shape[0]):
        y = (z[n, 0], z[n, 1], z[n, 2], z[n, 3], z[n, 4], z[n, 5], z[n, 6], z[n, 7])
        t0 = tau[n, 0]
        t1 = tau[n, 1]
        k, st = _f(y, t0, t1, 0.0, 0.0, 0.0, 0.0, p, branch)
        st = st if math.isfinite(0.0 * t0 + 0.0 * t1) else _NONFINITEF
        status[n] = int(st)
        if st == _OKF:
            for i in range(8):
                out[n, i] = k[i]


@_jitcache.njit(_nrt=False, error_model="numpy")
def forward_one(p, branch, z, tau, out):
    """zdot of one state into ``out``; returns the status.

    The single-state entry point of :meth:`sipfbm.SIPFBM.forward_dynamics` and
    the row of :func:`forward_dynamics_batch`: the arithmetic of
    :func:`dynamics_rows` (``nsub == 0``, no force), so results are
    bit-identical to a batch row, with no allocation.

    The model's arguments come first, so that ``functools.partial(entry, p, branch)``
    is the model's own evaluator.

    Parameters
    ----------
    p : numpy.ndarray, shape (18,)
        Parameters, :meth:`sipfbm.Parameters.as_array` (SI units).
    branch : {1, -1}
        Assembly branch.
    z : numpy.ndarray, shape (8,)
        State, see :mod:`sipfbm.core.state` (any values: non-finite ones give STATUS_NONFINITE).
    tau : numpy.ndarray, shape (2,)
        Joint torques, N m.
    out : numpy.ndarray, shape (8,)
        Receives ``[qd, qdd]`` when the status is STATUS_OK (else left as it was).

    Returns
    -------
    int
        STATUS_OK or the status of :func:`dynamics_rows`.
    """
    y = (z[0], z[1], z[2], z[3], z[4], z[5], z[6], z[7])
    t0 = tau[0]
    t1 = tau[1]
    k, st = _f(y, t0, t1, 0.0, 0.0, 0.0, 0.0, params_tuple(p), branch)
    st = st if math.isfinite(0.0 * t0 + 0.0 * t1) else _NONFINITEF
    if st == _OKF:
        for i in range(8):
            out[i] = k[i]
    return int(st)


def forward_one_entry():
    """:func:`forward_one` compiled for C-contiguous float64 vectors, as a callable without type dispatch.

    Returns
    -------
    callable
        ``entry(p, branch, z, tau, out) -> int`` (numba's compiled
        entry point, ``Dispatcher.compile``); the caller must pass exactly
        C-contiguous float64 arrays of the documented shapes (``z`` and ``tau``
        may be read-only: they are only read) and an int ``branch``: no checks
        are made (:meth:`sipfbm.SIPFBM.forward_dynamics` does them).
    """
    ro = numba.types.Array(numba.float64, 1, "C", readonly=True)
    rw = numba.types.Array(numba.float64, 1, "C")
    return forward_one.compile((ro, numba.int64, ro, ro, rw))


@_jit
def observables_batch(z, p, branch, rr, energy, closure, base, status):
    """Full coordinates, energy, loop-closure residual and base position of (N, 8) states, in one pass.

    Rows whose status is not STATUS_OK are NaN in every output.

    Parameters
    ----------
    z : numpy.ndarray, shape (N, 8)
        States, see :mod:`sipfbm.core.state`.
    p : numpy.ndarray, shape (18,)
        Parameters, :meth:`sipfbm.Parameters.as_array` (SI units).
    branch : {1, -1}
        Assembly branch.
    rr : numpy.ndarray, shape (N, 12)
        Receives ``[rho, rhod]``, rad and rad/s.
    energy : numpy.ndarray, shape (N,)
        Receives the total energy K + U, J.
    closure : numpy.ndarray, shape (N,)
        Receives the loop-closure residual ``max|gamma(rho)|``, m.
    base : numpy.ndarray, shape (N, 2)
        Receives the base position (xb, yb), m.
    status : numpy.ndarray of int64, shape (N,)
        Receives a status per row: that of :func:`full_coordinates_one`, or
        STATUS_NONFINITE when the energy overflows (huge rates).
    """
    rho = np.empty(6)
    rhod = np.empty(6)
    R = np.empty((6, 4))
    e = np.empty(2)
    gam = np.empty(2)
    L = p[0]
    for n in range(z.shape[0]):
        st = full_coordinates_one(z[n], p, branch, rho, rhod, R)
        if st == STATUS_OK:
            energy_terms(rho, rhod, p, e)
            if not math.isfinite(e[0] + e[1]):
                st = STATUS_NONFINITE
        status[n] = st
        # Element loops, not slice assignments (which would compile Numba's shape-error formatting).
        if st != STATUS_OK:
            for i in range(12):
                rr[n, i] = np.nan
            energy[n] = np.nan
            closure[n] = np.nan
            base[n, 0] = np.nan
            base[n, 1] = np.nan
            continue
        for i in range(6):
            rr[n, i] = rho[i]
            rr[n, 6 + i] = rhod[i]
        energy[n] = e[0] + e[1]
        constraint(rho, p, gam)
        closure[n] = max(abs(gam[0]), abs(gam[1]))
        base[n, 0] = L * (math.cos(rho[0]) + math.cos(rho[0] + rho[1]))
        base[n, 1] = L * (math.sin(rho[0]) + math.sin(rho[0] + rho[1]))
