"""Compiled (numba) kernels of the SIP+FBM: forward dynamics, energy, full coordinates.

This module imports numba and JIT-compiles the generated functions of
:mod:`sipfbm._generated`; it is imported lazily, on the first call that needs it,
so that ``import sipfbm`` and ``sipfbm gains`` stay fast. Compiled code is cached
on disk (``cache=True``): the first run on a machine pays the compilation once.

Status codes returned by the kernels (translated to exceptions by
:mod:`sipfbm.dynamics`): see ``STATUS_*``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from . import _generated as gen
from .kinematics import W_COINCIDE, W_MERGED, W_UNREACHABLE, elbow_distance_sq
from .stops import StopCode

# The kernels' codes are StopCode values, as plain integers inside compiled code.
STATUS_OK = int(StopCode.OK)
STATUS_NONFINITE = int(StopCode.NONFINITE)
STATUS_UNREACHABLE = int(StopCode.UNREACHABLE)
STATUS_SINGULAR = int(StopCode.SINGULAR)
STATUS_NOT_PD = int(StopCode.NOT_PD)

_jit = numba.njit(cache=True, nogil=True)

forward_terms = _jit(gen.forward_terms)
pendulum_axis_jacobians = _jit(gen.pendulum_axis_jacobians)
projection = _jit(gen.projection)
energy_terms = _jit(gen.energy)
constraint = _jit(gen.constraint)
# The closure rule is sipfbm.kinematics's: the same function for w, the same bounds.
_elbow_distance_sq = _jit(elbow_distance_sq)


@_jit
def passive_angles(q1, q2, L, branch, out):
    """beta1, beta2 into out[0:2] on ``branch`` (+1/-1: sign of sin(psi2 - psi1)); returns a status.

    Whether the elbows assemble is the closure rule of :mod:`sipfbm.kinematics`
    (its module docstring): ``w = |C2 - C1|^2 / L^2`` from
    :func:`sipfbm.kinematics.elbow_distance_sq` against ``W_UNREACHABLE``
    (STATUS_UNREACHABLE, also for a NaN), ``W_MERGED`` and ``W_COINCIDE``
    (STATUS_SINGULAR: links 2 and 3 stretched collinear at ``|C2 - C1| = 2 L``
    within ``REACH_TOL``, or the elbows coinciding), so that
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


@_jit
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


@_jit
def full_coordinates_one(z, p, branch, rho, rhod, R):
    """rho, rhod (and R) from the state z; returns a status."""
    for i in range(8):
        if not math.isfinite(z[i]):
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
    return STATUS_OK


#: RK4 stage coefficients: stage s evaluates f at z + _RK_C[s] h k_{s-1}; weights _RK_W.
_RK_C = (0.0, 0.5, 0.5, 1.0)
_RK_W = (1.0 / 6.0, 2.0 / 6.0, 2.0 / 6.0, 1.0 / 6.0)


@_jit
def new_work():
    """Scratch arrays of :func:`dynamics_core`, as a tuple; allocate once, reuse across calls."""
    return (np.empty((6, 6)), np.empty((6, 4)), np.empty((3, 6)), np.empty((3, 6)), np.empty((4, 4)),
            np.empty((4, 4)), np.empty(2), np.empty(6), np.empty(6), np.empty(6), np.empty(6), np.empty(6),
            np.empty(4), np.empty(4), np.empty(4), np.empty(8), np.empty(8), np.empty(8), np.empty(8))


@_jit
def dynamics_rows(z, tau, force, arm, p, branch, h, nsub, out, status, work):
    """Forward dynamics row by row, evaluated (``nsub == 0``) or integrated (``nsub >= 1``).

    Parameters
    ----------
    z : (N, 8) states; tau : (N, 2) joint torques, N m; force : (N, 3) a force
    in Sigma_0, N, applied at the point ``arm`` m along the pendulum's axis;
    p : (18,) parameters; branch : +1/-1.
    h, nsub : with ``nsub == 0``, ``out[n] = f(z[n], tau[n], force[n])``; with
    ``nsub >= 1``, ``out[n]`` is z[n] advanced by ``nsub`` classic RK4 steps of
    ``h`` s with tau and force held.
    out : (N, 8); status : (N,) int, see ``STATUS_*``; work : :func:`new_work`.
    """
    M, R, Jb, Jz, Mbar, Lc, beta, rho, rhod, c, g, a, rhs, y, qdd, zc, zs, k, acc = work
    dynamics_core(z, tau, force, arm, p, branch, h, nsub, out, status,
                  M, R, Jb, Jz, Mbar, Lc, beta, rho, rhod, c, g, a, rhs, y, qdd, zc, zs, k, acc)


