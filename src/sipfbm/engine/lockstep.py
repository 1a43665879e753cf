"""Many runs in lockstep (numba): the plant of many lanes advanced side by side, in SIMD lanes.

Lanes are processed in blocks of :data:`LANES`. A block's numbers live in one
work array ``wk`` of shape ``(ROWS, LANES)`` (lane innermost, so that lane ``l``
of every quantity is a contiguous column): one array, so that LLVM's loop
vectorizer needs no aliasing checks between arrays. Its rows are:

====== ============================================================
rows   content
====== ============================================================
0-7    the state z of each lane (:mod:`sipfbm.core.state`), rad, rad/s
8-15   the current RK4 stage derivative k
16-23  the RK4 accumulator
24-25  the torque held during the step, N m
26     the status of the current step (a ``StopCode``, as a float)
27-31  the closed loop's records (see :func:`_sweep_block`)
====== ============================================================

The loops over lanes are free of branches that depend on a lane (selects
only) and call no libm function: sines and cosines are :func:`sipfbm.engine.sincos.sincos`,
those of the passive angles come from the links' unit vectors (no ``atan2``),
and the dynamics are those of :mod:`sipfbm.engine.scalar_dynamics` (the one
implementation that :mod:`sipfbm.engine.kernels` and :mod:`sipfbm.engine.continuous` inline
too). Division by zero gives inf/NaN (``error_model="numpy"``), which
the finiteness checks turn into ``STATUS_NONFINITE`` as in
:func:`sipfbm.engine.kernels.dynamics_rows`; results agree with that kernel to
round-off (the expansions of sines of sums differ from libm's sines of sums by
about 1e-16), and the statuses are those of its checks, in its order.

Three entry points: :func:`step_lanes` (states and torques in, states and
per-lane statuses out: for a vectorised environment), :func:`derivative_lanes`
(the forward dynamics of a batch of states, for
:meth:`sipfbm.SIPFBM.forward_dynamics`) and :func:`sweep_linear` (whole sampled
LQR runs with ideal sensors, for :func:`sipfbm.sim.sweep.sweep`).

All three are Table 1's model. A rig with model extensions (friction, rotor inertia, the
actuator lag ``T_act``: :meth:`sipfbm.Parameters.extensions`) has its own two beside them, compiled
only when such a rig runs: :func:`step_lanes_ext` (one held sample of each lane, for the
benchmark's lanes) and :func:`sweep_linear_ext` (:func:`sweep_linear`'s runs). Their stage inlines
:func:`sipfbm.engine.scalar_dynamics.accelerations_ext` at the torques applied behind the lag, those of
:func:`sipfbm.engine.simloop.lag` at each stage's time (the rule of :func:`sipfbm.engine.simloop.advance_ext`,
with ``nsub = 1``: the same numbers as the simulator's extended loop, tested). They call libm
(the Coulomb terms' ``tanh``, the lag's ``exp``) and run on one thread, blocks of lanes in turn.

The compiled entry points are cached on disk by :func:`sipfbm.engine.jitcache.njit`:
a regeneration of ``numeric_generated.py`` or an edit of any file of
:data:`sipfbm.engine.jitcache.KERNEL_SOURCES` makes numba compile them again (numba's own stamp sees only this file).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sipfbm.engine import jitcache as _jitcache
from sipfbm.engine.scalar_dynamics import accelerations_ext, extensions_tuple
from sipfbm.engine.scalar_dynamics import checked as _checked
from sipfbm.engine.scalar_dynamics import five_bar as _five_bar
from sipfbm.engine.scalar_dynamics import forward_terms_s, sincos
from sipfbm.engine.scalar_dynamics import links as _links
from sipfbm.engine.scalar_dynamics import reduced_q as _reduced_q
from sipfbm.engine.simloop import lag as _simloop_lag
from sipfbm.core.stops import StopCode

#: Lanes per block (the inner, vectorised loop).
LANES = 32
#: Rows of a block's work array (see the module docstring).
ROWS = 32

_OK = float(StopCode.OK)
_NONFINITE = float(StopCode.NONFINITE)
_FELL = float(StopCode.FELL)
_NEAR_SINGULAR = float(StopCode.NEAR_SINGULAR)

_Z, _K, _ACC, _TAU, _ST = 0, 8, 16, 24, 26
_CODE, _DONE, _PEAK_TILT, _PEAK_TAU, _LAST_OUT = 27, 28, 29, 30, 31

_RK_C = (0.0, 0.5, 0.5, 1.0)
_RK_W = (1.0 / 6.0, 2.0 / 6.0, 2.0 / 6.0, 1.0 / 6.0)

_inl = numba.njit(inline="always", error_model="numpy", cache=False)
_jit = _jitcache.njit(nogil=True, error_model="numpy")
_par = _jitcache.njit(nogil=True, error_model="numpy", parallel=True)



@_inl
def _reduced(ft, j11, j12, j21, j22, t0, t1):
    """qdd from ``forward_terms_s``'s tuple and R's J entries under the torques alone (no push), branch-free."""
    # -0.0 is the additive identity (x + -0.0 == x for every x): LLVM drops these terms.
    return _reduced_q(ft, j11, j12, j21, j22, t0, -0.0, -0.0, -0.0, t1, -0.0)


@_inl
def _derivative(q1, phi, th, q2, dq1, dphi, dth, dq2, t0, t1, p, branch):
    """``(qdd0, qdd1, qdd2, qdd3, status)`` of one lane, branch-free; the status as a float."""
    # Not _terms + _reduced: parfors' array analysis fails on a tuple unpacked from a nested tuple.
    s1, c1, s2, c2, sb1, cb1, sb2, cb2, j11, j12, j21, j22, st = _five_bar(q1, q2, p, branch)
    sp_, cp_ = sincos(phi)
    st_, ct_ = sincos(th)
    db1 = j11 * dq1 + j12 * dq2
    db2 = j21 * dq1 + j22 * dq2
    ft = forward_terms_s(s1, c1, sb1, cb1, sp_, cp_, st_, ct_, s2, c2, sb2, cb2,
                         dq1, db1, dphi, dth, dq2, db2, p)
    x0, x1, x2, x3, ok = _reduced(ft, j11, j12, j21, j22, t0, t1)
    return _checked(x0, x1, x2, x3, ok, st)


@_inl
def _finite8(wk, row, l):
    t = 0.0
    for i in range(8):
        t += 0.0 * wk[row + i, l]
    return math.isfinite(t)


@_inl
def _store_stage(wk, l, st, rates, acc, wt):
    """Lane ``l``'s stage derivative ``(rates, acc)`` into rows 8-15, its status kept, and ``wt`` of it accumulated."""
    old = wk[_ST, l]
    wk[_ST, l] = st if old == _OK else old
    for i in range(4):
        wk[_K + i, l] = rates[i]
        wk[_K + 4 + i, l] = acc[i]
    for i in range(8):
        wk[_ACC + i, l] += wt * wk[_K + i, l]


