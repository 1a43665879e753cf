"""The forward dynamics on scalars: the one implementation every compiled path inlines.

:mod:`sipfbm.engine.kernels` (single states, batches, the sampled loop's RK4),
:mod:`sipfbm.engine.lockstep` (many runs side by side in SIMD lanes) and
:mod:`sipfbm.engine.continuous` (the compiled DOPRI5) all evaluate
``qdd = Mbar^-1 (R^T (tau_rho + J^T F - C rhod - g - M Rdot qd))`` through the
functions here, inlined into them in Numba's IR (``inline="always"``): no
array is allocated or passed, every intermediate is a scalar in a register.

The pieces:

* :func:`five_bar`: sines and cosines of q1, q2 (:func:`sipfbm.engine.sincos.sincos`,
  no libm call) and of the passive angles beta1, beta2, taken from the links'
  unit vectors (dot and cross products; no ``atan2``, no sine of a sum), the
  entries J11, J12, J21, J22 of R (the generated ``projection_s``) and the
  closure status, by the rule of :mod:`sipfbm.model.kinematics`;
* the generated ``forward_terms_s`` (M, C rhod, g, Rdot qd from those sines and
  cosines, the structure's zeros as constants that LLVM folds away), and
  ``pendulum_axis_jacobians_s`` for a push;
* :func:`reduced_q`: ``Mbar = R^T M R`` and ``R^T Q`` using R's structure, and
  :func:`cholesky4`, an unrolled 4x4 Cholesky solve.

Statuses are floats (a ``StopCode`` value) so that the lockstep loop can select
them without branches: closure first (UNREACHABLE, SINGULAR), then NOT_PD, then
NONFINITE, the order of the checks of :func:`sipfbm.engine.kernels.dynamics_rows`.
Division by zero must give inf/NaN, not an exception: callers compile with
``error_model="numpy"``.
"""

from __future__ import annotations

import math

import numba

from sipfbm.model import numeric_generated as gen
from sipfbm.engine import jitcache as _jitcache
from sipfbm.engine.sincos import sincos as _sincos_py
from sipfbm.model.kinematics import W_COINCIDE, W_MERGED, W_UNREACHABLE
from sipfbm.core.stops import StopCode

_OK = float(StopCode.OK)
_NONFINITE = float(StopCode.NONFINITE)
_UNREACHABLE = float(StopCode.UNREACHABLE)
_SINGULAR = float(StopCode.SINGULAR)
_NOT_PD = float(StopCode.NOT_PD)

_inl = numba.njit(inline="always", error_model="numpy", cache=False)

sincos = _inl(_sincos_py)
forward_terms_s = _inl(gen.forward_terms_s)
projection_s = _inl(gen.projection_s)
pendulum_axis_jacobians_s = _inl(gen.pendulum_axis_jacobians_s)


@_inl
def links(s1, c1, s2, c2, branch):
    """Unit vectors u1 (link 2) and u2 (link 3) and the closure status, as ``kernels.passive_angles``.

    Parameters
    ----------
    s1, c1, s2, c2 : float
        Sines and cosines of q1 and q2.
    branch : int
        Assembly branch, +1 or -1.

    Returns
    -------
    tuple
        ``(u1x, u1y, u2x, u2y, status)``.
    """
    ex = 2.0 + c2 - c1
    ey = s2 - s1
    w = ex * ex + ey * ey  # kinematics.elbow_distance_sq, in its order
    st = _OK
    st = _SINGULAR if (w >= W_MERGED or w < W_COINCIDE) else st
    st = _UNREACHABLE if not (w <= W_UNREACHABLE) else st
    k = branch * math.sqrt(1.0 - 0.25 * w) / math.sqrt(w)
    u1x = 0.5 * ex - k * ey
    u1y = 0.5 * ey + k * ex
    return u1x, u1y, u1x - ex, u1y - ey, st