@_jit
def dynamics_core(z, tau, force, arm, p, branch, h, nsub, out, status,
                  M, R, Jb, Jz, Mbar, Lc, beta, rho, rhod, c, g, a, rhs, y, qdd, zc, zs, k, acc):
    """The body of :func:`dynamics_rows`, its scratch arrays passed one by one.

    Notes
    -----
    The whole of the dynamics is in this one loop, on scratch arrays allocated
    by the caller and passed as plain arguments (borrowed: no reference
    counting), so that a loop calling it once per sample pays little per call.
    Numba's ``@`` on these small matrices would call BLAS, which costs more
    than the arithmetic; the products are written out.
    """
    stages = 4 if nsub > 0 else 1
    reps = nsub if nsub > 0 else 1
    for n in range(z.shape[0]):
        t0 = tau[n, 0]
        t1 = tau[n, 1]
        fx = force[n, 0]
        fy = force[n, 1]
        fz = force[n, 2]
        st = STATUS_OK
        if not (math.isfinite(t0) and math.isfinite(t1) and math.isfinite(fx)
                and math.isfinite(fy) and math.isfinite(fz)):
            st = STATUS_NONFINITE
        pushed = fx != 0.0 or fy != 0.0 or fz != 0.0
        for i in range(8):
            zc[i] = z[n, i]
            if not math.isfinite(zc[i]):
                st = STATUS_NONFINITE
        for rep in range(reps):
            if st != STATUS_OK:
                break
            for i in range(8):
                acc[i] = 0.0
            for stage in range(stages):
                cs = _RK_C[stage] * h
                for i in range(8):
                    zs[i] = zc[i] + cs * k[i] if stage > 0 else zc[i]
                # rho and rhod as in full_coordinates_one, written out: calling it here
                # costs about 12 % of the whole evaluation (measured).
                st = passive_angles(zs[0], zs[3], p[0], branch, beta)
                if st != STATUS_OK:
                    break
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
                # M, c = C rhod, g and the convective acceleration a = Rdot qd, in one generated pass.
                forward_terms(rho, rhod, p, M, c, g, a)
                # g <- tau_rho + J^T F - C rhod - g - M a, the generalized force in rho.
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
                # Mbar = R^T M R and rhs = R^T (generalized force), with R's structure:
                # its columns are e_q1 + J11 e_b1 + J21 e_b2, e_phi, e_theta, J12 e_b1 + e_q2 + J22 e_b2.
                j11 = R[1, 0]
                j21 = R[5, 0]
                j12 = R[1, 3]
                j22 = R[5, 3]
                for i in range(6):  # MR: columns 0 and 3 of M R (columns 1, 2 are M[:, 2], M[:, 3])
                    a[i] = M[i, 0] + j11 * M[i, 1] + j21 * M[i, 5]
                    c[i] = j12 * M[i, 1] + M[i, 4] + j22 * M[i, 5]
                Mbar[0, 0] = a[0] + j11 * a[1] + j21 * a[5]
                Mbar[0, 1] = M[2, 0] + j11 * M[2, 1] + j21 * M[2, 5]
                Mbar[0, 2] = M[3, 0] + j11 * M[3, 1] + j21 * M[3, 5]
                Mbar[0, 3] = c[0] + j11 * c[1] + j21 * c[5]
                Mbar[1, 1] = M[2, 2]
                Mbar[1, 2] = M[2, 3]
                Mbar[1, 3] = c[2]
                Mbar[2, 2] = M[3, 3]
                Mbar[2, 3] = c[3]
                Mbar[3, 3] = j12 * c[1] + c[4] + j22 * c[5]
                for kk in range(4):
                    for mm in range(kk):
                        Mbar[kk, mm] = Mbar[mm, kk]
                rhs[0] = g[0] + j11 * g[1] + j21 * g[5]
                rhs[1] = g[2]
                rhs[2] = g[3]
                rhs[3] = j12 * g[1] + g[4] + j22 * g[5]
                if not _cholesky_solve_into(Mbar, rhs, qdd, Lc, y):
                    st = STATUS_NOT_PD
                    break
                for i in range(4):
                    k[i] = zs[4 + i]
                    k[4 + i] = qdd[i]
                for i in range(8):
                    acc[i] += _RK_W[stage] * k[i]
            if st != STATUS_OK:
                break
            if nsub > 0:
                for i in range(8):
                    zc[i] += h * acc[i]
        status[n] = st
        if st == STATUS_OK:
            for i in range(8):
                out[n, i] = zc[i] if nsub > 0 else k[i]


@_jit
def forward_dynamics_batch(z, tau, p, branch, out, status):
    """zdot = [qd, Mbar^-1 (taubar - Cbar qd - gbar)] for (N, 8) states and (N, 2) torques."""
    dynamics_rows(z, tau, np.zeros((z.shape[0], 3)), 0.0, p, branch, 0.0, 0, out, status, new_work())


@_jit
def observables_batch(z, p, branch, rr, energy, closure, base, status):
    """For (N, 8) states, in one pass: [rho, rhod] (N, 12), total energy K + U (N,) J,
    loop-closure residual max|gamma(rho)| (N,) m, and base position (xb, yb) (N, 2) m.
    Rows whose status is not STATUS_OK are NaN."""
    rho = np.empty(6)
    rhod = np.empty(6)
    R = np.empty((6, 4))
    e = np.empty(2)
    gam = np.empty(2)
    L = p[0]
    for n in range(z.shape[0]):
        st = full_coordinates_one(z[n], p, branch, rho, rhod, R)
        status[n] = st
        if st != STATUS_OK:
            rr[n, :] = np.nan
            energy[n] = np.nan
            closure[n] = np.nan
            base[n, :] = np.nan
            continue
        rr[n, :6] = rho
        rr[n, 6:] = rhod
        energy_terms(rho, rhod, p, e)
        energy[n] = e[0] + e[1]
        constraint(rho, p, gam)
        closure[n] = max(abs(gam[0]), abs(gam[1]))
        base[n, 0] = L * (math.cos(rho[0]) + math.cos(rho[0] + rho[1]))
        base[n, 1] = L * (math.sin(rho[0]) + math.sin(rho[0] + rho[1]))