@_inl
def _stage(wk, nl, p, branch, stage, cs, wt):
    """One RK4 stage for lanes ``[0, nl)``: k = f(z + cs k), acc += wt k; first failure kept in row 26."""
    for l in range(nl):
        z0 = wk[0, l] + cs * wk[8, l]
        z1 = wk[1, l] + cs * wk[9, l]
        z2 = wk[2, l] + cs * wk[10, l]
        z3 = wk[3, l] + cs * wk[11, l]
        z4 = wk[4, l] + cs * wk[12, l]
        z5 = wk[5, l] + cs * wk[13, l]
        z6 = wk[6, l] + cs * wk[14, l]
        z7 = wk[7, l] + cs * wk[15, l]
        t0 = wk[_TAU, l]
        t1 = wk[_TAU + 1, l]
        if stage == 0:
            z0, z1, z2, z3, z4, z5, z6, z7 = wk[0, l], wk[1, l], wk[2, l], wk[3, l], wk[4, l], wk[5, l], wk[6, l], wk[7, l]
        fin = math.isfinite(0.0 * z0 + 0.0 * z1 + 0.0 * z2 + 0.0 * z3 + 0.0 * z4 + 0.0 * z5 + 0.0 * z6
                            + 0.0 * z7 + 0.0 * t0 + 0.0 * t1)
        a0, a1, a2, a3, st = _derivative(z0, z1, z2, z3, z4, z5, z6, z7, t0, t1, p, branch)
        st = st if fin else _NONFINITE
        _store_stage(wk, l, st, (z4, z5, z6, z7), (a0, a1, a2, a3), wt)