@_inl
def cholesky4(a00, a01, a02, a03, a11, a12, a13, a22, a23, a33, b0, b1, b2, b3):
    """Solve the SPD 4x4 system (upper entries given) by an unrolled Cholesky; ``(x0..x3, ok)``.

    Parameters
    ----------
    a00, a01, a02, a03, a11, a12, a13, a22, a23, a33 : float
        The upper triangle of the matrix, row by row.
    b0, b1, b2, b3 : float
        The right-hand side.

    Returns
    -------
    tuple
        ``(x0, x1, x2, x3, ok)``; ``ok`` is False when a pivot was not positive.
    """
    ok = a00 > 0.0
    l00 = math.sqrt(a00)
    l10 = a01 / l00
    l20 = a02 / l00
    l30 = a03 / l00
    d = a11 - l10 * l10
    ok = ok and d > 0.0
    l11 = math.sqrt(d)
    l21 = (a12 - l20 * l10) / l11
    l31 = (a13 - l30 * l10) / l11
    d = a22 - l20 * l20 - l21 * l21
    ok = ok and d > 0.0
    l22 = math.sqrt(d)
    l32 = (a23 - l30 * l20 - l31 * l21) / l22
    d = a33 - l30 * l30 - l31 * l31 - l32 * l32
    ok = ok and d > 0.0
    l33 = math.sqrt(d)
    y0 = b0 / l00
    y1 = (b1 - l10 * y0) / l11
    y2 = (b2 - l20 * y0 - l21 * y1) / l22
    y3 = (b3 - l30 * y0 - l31 * y1 - l32 * y2) / l33
    x3 = y3 / l33
    x2 = (y2 - l32 * x3) / l22
    x1 = (y1 - l21 * x2 - l31 * x3) / l11
    x0 = (y0 - l10 * x1 - l20 * x2 - l30 * x3) / l00
    return x0, x1, x2, x3, ok


@_inl
def reduced_q(ft, j11, j12, j21, j22, e0, e1, e2, e3, e4, e5):
    """qdd from ``forward_terms_s``'s tuple ``ft``, R's J entries and a generalized force ``e`` in rho.

    ``Mbar qdd = R^T (e - C rhod - g - M Rdot qd)`` with ``Mbar = R^T M R``, using R's
    structure: its columns are ``e_q1 + J11 e_b1 + J21 e_b2``, ``e_phi``, ``e_theta``,
    ``J12 e_b1 + e_q2 + J22 e_b2``. ``ft`` holds M row by row (0-35), C rhod (36-41),
    g (42-47), Rdot qd (48-53). Returns ``(x0, x1, x2, x3, ok)`` of :func:`cholesky4`.

    Parameters
    ----------
    ft : tuple of float
        ``forward_terms_s``'s 54 numbers.
    j11, j12, j21, j22 : float
        The entries of R that map (dq1, dq2) to (dbeta1, dbeta2).
    e0, e1, e2, e3, e4, e5 : float
        The generalized force in rho, N m.
    """
    g0 = -ft[42] - ft[36] - ft[0] * ft[48] - ft[1] * ft[49] - ft[2] * ft[50] - ft[3] * ft[51] - ft[4] * ft[52] - ft[5] * ft[53]
    g1 = -ft[43] - ft[37] - ft[6] * ft[48] - ft[7] * ft[49] - ft[8] * ft[50] - ft[9] * ft[51] - ft[10] * ft[52] - ft[11] * ft[53]
    g2 = -ft[44] - ft[38] - ft[12] * ft[48] - ft[13] * ft[49] - ft[14] * ft[50] - ft[15] * ft[51] - ft[16] * ft[52] - ft[17] * ft[53]
    g3 = -ft[45] - ft[39] - ft[18] * ft[48] - ft[19] * ft[49] - ft[20] * ft[50] - ft[21] * ft[51] - ft[22] * ft[52] - ft[23] * ft[53]
    g4 = -ft[46] - ft[40] - ft[24] * ft[48] - ft[25] * ft[49] - ft[26] * ft[50] - ft[27] * ft[51] - ft[28] * ft[52] - ft[29] * ft[53]
    g5 = -ft[47] - ft[41] - ft[30] * ft[48] - ft[31] * ft[49] - ft[32] * ft[50] - ft[33] * ft[51] - ft[34] * ft[52] - ft[35] * ft[53]
    g0 += e0
    g1 += e1
    g2 += e2
    g3 += e3
    g4 += e4
    g5 += e5
    mr0_0 = ft[0] + j11 * ft[1] + j21 * ft[5]
    mr0_1 = ft[6] + j11 * ft[7] + j21 * ft[11]
    mr0_5 = ft[30] + j11 * ft[31] + j21 * ft[35]
    mr3_0 = j12 * ft[1] + ft[4] + j22 * ft[5]
    mr3_1 = j12 * ft[7] + ft[10] + j22 * ft[11]
    mr3_2 = j12 * ft[13] + ft[16] + j22 * ft[17]
    mr3_3 = j12 * ft[19] + ft[22] + j22 * ft[23]
    mr3_4 = j12 * ft[25] + ft[28] + j22 * ft[29]
    mr3_5 = j12 * ft[31] + ft[34] + j22 * ft[35]
    return cholesky4(
        mr0_0 + j11 * mr0_1 + j21 * mr0_5,
        ft[12] + j11 * ft[13] + j21 * ft[17],
        ft[18] + j11 * ft[19] + j21 * ft[23],
        mr3_0 + j11 * mr3_1 + j21 * mr3_5,
        ft[14], ft[15], mr3_2, ft[21], mr3_3,
        j12 * mr3_1 + mr3_4 + j22 * mr3_5,
        g0 + j11 * g1 + j21 * g5, g2, g3, j12 * g1 + g4 + j22 * g5)


