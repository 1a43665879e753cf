"""Compiled (numba) kernels of the SIP+FBM: forward dynamics, energy, full coordinates.

This module imports numba and JIT-compiles the generated functions of
:mod:`sipfbm._generated`; it is imported lazily, on the first call that needs it,
so that ``import sipfbm`` and ``sipfbm gains`` stay fast. Compiled code is cached
on disk (:func:`sipfbm._jitcache.njit`, whose stamp also covers ``_generated.py``
and ``kinematics.py``): the first run on a machine, and the first after any
change to the compiled chain, pays the compilation once.

Status codes returned by the kernels (translated to exceptions by
:mod:`sipfbm.dynamics`): see ``STATUS_*``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from . import _generated as gen
from . import _jitcache
from .kinematics import W_COINCIDE, W_MERGED, W_UNREACHABLE, elbow_distance_sq
from .stops import StopCode

# The kernels' codes are StopCode values, as plain integers inside compiled code.
STATUS_OK = int(StopCode.OK)
STATUS_NONFINITE = int(StopCode.NONFINITE)
STATUS_UNREACHABLE = int(StopCode.UNREACHABLE)
STATUS_SINGULAR = int(StopCode.SINGULAR)
STATUS_NOT_PD = int(StopCode.NOT_PD)

_jit = _jitcache.njit(nogil=True)
# Functions that allocate nothing are compiled without Numba's reference counting (NRT): called
# from compiled code, each would otherwise incref and decref every array it is passed. The pieces
# of dynamics_core are also inlined into it in Numba's IR (``_piece``). Measured on 10,000 states
# (benchmarks/bench_model.py's batch): split into plain compiled calls, dynamics_core took twice
# the time per evaluation; without NRT, 14 % more; inlined and without NRT, the time of the
# single 95-line function it replaced (0.38 us per evaluation), with bit-identical results.
_leaf = _jitcache.njit(nogil=True, _nrt=False)
_piece = _jitcache.njit(nogil=True, _nrt=False, inline="always")

forward_terms = _leaf(gen.forward_terms)
pendulum_axis_jacobians = _leaf(gen.pendulum_axis_jacobians)
projection = _leaf(gen.projection)
energy_terms = _leaf(gen.energy)
constraint = _leaf(gen.constraint)
# The closure rule is sipfbm.kinematics's: the same function for w, the same bounds.
_elbow_distance_sq = _leaf(elbow_distance_sq)


@_leaf
def passive_angles(q1, q2, L, branch, out):
    """beta1, beta2 into out[0:2] on ``branch`` (+1/-1: sign of sin(psi2 - psi1)); returns a status.

    Whether the elbows assemble is the closure rule of :mod:`sipfbm.kinematics`
    (its module docstring): ``w = |C2 - C1|^2 / L^2`` from
    :func:`sipfbm.kinematics.elbow_distance_sq` against ``W_UNREACHABLE``
    (STATUS_UNREACHABLE, also for a NaN), ``W_MERGED`` and ``W_COINCIDE``
    (STATUS_SINGULAR: links 2 and 3 stretched collinear at ``|C2 - C1| = 2 L``
    within ``REACH_TOL``, or the elbows closer than ``COINCIDE_TOL * L``, where
    the tip is ill-conditioned), so that
    :func:`sipfbm.kinematics.passive_angles` gives the same status; the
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
        Assembly branch, as in :func:`sipfbm.kinematics.direct`.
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