@_inl
def _rk4(wk, nl, p, branch, h):
    """One RK4 step of ``h`` s for lanes ``[0, nl)`` whose row 26 is OK; a failed lane keeps its state."""
    for l in range(nl):
        for i in range(16):
            wk[_K + i, l] = 0.0  # k and acc
    for stage in range(4):
        _stage(wk, nl, p, branch, stage, _RK_C[stage] * h, _RK_W[stage])
    for l in range(nl):
        ok = wk[_ST, l] == _OK
        for i in range(8):
            wk[i, l] = wk[i, l] + h * wk[_ACC + i, l] if ok else wk[i, l]
    for l in range(nl):
        bad = wk[_ST, l] == _OK and not _finite8(wk, 0, l)
        wk[_ST, l] = _NONFINITE if bad else wk[_ST, l]


@_inl
def _params(p):
    return (p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8], p[9], p[10], p[11], p[12], p[13],
            p[14], p[15], p[16], p[17])


@_par
def step_lanes(z, tau, p, branch, h, nsub, out, status):
    """Advance each row of ``z`` by ``nsub`` RK4 steps of ``h`` s under its torque, in lockstep.

    The batched counterpart of :func:`sipfbm.engine.kernels.dynamics_rows` with
    ``nsub >= 1`` and no external force: for a vectorised environment (one
    call per environment step, all environments side by side).

    Parameters
    ----------
    z : numpy.ndarray, shape (N, 8)
        States, see :mod:`sipfbm.core.state`.
    tau : numpy.ndarray, shape (N, 2)
        Joint torques held during the steps, N m.
    p : numpy.ndarray, shape (18,)
        Parameters, :meth:`sipfbm.Parameters.as_array` (SI units).
    branch : {1, -1}
        Assembly branch, as in :func:`sipfbm.model.kinematics.direct`.
    h : float
        RK4 step, s.
    nsub : int
        Steps, >= 1.
    out : numpy.ndarray, shape (N, 8)
        Receives the advanced states (may be ``z`` itself); a row whose status
        is not OK holds the state before the step that failed.
    status : numpy.ndarray of int64, shape (N,)
        Receives a ``StopCode`` per row: OK, or the first failure (as
        :func:`sipfbm.engine.kernels.dynamics_rows`: NONFINITE, UNREACHABLE,
        SINGULAR, NOT_PD).
    """
    n = z.shape[0]
    pt = _params(p)
    nblocks = (n + LANES - 1) // LANES
    for b in numba.prange(nblocks):
        lo = b * LANES
        nl = min(LANES, n - lo)
        wk = np.zeros((ROWS, LANES))
        for l in range(nl):
            for i in range(8):
                wk[i, l] = z[lo + l, i]
            wk[_TAU, l] = tau[lo + l, 0]
            wk[_TAU + 1, l] = tau[lo + l, 1]
        for _ in range(nsub):
            _rk4(wk, nl, pt, branch, h)
        for l in range(nl):
            for i in range(8):
                out[lo + l, i] = wk[i, l]
            status[lo + l] = int(wk[_ST, l])


@_jit
def derivative_lanes(z, tau, p, branch, out, status):
    """zdot = [qd, qdd] of each row of ``z``, in lockstep lanes (one thread).

    The batched counterpart of :func:`sipfbm.engine.kernels.forward_dynamics_batch`,
    with the same arguments, the same arithmetic (the same inlined scalar
    dynamics, in the same order: the same numbers, tested) and the same
    statuses, evaluated :data:`LANES` rows side by side in SIMD lanes.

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
        Receives ``[qd, qdd]``, rad/s and rad/s^2, in the rows whose status is OK (the others are left).
    status : numpy.ndarray of int64, shape (N,)
        Receives a ``StopCode`` per row, as :func:`sipfbm.engine.kernels.dynamics_rows`.
    """
    n = z.shape[0]
    pt = _params(p)
    wk = np.zeros((ROWS, LANES))
    for lo in range(0, n, LANES):
        nl = min(LANES, n - lo)
        for l in range(nl):
            for i in range(8):
                wk[i, l] = z[lo + l, i]
            wk[_TAU, l] = tau[lo + l, 0]
            wk[_TAU + 1, l] = tau[lo + l, 1]
            wk[_ST, l] = _OK
        _stage(wk, nl, pt, branch, 0, 0.0, 0.0)  # rows 8-15: k = f(z), the derivative
        for l in range(nl):
            st = wk[_ST, l]
            status[lo + l] = int(st)
            if st == _OK:
                for i in range(8):
                    out[lo + l, i] = wk[_K + i, l]