@_inl
def checked(x0, x1, x2, x3, ok, st):
    """The accelerations with their status: NOT_PD for a failed solve, NONFINITE for an overflow.

    Parameters
    ----------
    x0, x1, x2, x3 : float
        The accelerations, rad/s^2.
    ok : bool
        Whether the solve succeeded.
    st : float
        The closure status so far (a ``StopCode`` value).
    """
    st = _NOT_PD if (st == _OK and not ok) else st
    fin = math.isfinite(0.0 * x0 + 0.0 * x1 + 0.0 * x2 + 0.0 * x3)
    st = _NONFINITE if (st == _OK and not fin) else st
    return x0, x1, x2, x3, st


@_inl
def five_bar(q1, q2, p, branch):
    """Sines and cosines of q1, q2 and of the passive angles, R's J11, J12, J21, J22, the closure status.

    Parameters
    ----------
    q1, q2 : float
        The actuated angles, rad.
    p : tuple or array of float
        The 18 parameters (``Parameters.as_array()``).
    branch : int
        Assembly branch, +1 or -1.
    """
    s1, c1 = sincos(q1)
    s2, c2 = sincos(q2)
    u1x, u1y, u2x, u2y, st = links(s1, c1, s2, c2, branch)
    # beta_i is the angle from link 1 (resp. 4) to u_i: its cosine and sine are the dot and cross products.
    cb1 = c1 * u1x + s1 * u1y
    sb1 = c1 * u1y - s1 * u1x
    cb2 = c2 * u2x + s2 * u2y
    sb2 = c2 * u2y - s2 * u2x
    R = projection_s(s1, c1, sb1, cb1, s2, c2, sb2, cb2, p)
    return s1, c1, s2, c2, sb1, cb1, sb2, cb2, R[4], R[7], R[20], R[23], st


@_inl
def terms(q1, phi, th, q2, dq1, dphi, dth, dq2, p, branch):
    """``(ft, j11, j12, j21, j22, sb1, cb1, sp, cp, st_, ct, st)``: :func:`accelerations` before its solve.

    ``ft`` is ``forward_terms_s``'s tuple; ``sb1, cb1`` the sine and cosine of beta1, ``sp, cp``
    of phi, ``st_, ct`` of theta (what a push needs); ``st`` the closure status.

    Parameters
    ----------
    q1, phi, th, q2 : float
        The coordinates, rad.
    dq1, dphi, dth, dq2 : float
        Their rates, rad/s.
    p : tuple or array of float
        The 18 parameters.
    branch : int
        Assembly branch, +1 or -1.
    """
    s1, c1, s2, c2, sb1, cb1, sb2, cb2, j11, j12, j21, j22, st = five_bar(q1, q2, p, branch)
    sp_, cp_ = sincos(phi)
    st_, ct_ = sincos(th)
    db1 = j11 * dq1 + j12 * dq2
    db2 = j21 * dq1 + j22 * dq2
    ft = forward_terms_s(s1, c1, sb1, cb1, sp_, cp_, st_, ct_, s2, c2, sb2, cb2,
                         dq1, db1, dphi, dth, dq2, db2, p)
    return ft, j11, j12, j21, j22, s1, c1, sb1, cb1, sp_, cp_, st_, ct_, st


