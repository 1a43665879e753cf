"""The native vector env's step: every environment advanced, judged, rewarded and observed in one compiled call.

:func:`step_envs` (and :func:`step_envs_pushed`, the same with a knock force) runs,
for each block of :data:`LANES` environments: the action (clipped to [-1, 1], scaled, held one period with ``delay``), the RK4 of each
lane's own :class:`~sipfbm.core.params.Parameters` with the knock force of each substep
applied, as the generalized force ``J^T F`` of the point ``arm`` along the
pendulum, to the lanes marked ``pushed``; then the rules of
:mod:`sipfbm.envs._rows` that the single environment applies too: the stop code,
the reward, the sensor sample written clipped into the float32 observation; the
step count and the time limit. Lanes marked ``fresh`` have just been reset (their
new start written by the caller): they are not stepped, only observed (their
first sample of the episode), with reward 0 and no end.

The dynamics of one lane are :func:`sipfbm.engine.scalar_dynamics.accelerations`, the
one scalar implementation that every compiled path inlines (push included), so
the lanes agree with :func:`sipfbm.engine.kernels.dynamics_rows` to round-off.
The physics statuses are those of :func:`~sipfbm.engine.lockstep.step_lanes`: the first
failure of a lane is kept and the lane keeps the state before the step that failed.

**A rig with model extensions** (friction, rotor inertia, actuator lag;
:meth:`sipfbm.Parameters.extensions`) has its own kernel, :func:`step_envs_ext`, used only
then, so that Table 1's lanes above stay as they are. Its lanes share the loading, the
judging and the observing above; their physics is :func:`period_ext`: the sampled
simulator's extended RK4 step (:func:`sipfbm.engine.simloop.rk4_ext`, the extended
accelerations called, not inlined) with the actuator lag of :func:`sipfbm.engine.simloop.lag`,
exact over the held command, the applied torque carried from period to period as each
copy's state. The single environment's extended rigs run :func:`advance_row_ext`, the same
:func:`period_ext`, so that both follow one rule.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sipfbm.engine import jitcache as _jitcache
from sipfbm.engine.scalar_dynamics import accelerations, extensions_tuple, params_tuple
from sipfbm.engine.simloop import rk4_ext, lag
from sipfbm.core.stops import StopCode
from sipfbm.envs._rows import SOURCES, reward_of, row_measure, stop_code

#: Lanes per block.
LANES = 32
_Z, _K, _ACC, _TAU, _ST, _P, _ARM, _PUSH, _FRESH, _CODE, _REW = 0, 8, 16, 24, 26, 27, 45, 46, 47, 48, 49
#: Rows of a block's work array: state, stage derivative, accumulator, torque, status, 18 parameters, arm, pushed,
#: fresh, stop code, reward.
ROWS = 50

_OK = float(StopCode.OK)
_NONFINITE = float(StopCode.NONFINITE)
_RK_C = (0.0, 0.5, 0.5, 1.0)
_RK_W = (1.0 / 6.0, 2.0 / 6.0, 2.0 / 6.0, 1.0 / 6.0)

_inl = numba.njit(inline="always", error_model="numpy", cache=False)
_jit = _jitcache.njit(sources=SOURCES, nogil=True, error_model="numpy")
_par = _jitcache.njit(sources=SOURCES, nogil=True, error_model="numpy", parallel=True)

#: Entries of :func:`step_envs`'s ``settings`` (float64 array of :data:`N_SETTINGS`), see :func:`settings`.
TORQUE_LIMIT, DELAY, BRANCH, PHYSICS_DT, FALL_LIMIT, SINGULARITY_LIMIT, Q_BOUND, MAX_STEPS, FILTERED, ALPHA, \
    CONTROL_DT, COST_REF = range(12)
N_SETTINGS = 12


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
    """One RK4 stage of lanes ``[0, nl)`` without force (branch-free over lanes, as ``lockstep``'s)."""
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


@_inl
def _load(wk, lo, nl, z, action, held, P, arm, pushed, fresh, s):
    """Rows ``[lo, lo + nl)`` into the work array: state, applied torque, rig, arm, pushed, fresh."""
    for l in range(nl):
        n = lo + l
        for i in range(8):
            wk[i, l] = z[n, i]
        for i in range(2):
            a = min(max(action[n, i], -1.0), 1.0) * s[TORQUE_LIMIT]
            if s[DELAY] != 0.0 and not fresh[n]:
                a, held[n, i] = held[n, i], a
            wk[_TAU + i, l] = a
        for i in range(18):
            wk[_P + i, l] = P[n, i]
        wk[_ARM, l] = arm[n]
        wk[_PUSH, l] = 1.0 if pushed[n] else 0.0
        wk[_FRESH, l] = 1.0 if fresh[n] else 0.0


@_inl
def _judge(wk, nl, branch, s, z_eq, Q, G):
    """Stop code and reward of lanes ``[0, nl)`` into rows 48, 49 (OK and 0 for fresh lanes), branch-free."""
    for l in range(nl):
        code = stop_code(wk[0, l], wk[1, l], wk[2, l], wk[3, l], wk[_ST, l], branch, s[FALL_LIMIT],
                         s[SINGULARITY_LIMIT], s[Q_BOUND])
        r = reward_of(wk[0, l] - z_eq[0], wk[1, l] - z_eq[1], wk[2, l] - z_eq[2], wk[3, l] - z_eq[3],
                      wk[4, l] - z_eq[4], wk[5, l] - z_eq[5], wk[6, l] - z_eq[6], wk[7, l] - z_eq[7],
                      wk[_TAU, l], wk[_TAU + 1, l], Q, G, s[COST_REF])
        fresh = wk[_FRESH, l] != 0.0
        wk[_CODE, l] = _OK if fresh else code
        wk[_REW, l] = 0.0 if fresh else r


@_inl
def _advance(wk, nl, h):
    """The end of an RK4 step of lanes ``[0, nl)``: z += h acc where row 26 is OK; NONFINITE for an overflow."""
    for l in range(nl):
        ok = wk[_ST, l] == _OK
        t = 0.0
        for i in range(8):
            wk[i, l] = wk[i, l] + h * wk[_ACC + i, l] if ok else wk[i, l]
            t += 0.0 * wk[i, l]
        wk[_ST, l] = _NONFINITE if (ok and not math.isfinite(t)) else wk[_ST, l]


@_inl
def _zero_stages(wk, nl):
    for l in range(nl):
        for i in range(16):
            wk[_K + i, l] = 0.0


@_inl
def _integrate_free(wk, nl, nsub, branch, h):
    """``nsub`` RK4 steps of ``h`` s of lanes ``[0, nl)`` without force; the first failure kept in row 26."""
    for _ in range(nsub):
        _zero_stages(wk, nl)
        for stage in range(4):
            _stage_free(wk, nl, branch, _RK_C[stage] * h, _RK_W[stage])
        _advance(wk, nl, h)


@_inl
def _integrate(wk, nl, force, branch, h):
    """As :func:`_integrate_free`, one step per row of ``force``, that force on the lanes marked pushed."""
    any_push = False
    for l in range(nl):
        any_push = any_push or wk[_PUSH, l] != 0.0
    for sub in range(force.shape[0]):
        f = force[sub]
        push = any_push and (f[0] != 0.0 or f[1] != 0.0 or f[2] != 0.0)
        _zero_stages(wk, nl)
        for stage in range(4):
            if push:
                _stage_pushed(wk, nl, branch, _RK_C[stage] * h, _RK_W[stage], f[0], f[1], f[2])
            else:
                _stage_free(wk, nl, branch, _RK_C[stage] * h, _RK_W[stage])
        _advance(wk, nl, h)


@_inl
def _finish(wk, lo, nl, z, fresh, noise, y_prev, v, steps, s, consts, y, obs, reward, terminated, truncated,
            codes):
    """After the physics: stop codes and rewards, then each row's state, step count, observation and outputs."""
    z_eq, Q, G, qsteps, low, high = consts
    _judge(wk, nl, int(s[BRANCH]), s, z_eq, Q, G)
    for l in range(nl):
        n = lo + l
        if not fresh[n]:
            for i in range(8):
                z[n, i] = wk[i, l]
            steps[n] += 1
        row_measure(z, n, qsteps, noise, s[FILTERED] != 0.0, s[ALPHA], s[CONTROL_DT], fresh[n], y_prev, v, y,
                    low, high, obs)
        code = wk[_CODE, l]
        reward[n] = wk[_REW, l]
        codes[n] = int(code)
        terminated[n] = code != _OK
        truncated[n] = code == _OK and steps[n] >= s[MAX_STEPS]


@_jit
def _env_block(lo, nl, z, action, held, P, arm, pushed, fresh, force, noise, y_prev, v, steps, s, consts, y,
               obs, reward, terminated, truncated, codes):
    """:func:`step_envs` for rows ``[lo, lo + nl)`` in one work array (its shape known to the compiler)."""
    wk = np.zeros((ROWS, LANES))
    _load(wk, lo, nl, z, action, held, P, arm, pushed, fresh, s)
    _integrate_free(wk, nl, force.shape[0], int(s[BRANCH]), s[PHYSICS_DT])
    _finish(wk, lo, nl, z, fresh, noise, y_prev, v, steps, s, consts, y, obs, reward, terminated, truncated, codes)


@_jit
def _env_block_pushed(lo, nl, z, action, held, P, arm, pushed, fresh, force, noise, y_prev, v, steps, s, consts, y,
                      obs, reward, terminated, truncated, codes):
    """:func:`step_envs_pushed` for rows ``[lo, lo + nl)``."""
    wk = np.zeros((ROWS, LANES))
    _load(wk, lo, nl, z, action, held, P, arm, pushed, fresh, s)
    _integrate(wk, nl, force, int(s[BRANCH]), s[PHYSICS_DT])
    _finish(wk, lo, nl, z, fresh, noise, y_prev, v, steps, s, consts, y, obs, reward, terminated, truncated, codes)


@_par
def step_envs_pushed(z, action, held, P, arm, pushed, fresh, force, noise, y_prev, v, steps, s, consts, y,
                     obs, reward, terminated, truncated, codes):
    """:func:`step_envs` with the knock force ``force`` on the lanes marked ``pushed``.

    A second kernel so that the dynamics with a push are compiled only when a knock is asked for.

    Parameters
    ----------
    z, action, held, P, arm, pushed, fresh, noise, y_prev, v, steps, s, consts, y, obs, reward, terminated, \
truncated, codes :
        As :func:`step_envs`.
    force : numpy.ndarray, shape (nsub, 3)
        The knock force (Fx, Fy, Fz) in Sigma_0 held over each of the period's RK4 steps, N.
    """
    n = z.shape[0]
    nblocks = (n + LANES - 1) // LANES
    for b in numba.prange(nblocks):
        lo = b * LANES
        _env_block_pushed(lo, min(LANES, n - lo), z, action, held, P, arm, pushed, fresh, force, noise, y_prev, v,
                          steps, s, consts, y, obs, reward, terminated, truncated, codes)


@_par
def step_envs(z, action, held, P, arm, pushed, fresh, force, noise, y_prev, v, steps, s, consts, y,
              obs, reward, terminated, truncated, codes):
    """One control period of every environment of the native vector env (see the module docstring).

    Parameters
    ----------
    z : numpy.ndarray, shape (N, 8)
        States, see :mod:`sipfbm.core.state` (updated in place; a lane whose step failed keeps the
        state before the RK4 step that failed).
    action : numpy.ndarray, shape (N, 2)
        Finite actions (torques over the torque limit; clipped here to [-1, 1]), float64.
    held : numpy.ndarray, shape (N, 2)
        With ``delay``: the torque of the previous action, N m (swapped in place with this one's).
    P : numpy.ndarray, shape (N, 18)
        Each lane's parameters, :meth:`sipfbm.Parameters.as_array` (SI units).
    arm : numpy.ndarray, shape (N,)
        Each lane's point of the knock force, m from the universal joint along the pendulum.
    pushed : numpy.ndarray of bool, shape (N,)
        The lanes that feel ``force`` in :func:`step_envs_pushed` (the others feel none).
    fresh : numpy.ndarray of bool, shape (N,)
        Lanes reset before this call: not stepped, observed as an episode's first sample.
    force : numpy.ndarray, shape (nsub, 3)
        The knock force (Fx, Fy, Fz) in Sigma_0 over each of the period's RK4 steps, N: here only its
        number of rows (RK4 steps per period) is read; :func:`step_envs_pushed` applies it.
    noise : numpy.ndarray, shape (N, 4)
        Angle noise of this sample, rad.
    y_prev, v : numpy.ndarray, shape (N, 4)
        The rate filter's memory (updated in place).
    steps : numpy.ndarray of int64, shape (N,)
        Control steps of each lane's episode (incremented in place, fresh lanes excepted).
    s : numpy.ndarray, shape (N_SETTINGS,)
        The settings (:func:`settings`).
    consts : tuple of numpy.ndarray
        ``(z_eq (8,), Q (8, 8), G (2, 2), quantization steps (4,) rad, low (8,), high (8,))``.
    y : numpy.ndarray, shape (N, 8)
        Receives the measurements (float64, unclipped).
    obs : numpy.ndarray of float32, shape (N, 8)
        Receives the observations.
    reward : numpy.ndarray, shape (N,)
        Receives the rewards.
    terminated, truncated : numpy.ndarray of bool, shape (N,)
        Receive the episode ends.
    codes : numpy.ndarray of int64, shape (N,)
        Receives each lane's ``StopCode`` (OK: the episode goes on).
    """
    n = z.shape[0]
    nblocks = (n + LANES - 1) // LANES
    for b in numba.prange(nblocks):
        lo = b * LANES
        _env_block(lo, min(LANES, n - lo), z, action, held, P, arm, pushed, fresh, force, noise, y_prev, v, steps,
                   s, consts, y, obs, reward, terminated, truncated, codes)


@_jit
def observe_envs(z, rows, noise, y_prev, v, s, consts, y, obs):
    """The first samples of episodes: :func:`sipfbm.envs._rows.row_measure` of ``rows`` into their rows of ``obs``.

    Parameters
    ----------
    z : numpy.ndarray, shape (N, 8)
        True states.
    rows : numpy.ndarray of int, shape (M,)
        The rows to observe (each the first sample of its episode: rate estimates start at zero).
    noise : numpy.ndarray, shape (N, 4)
        Angle noise of this sample, rad.
    y_prev, v : numpy.ndarray, shape (N, 4)
        The rate filter's memory (updated in place).
    s : numpy.ndarray, shape (N_SETTINGS,)
        The settings (:func:`settings`).
    consts : tuple of numpy.ndarray
        As :func:`step_envs`.
    y : numpy.ndarray, shape (N, 8)
        Receives the measurements (float64, unclipped).
    obs : numpy.ndarray of float32, shape (N, 8)
        Receives the observations.
    """
    _, _, _, qsteps, low, high = consts
    for n in rows:
        row_measure(z, n, qsteps, noise, s[FILTERED] != 0.0, s[ALPHA], s[CONTROL_DT], True, y_prev, v, y, low, high,
                    obs)


def settings(config, branch: int, singularity_limit: float, q_bound: float) -> np.ndarray:
    """The ``settings`` array of :func:`step_envs` for an environment's configuration.

    Parameters
    ----------
    config : sipfbm.envs.EnvConfig
        The environment's settings.
    branch : {1, -1}
        Assembly branch.
    singularity_limit : float
        Smallest |sin(psi2 - psi1)|.
    q_bound : float
        Bound on |q1|, |q2|, rad.

    Returns
    -------
    numpy.ndarray, shape (N_SETTINGS,)
    """
    s = np.zeros(N_SETTINGS)
    sens = config.sensors
    s[TORQUE_LIMIT], s[DELAY], s[BRANCH], s[PHYSICS_DT] = config.torque_limit, config.delay, branch, config.physics_dt
    s[FALL_LIMIT], s[SINGULARITY_LIMIT], s[Q_BOUND], s[MAX_STEPS] = (config.fall_limit, singularity_limit, q_bound,
                                                                     config.max_steps)
    s[FILTERED], s[ALPHA], s[CONTROL_DT] = sens.velocity == "filtered", sens.alpha(config.control_dt), config.control_dt
    s[COST_REF] = config.cost_ref
    return s


# ----------------------------------------------------------------- rigs with model extensions
@_inl
def period_ext(y, ua, force, on, arm, pt, xt, branch, clock):
    """One control period of the extended model: the command held, one RK4 step per row of ``force``, the lag exact.

    The steps are those of :func:`sipfbm.engine.simloop.advance_ext` (the ``j``-th starts ``j h`` s into the
    period, its stages see the applied torque of their own time), with the force of row ``j``
    (times ``on``) during step ``j``; the applied torque at the end is :func:`sipfbm.engine.simloop.lag`
    over the whole period ``dt``. On a failed step the state is the one before it and the applied
    torque is unchanged.

    Parameters
    ----------
    y : tuple of 8 float
        State at the period's start, see :mod:`sipfbm.core.state`.
    ua : tuple of 4 float
        ``(u0, u1, a0, a1)``: the commanded torques, held, and the applied torques at the start, N m.
    force : numpy.ndarray, shape (nsub, 3)
        Force on the pendulum in Sigma_0 during each RK4 step, N.
    on : float
        1.0 for a lane that feels ``force``, 0.0 for one that does not.
    arm : float
        Where the force acts along the pendulum's axis, m.
    pt : tuple of 18 float
        The parameters (:func:`sipfbm.engine.scalar_dynamics.params_tuple`).
    xt : tuple of 16 float
        The extensions (:func:`sipfbm.engine.scalar_dynamics.extensions_tuple`; ``xt[14]`` is ``T_act``, s).
    branch : int
        Assembly branch, +1 or -1.
    clock : tuple of 2 float
        ``(h, dt)``: the RK4 step and the period, s (``dt = nsub h``).

    Returns
    -------
    tuple
        ``(y_end, a0_end, a1_end, status)``: the state (8-tuple), the applied torques (N m) and a
        ``StopCode`` value as a float.
    """
    u0, u1, a0, a1 = ua
    h, dt = clock
    st = _OK
    for j in range(force.shape[0]):
        ynew, st = rk4_ext(y, h, j * h, u0, u1, a0, a1, on * force[j, 0], on * force[j, 1], on * force[j, 2],
                            arm, pt, xt, branch)
        if st != _OK:
            break
        y = ynew
    if st == _OK:
        return y, lag(u0, a0, dt, xt[14]), lag(u1, a1, dt, xt[14]), st
    return y, a0, a1, st


@_jit
def advance_row_ext(z, u, a, force, arm, p, x, branch, clock, out):
    """:func:`period_ext` of one state (the single environment's extended rigs): a ``StopCode`` value.

    Parameters
    ----------
    z : numpy.ndarray, shape (8,)
        State at the period's start.
    u : numpy.ndarray, shape (2,)
        Commanded torques, held over the period, N m.
    a : numpy.ndarray, shape (2,)
        Applied torques at the period's start, N m; overwritten with those at its end (when OK).
    force : numpy.ndarray, shape (nsub, 3)
        Force on the pendulum during each RK4 step, Sigma_0, N.
    arm : float
        Where it acts along the pendulum's axis, m.
    p : numpy.ndarray, shape (18,)
        ``Parameters.as_array()``.
    x : numpy.ndarray, shape (16,)
        ``Parameters.extensions()``.
    branch : {1, -1}
        Assembly branch.
    clock : tuple of 2 float
        ``(h, dt)``: the RK4 step and the period, s.
    out : numpy.ndarray, shape (8,)
        Receives the state at the period's end, or before the RK4 step that failed.

    Returns
    -------
    int
    """
    y = (z[0], z[1], z[2], z[3], z[4], z[5], z[6], z[7])
    y, a0, a1, st = period_ext(y, (u[0], u[1], a[0], a[1]), force, 1.0, arm, params_tuple(p), extensions_tuple(x),
                               branch, clock)
    for i in range(8):
        out[i] = y[i]
    a[0] = a0
    a[1] = a1
    return int(st)


@_inl
def _integrate_ext(wk, lo, nl, force, X, applied, s):
    """:func:`period_ext` of the lanes of ``[0, nl)`` not fresh: state and status into ``wk``, ``applied`` updated."""
    clock = (s[PHYSICS_DT], s[CONTROL_DT])
    branch = int(s[BRANCH])
    for l in range(nl):
        n = lo + l
        wk[_ST, l] = _OK
        if wk[_FRESH, l] != 0.0:
            continue
        y = (wk[0, l], wk[1, l], wk[2, l], wk[3, l], wk[4, l], wk[5, l], wk[6, l], wk[7, l])
        ua = (wk[_TAU, l], wk[_TAU + 1, l], applied[n, 0], applied[n, 1])
        y, a0, a1, st = period_ext(y, ua, force, wk[_PUSH, l], wk[_ARM, l], _lane_params(wk, l),
                                   extensions_tuple(X[n]), branch, clock)
        for i in range(8):
            wk[i, l] = y[i]
        wk[_ST, l] = st
        applied[n, 0] = a0
        applied[n, 1] = a1


@_jit
def _env_block_ext(lo, nl, action, force, s, consts, lanes, outs):
    """:func:`step_envs_ext` for rows ``[lo, lo + nl)`` in one work array."""
    z, held, P, arm, pushed, fresh, noise, y_prev, v, steps, X, applied = lanes
    y, obs, reward, terminated, truncated, codes = outs
    wk = np.zeros((ROWS, LANES))
    _load(wk, lo, nl, z, action, held, P, arm, pushed, fresh, s)
    _integrate_ext(wk, lo, nl, force, X, applied, s)
    _finish(wk, lo, nl, z, fresh, noise, y_prev, v, steps, s, consts, y, obs, reward, terminated, truncated, codes)


@_par
def step_envs_ext(action, force, s, consts, lanes, outs):
    """:func:`step_envs` (and :func:`step_envs_pushed`) for rigs with model extensions, one lag state per copy.

    The action, the stop code, the reward and the observation are those of :func:`step_envs`
    (the reward weighs the command held over the period); the physics is :func:`period_ext`
    with each copy's parameters and extensions, the knock force on the copies marked pushed.

    Parameters
    ----------
    action : numpy.ndarray, shape (N, 2)
        As :func:`step_envs`.
    force : numpy.ndarray, shape (nsub, 3)
        The knock force of each RK4 step, N (zeros: no knock).
    s : numpy.ndarray, shape (N_SETTINGS,)
        The settings (:func:`settings`).
    consts : tuple of numpy.ndarray
        As :func:`step_envs`.
    lanes : tuple of numpy.ndarray
        ``(z, held, P, arm, pushed, fresh, noise, y_prev, v, steps, X, applied)``: the arrays of
        :func:`step_envs` of those names, then ``X`` (N, 16), each copy's
        :meth:`sipfbm.Parameters.extensions`, and ``applied`` (N, 2), each copy's applied torque
        at the period's start, N m (updated in place; fresh copies are not stepped).
    outs : tuple of numpy.ndarray
        ``(y, obs, reward, terminated, truncated, codes)``, as :func:`step_envs`.
    """
    n = lanes[0].shape[0]
    nblocks = (n + LANES - 1) // LANES
    for b in numba.prange(nblocks):
        lo = b * LANES
        _env_block_ext(lo, min(LANES, n - lo), action, force, s, consts, lanes, outs)