@_leaf
def _cholesky_solve_into(A, b, x, Lm, y):
    """Solve A x = b for a small SPD A (Cholesky, scratch Lm and y); returns False if A is not PD."""
    n = A.shape[0]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s -= Lm[j, k] * Lm[j, k]
        if not (s > 0.0):
            return False
        Lm[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            t = A[i, j]
            for k in range(j):
                t -= Lm[i, k] * Lm[j, k]
            Lm[i, j] = t / Lm[j, j]
    for i in range(n):
        t = b[i]
        for k in range(i):
            t -= Lm[i, k] * y[k]
        y[i] = t / Lm[i, i]
    for i in range(n - 1, -1, -1):
        t = y[i]
        for k in range(i + 1, n):
            t -= Lm[k, i] * x[k]
        x[i] = t / Lm[i, i]
    return True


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
        State, see :mod:`sipfbm.state`.
    p : numpy.ndarray, shape (18,)
        Parameters, :meth:`sipfbm.Parameters.as_array` (SI units).
    branch : {1, -1}
        Assembly branch, as in :func:`sipfbm.kinematics.direct`.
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


@_jit
def new_work():
    """Scratch arrays of :func:`dynamics_core`, as a tuple; allocate once, reuse across calls.

    Returns
    -------
    tuple of numpy.ndarray
        ``(M, R, Jb, Jz, Mbar, Lc, beta, rho, rhod, c, g, a, rhs, y, qdd, zc, zs, k, acc)``
        of shapes (6, 6), (6, 4), (3, 6), (3, 6), (4, 4), (4, 4), (2,), five
        (6,), three (4,) and four (8,): the order of :func:`dynamics_core`'s
        scratch arguments.
    """
    return (np.empty((6, 6)), np.empty((6, 4)), np.empty((3, 6)), np.empty((3, 6)), np.empty((4, 4)),
            np.empty((4, 4)), np.empty(2), np.empty(6), np.empty(6), np.empty(6), np.empty(6), np.empty(6),
            np.empty(4), np.empty(4), np.empty(4), np.empty(8), np.empty(8), np.empty(8), np.empty(8))


@_jit
def dynamics_rows(z, tau, force, arm, p, branch, h, nsub, out, status, work):
    """Forward dynamics row by row, evaluated (``nsub == 0``) or integrated (``nsub >= 1``).

    Parameters
    ----------
    z : numpy.ndarray, shape (N, 8)
        States, see :mod:`sipfbm.state`.
    tau : numpy.ndarray, shape (N, 2)
        Joint torques, N m.
    force : numpy.ndarray, shape (N, 3)
        A force in Sigma_0, N, applied at the point ``arm`` along the pendulum's axis.
    arm : float
        Distance of that point from the pendulum's base, m.
    p : numpy.ndarray, shape (18,)
        Parameters, :meth:`sipfbm.Parameters.as_array` (SI units).
    branch : {1, -1}
        Assembly branch, as in :func:`sipfbm.kinematics.direct`.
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
        Scratch arrays from :func:`new_work`.
    """
    M, R, Jb, Jz, Mbar, Lc, beta, rho, rhod, c, g, a, rhs, y, qdd, zc, zs, k, acc = work
    dynamics_core(z, tau, force, arm, p, branch, h, nsub, out, status,
                  M, R, Jb, Jz, Mbar, Lc, beta, rho, rhod, c, g, a, rhs, y, qdd, zc, zs, k, acc)


@_piece
def _coordinates(zs, p, branch, beta, rho, rhod, R):
    """rho, rhod and R at the finite state zs, as :func:`full_coordinates_one` without its checks.

    Written out instead of calling it: the strided ``rho[1:6:4]`` view and the
    checks of the state cost about 12 % of the whole evaluation (measured).
    """
    st = passive_angles(zs[0], zs[3], p[0], branch, beta)
    if st != STATUS_OK:
        return st
    rho[0] = zs[0]
    rho[1] = beta[0]
    rho[2] = zs[1]
    rho[3] = zs[2]
    rho[4] = zs[3]
    rho[5] = beta[1]
    projection(rho, p, R)
    for i in range(6):
        s = 0.0
        for j in range(4):
            s += R[i, j] * zs[4 + j]
        rhod[i] = s
    return STATUS_OK


@_piece
def _generalized_force(rho, rhod, p, t0, t1, fx, fy, fz, pushed, arm, M, c, g, a, Jb, Jz):
    """M, and into g the generalized force in rho: ``tau_rho + J^T F - C rhod - g - M a``.

    ``forward_terms`` gives M, c = C rhod, g and the convective acceleration
    a = Rdot qd in one generated pass; ``J = Jb + arm Jz`` is the Jacobian of
    the point where the force ``(fx, fy, fz)`` acts (only when ``pushed``).
    """
    forward_terms(rho, rhod, p, M, c, g, a)
    for i in range(6):
        s = -g[i] - c[i]
        for j in range(6):
            s -= M[i, j] * a[j]
        g[i] = s
    g[0] += t0
    g[4] += t1
    if pushed:
        pendulum_axis_jacobians(rho, p, Jb, Jz)
        for i in range(6):
            g[i] += ((Jb[0, i] + arm * Jz[0, i]) * fx + (Jb[1, i] + arm * Jz[1, i]) * fy
                     + (Jb[2, i] + arm * Jz[2, i]) * fz)


@_piece
def _reduced_accelerations(M, R, g, Mbar, rhs, qdd, Lc, y, mr0, mr3):
    """qdd from ``Mbar qdd = rhs``, ``Mbar = R^T M R``, ``rhs = R^T g``; False if Mbar is not PD.

    Uses R's structure: its columns are ``e_q1 + J11 e_b1 + J21 e_b2``,
    ``e_phi``, ``e_theta``, ``J12 e_b1 + e_q2 + J22 e_b2``. ``mr0`` and ``mr3``
    (6,) receive columns 0 and 3 of ``M R`` (columns 1, 2 are ``M[:, 2]``, ``M[:, 3]``).
    Numba's ``@`` on these small matrices would call BLAS, which costs more
    than the arithmetic; the products are written out.
    """
    j11 = R[1, 0]
    j21 = R[5, 0]
    j12 = R[1, 3]
    j22 = R[5, 3]
    for i in range(6):
        mr0[i] = M[i, 0] + j11 * M[i, 1] + j21 * M[i, 5]
        mr3[i] = j12 * M[i, 1] + M[i, 4] + j22 * M[i, 5]
    Mbar[0, 0] = mr0[0] + j11 * mr0[1] + j21 * mr0[5]
    Mbar[0, 1] = M[2, 0] + j11 * M[2, 1] + j21 * M[2, 5]
    Mbar[0, 2] = M[3, 0] + j11 * M[3, 1] + j21 * M[3, 5]
    Mbar[0, 3] = mr3[0] + j11 * mr3[1] + j21 * mr3[5]
    Mbar[1, 1] = M[2, 2]
    Mbar[1, 2] = M[2, 3]
    Mbar[1, 3] = mr3[2]
    Mbar[2, 2] = M[3, 3]
    Mbar[2, 3] = mr3[3]
    Mbar[3, 3] = j12 * mr3[1] + mr3[4] + j22 * mr3[5]
    for kk in range(4):
        for mm in range(kk):
            Mbar[kk, mm] = Mbar[mm, kk]
    rhs[0] = g[0] + j11 * g[1] + j21 * g[5]
    rhs[1] = g[2]
    rhs[2] = g[3]
    rhs[3] = j12 * g[1] + g[4] + j22 * g[5]
    return _cholesky_solve_into(Mbar, rhs, qdd, Lc, y)


@_piece
def _row_inputs(z, tau, force, n, zc):
    """Copy the state z[n] into zc; STATUS_NONFINITE if it or the row's tau or force is not finite."""
    t = 0.0
    for i in range(8):
        zc[i] = z[n, i]
        t += 0.0 * zc[i]
    t += 0.0 * tau[n, 0] + 0.0 * tau[n, 1] + 0.0 * force[n, 0] + 0.0 * force[n, 1] + 0.0 * force[n, 2]
    return STATUS_OK if math.isfinite(t) else STATUS_NONFINITE


@_leaf
def dynamics_core(z, tau, force, arm, p, branch, h, nsub, out, status,
                  M, R, Jb, Jz, Mbar, Lc, beta, rho, rhod, c, g, a, rhs, y, qdd, zc, zs, k, acc):
    """The body of :func:`dynamics_rows`, its scratch arrays passed one by one.

    Parameters
    ----------
    z, tau, force, arm, p, branch, h, nsub, out, status :
        As :func:`dynamics_rows`.
    M, R, Jb, Jz, Mbar, Lc, beta, rho, rhod, c, g, a, rhs, y, qdd, zc, zs, k, acc : numpy.ndarray
        The scratch arrays of :func:`new_work`, in its order.

    Notes
    -----
    Per row: the inputs are checked (:func:`_row_inputs`); each stage of each
    of the ``nsub`` RK4 steps (or the one evaluation) is :func:`_coordinates`
    (rho, rhod), :func:`_generalized_force` and :func:`_reduced_accelerations`
    (``Mbar qdd = R^T Q``), inlined. A non-finite stage, derivative or step is
    STATUS_NONFINITE. The scratch arrays are allocated by the caller and passed
    as plain arguments (no reference counting: compiled without NRT), so that
    a loop calling this once per sample pays little per call.
    """
    stages = 4 if nsub > 0 else 1
    reps = nsub if nsub > 0 else 1
    for n in range(z.shape[0]):
        t0 = tau[n, 0]
        t1 = tau[n, 1]
        fx = force[n, 0]
        fy = force[n, 1]
        fz = force[n, 2]
        pushed = fx != 0.0 or fy != 0.0 or fz != 0.0
        st = _row_inputs(z, tau, force, n, zc)
        for rep in range(reps):
            if st != STATUS_OK:
                break
            for i in range(8):
                acc[i] = 0.0
            for stage in range(stages):
                cs = _RK_C[stage] * h
                for i in range(8):
                    zs[i] = zc[i] + cs * k[i] if stage > 0 else zc[i]
                if stage > 0 and not math.isfinite(_finite_sum(zs, 8)):
                    st = STATUS_NONFINITE
                    break
                st = _coordinates(zs, p, branch, beta, rho, rhod, R)
                if st != STATUS_OK:
                    break
                _generalized_force(rho, rhod, p, t0, t1, fx, fy, fz, pushed, arm, M, c, g, a, Jb, Jz)
                if not _reduced_accelerations(M, R, g, Mbar, rhs, qdd, Lc, y, a, c):
                    st = STATUS_NOT_PD
                    break
                for i in range(4):
                    k[i] = zs[4 + i]
                    k[4 + i] = qdd[i]
                if not math.isfinite(_finite_sum(qdd, 4)):
                    st = STATUS_NONFINITE
                    break
                for i in range(8):
                    acc[i] += _RK_W[stage] * k[i]
            if st == STATUS_OK and nsub > 0:
                for i in range(8):
                    zc[i] += h * acc[i]
                if not math.isfinite(_finite_sum(zc, 8)):
                    st = STATUS_NONFINITE
        status[n] = st
        if st == STATUS_OK:
            for i in range(8):
                out[n, i] = zc[i] if nsub > 0 else k[i]


@_jit
def forward_dynamics_batch(z, tau, p, branch, out, status):
    """zdot = [qd, Mbar^-1 (taubar - Cbar qd - gbar)] for (N, 8) states and (N, 2) torques.

    Parameters
    ----------
    z : numpy.ndarray, shape (N, 8)
        States, see :mod:`sipfbm.state`.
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
    dynamics_rows(z, tau, np.zeros((z.shape[0], 3)), 0.0, p, branch, 0.0, 0, out, status, new_work())


#: Length of the flat work area of :func:`forward_one` (one float array per model, carved into views).
WORK_ONE = 208


@_jitcache.njit(_nrt=False)
def forward_one(p, branch, w, z, tau, out):
    """zdot of one state into ``out``, with a preallocated work area; returns the status.

    The single-state entry point of :meth:`sipfbm.SIPFBM.forward_dynamics`: the
    arithmetic of :func:`dynamics_rows` (``nsub == 0``, no force), so results are
    bit-identical to a batch row, without its per-call allocations. It holds the
    GIL (no ``nogil``): the model's work area is shared by its callers.

    The model's arguments come first, so that ``functools.partial(entry, p, branch, w)``
    is the model's own evaluator.

    Parameters
    ----------
    p : numpy.ndarray, shape (18,)
        Parameters, :meth:`sipfbm.Parameters.as_array` (SI units).
    branch : {1, -1}
        Assembly branch.
    w : numpy.ndarray, shape (WORK_ONE,)
        Work area (its contents on entry do not matter); its last entry holds the kernel's status
        (as an int64, viewed).
    z : numpy.ndarray, shape (8,)
        State, see :mod:`sipfbm.state` (any values: non-finite ones give STATUS_NONFINITE).
    tau : numpy.ndarray, shape (2,)
        Joint torques, N m.
    out : numpy.ndarray, shape (8,)
        Receives ``[qd, qdd]`` when the status is STATUS_OK (else left as it was).

    Returns
    -------
    int
        STATUS_OK or the status of :func:`dynamics_rows`.
    """
    w[0] = 0.0
    w[1] = 0.0
    w[2] = 0.0
    status = w[207:208].view(np.int64)
    dynamics_core(z.reshape((1, 8)), tau.reshape((1, 2)), w[0:3].reshape((1, 3)), 0.0, p, branch, 0.0, 0,
                  out.reshape((1, 8)), status,
                  w[3:39].reshape((6, 6)), w[39:63].reshape((6, 4)), w[63:81].reshape((3, 6)),
                  w[81:99].reshape((3, 6)), w[99:115].reshape((4, 4)), w[115:131].reshape((4, 4)), w[131:133],
                  w[133:139], w[139:145], w[145:151], w[151:157], w[157:163], w[163:167], w[167:171],
                  w[171:175], w[175:183], w[183:191], w[191:199], w[199:207])
    return status[0]


def forward_one_entry():
    """:func:`forward_one` compiled for C-contiguous float64 vectors, as a callable without type dispatch.

    Returns
    -------
    callable
        ``entry(p, branch, w, z, tau, out) -> int`` (numba's compiled
        entry point, ``Dispatcher.compile``); the caller must pass exactly
        C-contiguous float64 arrays of the documented shapes (``z`` and ``tau``
        may be read-only: they are only read) and an int ``branch``: no checks
        are made (:meth:`sipfbm.SIPFBM.forward_dynamics` does them).
    """
    # z and tau typed writable (they are only read): the specialization of dynamics_core that
    # forward_dynamics_batch already uses (a read-only type would compile a second chain).
    ro = numba.types.Array(numba.float64, 1, "C", readonly=True)
    rw = numba.types.Array(numba.float64, 1, "C")
    return forward_one.compile((ro, numba.int64, rw, rw, rw, rw))


@_jit
def observables_batch(z, p, branch, rr, energy, closure, base, status):
    """Full coordinates, energy, loop-closure residual and base position of (N, 8) states, in one pass.

    Rows whose status is not STATUS_OK are NaN in every output.

    Parameters
    ----------
    z : numpy.ndarray, shape (N, 8)
        States, see :mod:`sipfbm.state`.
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
        if st != STATUS_OK:
            rr[n, :] = np.nan
            energy[n] = np.nan
            closure[n] = np.nan
            base[n, :] = np.nan
            continue
        rr[n, :6] = rho
        rr[n, 6:] = rhod
        energy[n] = e[0] + e[1]
        constraint(rho, p, gam)
        closure[n] = max(abs(gam[0]), abs(gam[1]))
        base[n, 0] = L * (math.cos(rho[0]) + math.cos(rho[0] + rho[1]))
        base[n, 1] = L * (math.sin(rho[0]) + math.sin(rho[0] + rho[1]))