@_inl
def _column(J, i, arm, fx, fy, fz):
    return (J[i] + arm * J[18 + i]) * fx + (J[6 + i] + arm * J[24 + i]) * fy + (J[12 + i] + arm * J[30 + i]) * fz


@_inl
def push(s1, c1, sb1, cb1, sp_, cp_, st_, ct_, p, fx, fy, fz, arm):
    """``J^T F`` in rho (6 scalars) of the force ``(fx, fy, fz)`` (Sigma_0, N) at ``arm`` m along the pendulum.

    ``J = Jb + arm Jz`` from the generated ``pendulum_axis_jacobians_s``.

    Parameters
    ----------
    s1, c1, sb1, cb1, sp_, cp_, st_, ct_ : float
        Sines and cosines of q1, beta1, phi and theta.
    p : tuple or array of float
        The 18 parameters.
    fx, fy, fz : float
        The force, N, in the base frame.
    arm : float
        Where it acts along the pendulum's axis, m.
    """
    J = pendulum_axis_jacobians_s(s1, c1, sb1, cb1, sp_, cp_, st_, ct_, p)
    return (_column(J, 0, arm, fx, fy, fz), _column(J, 1, arm, fx, fy, fz), _column(J, 2, arm, fx, fy, fz),
            _column(J, 3, arm, fx, fy, fz), _column(J, 4, arm, fx, fy, fz), _column(J, 5, arm, fx, fy, fz))


@_inl
def accelerations(q1, phi, th, q2, dq1, dphi, dth, dq2, t0, t1, fx, fy, fz, arm, p, branch):
    """``(qdd0, qdd1, qdd2, qdd3, status)`` at a finite state under torques ``t0, t1`` and a push.

    The push ``(fx, fy, fz)`` (N, Sigma_0) acts at ``arm`` m along the pendulum's axis; a zero
    force costs no Jacobian (a branch: for one state at a time, not for SIMD lanes).

    Parameters
    ----------
    q1, phi, th, q2 : float
        The coordinates, rad.
    dq1, dphi, dth, dq2 : float
        Their rates, rad/s.
    t0, t1 : float
        The torques at q1 and q2, N m.
    fx, fy, fz : float
        A push at the pendulum, N.
    arm : float
        Where it acts along the pendulum's axis, m.
    p : tuple or array of float
        The 18 parameters.
    branch : int
        Assembly branch, +1 or -1.
    """
    ft, j11, j12, j21, j22, s1, c1, sb1, cb1, sp_, cp_, st_, ct_, st = terms(q1, phi, th, q2, dq1, dphi, dth,
                                                                           dq2, p, branch)
    e0, e1, e2, e3, e4, e5 = t0, -0.0, -0.0, -0.0, t1, -0.0
    if fx != 0.0 or fy != 0.0 or fz != 0.0:
        f0, f1, f2, f3, f4, f5 = push(s1, c1, sb1, cb1, sp_, cp_, st_, ct_, p, fx, fy, fz, arm)
        e0, e1, e2, e3, e4, e5 = t0 + f0, f1, f2, f3, t1 + f4, f5
    x0, x1, x2, x3, ok = reduced_q(ft, j11, j12, j21, j22, e0, e1, e2, e3, e4, e5)
    return checked(x0, x1, x2, x3, ok, st)


@_inl
def params_tuple(p):
    """The 18 parameters of the array ``p`` as a tuple (the type :data:`accelerations_call` is compiled for).

    Parameters
    ----------
    p : numpy.ndarray, shape (18,)
        ``Parameters.as_array()``.
    """
    return (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11], p[12], p[13],
            p[14], p[15], p[16], p[17])