@_inl
def _control(wk, nl, Kt, zeq, lim):
    """tau = clip(-K (z - z_eq)) of each lane into rows 24-25 (ideal sensors: y = z), as ``run_linear``."""
    for l in range(nl):
        for r in range(2):
            s = 0.0
            for j in range(8):
                s -= Kt[8 * r + j] * (wk[j, l] - zeq[j])
            wk[_TAU + r, l] = min(max(s, -lim[r]), lim[r])


@_inl
def _records(wk, nl, k, p, branch, fall_limit, singularity_limit, band):
    """After the step of sample ``k``: stop codes, samples done, peak tilt and torque, last sample out of the band.

    As ``simloop.run_linear`` then ``sweep``'s bookkeeping: a kernel failure ends the run with
    ``k`` samples done (its torque not counted); else the step counts (torque, tilt of the new
    state) and :func:`sipfbm.engine.events.check_events` may end it with ``k + 1``.
    """
    for l in range(nl):
        alive = wk[_CODE, l] == _OK
        st = wk[_ST, l]
        stepped = alive and st == _OK
        tl = max(abs(wk[1, l]), abs(wk[2, l]))
        ta = max(abs(wk[_TAU, l]), abs(wk[_TAU + 1, l]))
        s1, c1 = sincos(wk[0, l])
        s2, c2 = sincos(wk[3, l])
        u1x, u1y, u2x, u2y, ev = _links(s1, c1, s2, c2, branch)
        ev = _NEAR_SINGULAR if (ev == _OK and abs(u1x * u2y - u1y * u2x) < singularity_limit) else ev
        ev = _FELL if (abs(wk[1, l]) > fall_limit or abs(wk[2, l]) > fall_limit) else ev
        wk[_PEAK_TILT, l] = max(wk[_PEAK_TILT, l], tl) if stepped else wk[_PEAK_TILT, l]
        wk[_PEAK_TAU, l] = max(wk[_PEAK_TAU, l], ta) if stepped else wk[_PEAK_TAU, l]
        wk[_LAST_OUT, l] = float(k + 1) if (stepped and tl > band) else wk[_LAST_OUT, l]
        wk[_DONE, l] = float(k + 1) if stepped else wk[_DONE, l]
        code = st if st != _OK else ev
        wk[_CODE, l] = code if alive else wk[_CODE, l]


@_par
def sweep_linear(z0, p, branch, dt, n, K, z_eq, tau_limit, fall_limit, singularity_limit, band,
                 code, done, peak_tilt, peak_tau, last_out):
    """Sampled LQR runs (ideal sensors, zero-order hold, one RK4 step per sample) from each row of ``z0``.

    Every run is that of :func:`sipfbm.engine.simloop.run_linear` with
    ``nsub = 1``, no delay, noise, quantization nor force, and its outcome
    is what :func:`sipfbm.sim.sweep.sweep` reads from the trajectory; runs are
    advanced in lockstep, in blocks of :data:`LANES` (threads across blocks).

    Parameters
    ----------
    z0 : numpy.ndarray, shape (N, 8)
        Initial states, see :mod:`sipfbm.core.state`.
    p : numpy.ndarray, shape (18,)
        Parameters, :meth:`sipfbm.Parameters.as_array` (SI units).
    branch : {1, -1}
        Assembly branch.
    dt : float
        Sampling period (and RK4 step), s.
    n : int
        Samples per run.
    K : numpy.ndarray, shape (2, 8)
        State-feedback gain.
    z_eq : numpy.ndarray, shape (8,)
        Operating point of the feedback.
    tau_limit : numpy.ndarray, shape (2,)
        Torque saturation, N m.
    fall_limit : float
        Tilt limit, rad (``StopCode.FELL``).
    singularity_limit : float
        Smallest ``|sin(psi2 - psi1)|`` (``StopCode.NEAR_SINGULAR``).
    band : float
        Settling band of the tilt, rad.
    code : numpy.ndarray of int64, shape (N,)
        Receives the ``StopCode`` of each run.
    done : numpy.ndarray of int64, shape (N,)
        Receives the samples done (the run's rows ``Z[:done + 1]``).
    peak_tilt : numpy.ndarray, shape (N,)
        Receives the largest tilt over ``Z[:done + 1]``, rad.
    peak_tau : numpy.ndarray, shape (N,)
        Receives the largest ``|tau_i|`` over the ``done`` samples, N m.
    last_out : numpy.ndarray of int64, shape (N,)
        Receives the last sample index whose tilt exceeds ``band`` (-1: none).
    """
    N = z0.shape[0]
    nblocks = (N + LANES - 1) // LANES
    for b in numba.prange(nblocks):
        # The bundles are made in each block: a parallel loop's body takes no tuple from outside it.
        lo = b * LANES
        _sweep_block(np.zeros((ROWS, LANES)), z0, lo, min(LANES, N - lo), n,
                     (_gain(K), _point(z_eq), (tau_limit[0], tau_limit[1])),
                     (fall_limit, singularity_limit, band), (_params(p), branch, dt), None,
                     (code, done, peak_tilt, peak_tau, last_out))