#: :func:`accelerations` as one compiled function (called, not inlined), for the paths that evaluate one
#: state at a time (``kernels``, ``continuous``): the generated expressions are compiled once, for
#: ``p`` a tuple of 18 floats (:func:`params_tuple`), instead of once per inlined copy (six copies cost
#: minutes of compilation on a loaded machine); the lockstep lanes inline :func:`accelerations` (SIMD).
accelerations_call = _jitcache.njit(nogil=True, _nrt=False, error_model="numpy")(accelerations.py_func)


# ----------------------------------------------------------------- the model extensions
extension_terms_s = _inl(gen.extension_terms_s)


@_inl
def with_rotors(ft, m0, m4):
    """``forward_terms_s``'s tuple with ``m0``, ``m4`` added to M's entries (q1, q1) and (q2, q2) (0 and 28).

    Parameters
    ----------
    ft : tuple of float
        ``forward_terms_s``'s 54 numbers.
    m0, m4 : float
        The rotor inertias reflected at q1 and q2, kg m^2.
    """
    return (ft[0] + m0,) + ft[1:28] + (ft[28] + m4,) + ft[29:]


@_inl
def accelerations_ext(q1, phi, th, q2, dq1, dphi, dth, dq2, t0, t1, fx, fy, fz, arm, p, x, branch):
    """:func:`accelerations` with the model extensions ``x`` (``Parameters.extensions()``): friction, rotors.

    The generated ``extension_terms_s`` gives the friction force at rho (at the rates
    ``rhod = R qd``) and the rotors' part of M; the force joins the torques and the push,
    the rotors M, and the reduced solve is that of :func:`accelerations` (:func:`reduced_q`).
    The torques ``t0, t1`` are those applied (after any actuator lag: the caller's).

    Parameters
    ----------
    q1, phi, th, q2 : float
        The coordinates, rad.
    dq1, dphi, dth, dq2 : float
        Their rates, rad/s.
    t0, t1 : float
        The applied torques at q1 and q2, N m.
    fx, fy, fz : float
        A push at the pendulum, N.
    arm : float
        Where it acts along the pendulum's axis, m.
    p : tuple of float
        The 18 parameters (:func:`params_tuple`).
    x : tuple of float
        The 16 extensions (``Parameters.extensions()``).
    branch : int
        Assembly branch, +1 or -1.

    Returns
    -------
    tuple
        ``(qdd0, qdd1, qdd2, qdd3, status)`` as :func:`accelerations`.
    """
    ft, j11, j12, j21, j22, s1, c1, sb1, cb1, sp_, cp_, st_, ct_, st = terms(q1, phi, th, q2, dq1, dphi, dth,
                                                                           dq2, p, branch)
    db1 = j11 * dq1 + j12 * dq2
    db2 = j21 * dq1 + j22 * dq2
    ex = extension_terms_s(dq1, db1, dphi, dth, dq2, db2, x)
    e0, e1, e2, e3, e4, e5 = t0 + ex[0], ex[1], ex[2], ex[3], t1 + ex[4], ex[5]
    if fx != 0.0 or fy != 0.0 or fz != 0.0:
        f0, f1, f2, f3, f4, f5 = push(s1, c1, sb1, cb1, sp_, cp_, st_, ct_, p, fx, fy, fz, arm)
        e0, e1, e2, e3, e4, e5 = e0 + f0, e1 + f1, e2 + f2, e3 + f3, e4 + f4, e5 + f5
    x0, x1, x2, x3, ok = reduced_q(with_rotors(ft, ex[6], ex[10]), j11, j12, j21, j22, e0, e1, e2, e3, e4, e5)
    return checked(x0, x1, x2, x3, ok, st)


@_inl
def extensions_tuple(x):
    """The 16 extensions of the array ``x`` as a tuple (the type :data:`accelerations_ext_call` is compiled for).

    Parameters
    ----------
    x : numpy.ndarray, shape (16,)
        ``numpy.array(Parameters.extensions())``.
    """
    return (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11], x[12], x[13],
            x[14], x[15])


#: :func:`accelerations_ext` as one compiled function (called, not inlined), for the extended paths
#: (``simloop``'s extended loop, ``continuous``): ``p`` a tuple of 18 floats, ``x`` one of 16.
accelerations_ext_call = _jitcache.njit(nogil=True, _nrt=False, error_model="numpy")(accelerations_ext.py_func)