# ---------------------------------------------------------------------------------------------------------
# The extended model (friction, rotor inertia, actuator lag): its own stage beside Table 1's, used only for a
# rig with extensions. Its work array has ROWS_EXT rows: those of the module docstring, then the applied
# torques at the sample's start (rows 32-33, N m) and the push on each lane (rows 34-36, N).

#: Rows of an extended block's work array.
ROWS_EXT = 37
_A, _F = 32, 34

#: :func:`sipfbm.engine.simloop.lag` inlined (the same source: the one rule of the held command's lag).
_lag = _inl(_simloop_lag.py_func)


@_inl
def _stage_state(wk, l, stage, cs):
    """The state ``z + cs k`` of lane ``l`` at an RK4 stage (``z`` itself at stage 0), an 8-tuple."""
    if stage == 0:
        return wk[0, l], wk[1, l], wk[2, l], wk[3, l], wk[4, l], wk[5, l], wk[6, l], wk[7, l]
    return (wk[0, l] + cs * wk[8, l], wk[1, l] + cs * wk[9, l], wk[2, l] + cs * wk[10, l],
            wk[3, l] + cs * wk[11, l], wk[4, l] + cs * wk[12, l], wk[5, l] + cs * wk[13, l],
            wk[6, l] + cs * wk[14, l], wk[7, l] + cs * wk[15, l])


@_inl
def _stage_ext(wk, nl, m, stage, cs, wt, s):
    """One RK4 stage of the extended model for lanes ``[0, nl)``, ``s`` s into the sample, as :func:`_stage`.

    ``m = (p, x, arm, branch)``: the 18 parameters and the 16 extensions (tuples), where the pushes
    of rows 34-36 act (m) and the branch. The torques are those applied at ``s`` behind the lag of
    ``x[14]`` s (:func:`sipfbm.engine.simloop.lag` of the command, rows 24-25, from rows 32-33).
    """
    p, x, arm, branch = m
    T = x[14]
    for l in range(nl):
        z0, z1, z2, z3, z4, z5, z6, z7 = _stage_state(wk, l, stage, cs)
        t0 = _lag(wk[_TAU, l], wk[_A, l], s, T)
        t1 = _lag(wk[_TAU + 1, l], wk[_A + 1, l], s, T)
        fin = math.isfinite(0.0 * z0 + 0.0 * z1 + 0.0 * z2 + 0.0 * z3 + 0.0 * z4 + 0.0 * z5 + 0.0 * z6
                            + 0.0 * z7 + 0.0 * t0 + 0.0 * t1)
        a0, a1, a2, a3, st = accelerations_ext(z0, z1, z2, z3, z4, z5, z6, z7, t0, t1, wk[_F, l], wk[_F + 1, l],
                                               wk[_F + 2, l], arm, p, x, branch)
        st = st if fin else _NONFINITE
        _store_stage(wk, l, st, (z4, z5, z6, z7), (a0, a1, a2, a3), wt)


@_inl
def _rk4_ext(wk, nl, m, h):
    """One held sample of ``h`` s of the extended model (one RK4 step, the lag exact), as :func:`_rk4`.

    A lane whose step is OK ends with its applied torques (rows 32-33) at ``h``, as
    :func:`sipfbm.engine.simloop.advance_ext` with ``nsub = 1``.
    """
    for l in range(nl):
        for i in range(16):
            wk[_K + i, l] = 0.0
    for stage in range(4):
        _stage_ext(wk, nl, m, stage, _RK_C[stage] * h, _RK_W[stage], _RK_C[stage] * h)
    T = m[1][14]
    for l in range(nl):
        ok = wk[_ST, l] == _OK
        for i in range(8):
            wk[i, l] = wk[i, l] + h * wk[_ACC + i, l] if ok else wk[i, l]
    for l in range(nl):
        bad = wk[_ST, l] == _OK and not _finite8(wk, 0, l)
        wk[_ST, l] = _NONFINITE if bad else wk[_ST, l]
        ok = wk[_ST, l] == _OK
        for r in range(2):
            wk[_A + r, l] = _lag(wk[_TAU + r, l], wk[_A + r, l], h, T) if ok else wk[_A + r, l]


@_jit
def step_lanes_ext(z, u, a, force, arm, plant, dt, out, status):
    """One held sample of ``dt`` s of each row of ``z``, extended model, in lockstep lanes (one thread).

    The lanes' counterpart of :func:`sipfbm.engine.simloop.advance_ext` with ``nsub = 1`` (the same
    arithmetic: :func:`sipfbm.engine.scalar_dynamics.accelerations_ext` inlined, the applied torques
    of :func:`sipfbm.engine.simloop.lag` at each stage's time), for the benchmark's lanes
    (:mod:`sipfbm.benchmark._lanes`) on a rig with model extensions.

    Parameters
    ----------
    z : numpy.ndarray, shape (N, 8)
        States at the sample's start, see :mod:`sipfbm.core.state`.
    u : numpy.ndarray, shape (N, 2)
        Commanded torques, held over the sample, N m.
    a : numpy.ndarray, shape (N, 2)
        Applied torques at the sample's start, N m; a row whose status is OK is overwritten with
        those at its end.
    force : numpy.ndarray, shape (N, 3)
        Push on each lane's pendulum during the sample, Sigma_0, N (zeros: none).
    arm : float
        Where the pushes act along the pendulum's axis, m.
    plant : tuple
        ``(p, x, branch)``: :meth:`sipfbm.Parameters.as_array` (18,), ``numpy.array(Parameters.extensions())``
        (16,) and the assembly branch (1 or -1).
    dt : float
        The sample (and RK4 step), s.
    out : numpy.ndarray, shape (N, 8)
        Receives the states at the sample's end (a row whose status is not OK: its state at the start).
    status : numpy.ndarray of int64, shape (N,)
        Receives a ``StopCode`` per row, as :func:`step_lanes`.
    """
    n = z.shape[0]
    p, x, branch = plant
    m = (_params(p), extensions_tuple(x), arm, branch)
    wk = np.zeros((ROWS_EXT, LANES))
    for lo in range(0, n, LANES):
        nl = min(LANES, n - lo)
        for l in range(nl):
            for i in range(8):
                wk[i, l] = z[lo + l, i]
            for r in range(2):
                wk[_TAU + r, l] = u[lo + l, r]
                wk[_A + r, l] = a[lo + l, r]
            for i in range(3):
                wk[_F + i, l] = force[lo + l, i]
            wk[_ST, l] = _OK
        _rk4_ext(wk, nl, m, dt)
        for l in range(nl):
            for i in range(8):
                out[lo + l, i] = wk[i, l]
            for r in range(2):
                a[lo + l, r] = wk[_A + r, l]
            status[lo + l] = int(wk[_ST, l])


@_inl
def _block_start(wk, z0, lo, nl, band):
    """A sweep block's work array at the start: the states of runs ``lo`` on, their first records."""
    for l in range(nl):
        for i in range(8):
            wk[i, l] = z0[lo + l, i]
        t = max(abs(z0[lo + l, 1]), abs(z0[lo + l, 2]))
        wk[_PEAK_TILT, l] = t
        wk[_LAST_OUT, l] = 0.0 if t > band else -1.0


@_inl
def _gain(K):
    """The (2, 8) gain as a flat 16-tuple (row by row), for the lanes' control law."""
    return (K[0, 0], K[0, 1], K[0, 2], K[0, 3], K[0, 4], K[0, 5], K[0, 6], K[0, 7],
            K[1, 0], K[1, 1], K[1, 2], K[1, 3], K[1, 4], K[1, 5], K[1, 6], K[1, 7])


@_inl
def _point(z):
    """An (8,) state as an 8-tuple."""
    return (z[0], z[1], z[2], z[3], z[4], z[5], z[6], z[7])


@_jit
def _sweep_block(wk, z0, lo, nl, n, law, limits, model, m, rec):
    """The sampled LQR runs ``lo .. lo + nl`` of a sweep, side by side in the lanes of ``wk``.

    ``law = (K as a 16-tuple, z_eq as an 8-tuple, (limit1, limit2))``, ``limits = (fall_limit,
    singularity_limit, band)``, ``model = (Table 1's parameters as a tuple, branch, dt)``; ``m`` is
    None for Table 1's rig (its step, compiled without the extensions: numba prunes the other branch)
    or the extended step's model tuple. ``rec = (code, done, peak_tilt, peak_tau, last_out)`` receives
    the runs' records at rows ``lo ..``.
    """
    Kt, zeq, lim = law
    fall_limit, singularity_limit, band = limits
    pt, branch, dt = model
    code, done, peak_tilt, peak_tau, last_out = rec
    _block_start(wk, z0, lo, nl, band)
    for k in range(n):
        _control(wk, nl, Kt, zeq, lim)
        if m is None:
            _rk4(wk, nl, pt, branch, dt)
        else:
            _rk4_ext(wk, nl, m, dt)
        _records(wk, nl, k, pt, branch, fall_limit, singularity_limit, band)
        alive = 0
        for l in range(nl):
            alive += wk[_CODE, l] == _OK
        if alive == 0:
            break
    for l in range(nl):
        code[lo + l] = int(wk[_CODE, l])
        done[lo + l] = int(wk[_DONE, l])
        peak_tilt[lo + l] = wk[_PEAK_TILT, l]
        peak_tau[lo + l] = wk[_PEAK_TAU, l]
        last_out[lo + l] = int(wk[_LAST_OUT, l])


@_jit
def sweep_linear_ext(z0, p, x, branch, dt, n, law, limits, rec):
    """:func:`sweep_linear` on a rig with model extensions (one thread, blocks of :data:`LANES` runs).

    Each run is that of :func:`sipfbm.engine.simloop.run_linear_ext` with ``nsub = 1``, no delay,
    noise, quantization nor force (the drives start at rest: applied torques 0), and its
    records are :func:`sweep_linear`'s.

    Parameters
    ----------
    z0 : numpy.ndarray, shape (N, 8)
        Initial states, see :mod:`sipfbm.core.state`.
    p : numpy.ndarray, shape (18,)
        Parameters, :meth:`sipfbm.Parameters.as_array` (SI units).
    x : numpy.ndarray, shape (16,)
        The extensions, ``numpy.array(Parameters.extensions())``.
    branch : {1, -1}
        Assembly branch.
    dt : float
        Sampling period (and RK4 step), s.
    n : int
        Samples per run.
    law : tuple of numpy.ndarray
        ``(K, z_eq, tau_limit)``: gain (2, 8), operating point (8,), torque saturation (2,), N m.
    limits : tuple of float
        ``(fall_limit, singularity_limit, band)``: tilt limit (rad), smallest ``|sin(psi2 - psi1)|``,
        settling band of the tilt (rad).
    rec : tuple of numpy.ndarray, each shape (N,)
        ``(code, done, peak_tilt, peak_tau, last_out)``, filled as :func:`sweep_linear`'s outputs
        (int64, int64, float, float, int64).
    """
    K, z_eq, tau_limit = law
    N = z0.shape[0]
    m = (_params(p), extensions_tuple(x), 0.0, branch)
    lanes_law = (_gain(K), _point(z_eq), (tau_limit[0], tau_limit[1]))
    for lo in range(0, N, LANES):
        _sweep_block(np.zeros((ROWS_EXT, LANES)), z0, lo, min(LANES, N - lo), n, lanes_law, limits,
                     (m[0], branch, dt), m, rec)
