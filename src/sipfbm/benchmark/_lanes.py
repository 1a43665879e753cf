"""The benchmark's closed loop of many LQR runs in lockstep (numba), with sensor and actuator effects.

:func:`run_lanes` runs ``N`` sampled LQR loops on one plant side by side: at
each sample it measures every lane (:func:`sipfbm.engine.sensing.measure`), computes
the clipped command ``u = clip(-K (y - z_eq))``, passes it through the lane's
actuator (:class:`sipfbm.benchmark.actuator.Actuator`'s rule: a delay of
``delay`` samples, additive torque noise), and advances all lanes one RK4 step:

* Table 1's model (no model extension): by :func:`sipfbm.engine.lockstep.step_lanes`
  (SIMD lanes, numba's threads), or by :func:`sipfbm.engine.kernels.dynamics_rows` in
  the samples where a knock pushes the pendulum;
* a plant with model extensions (friction, rotor inertia, the actuator lag ``T_act``):
  by :func:`sipfbm.engine.lockstep.step_lanes_ext` (the simulator's held sample, the lag exact,
  the knocks included), each lane's applied torque carried from sample to sample
  (the drives start at rest).

The events and records are those of :func:`sipfbm.engine.lockstep.sweep_linear`, so
that both feed one result format.
"""

from __future__ import annotations

import numpy as np

from sipfbm.engine import jitcache as _jitcache
from sipfbm.engine.events import check_events
from sipfbm.engine.kernels import STATUS_OK, dynamics_rows, new_work
from sipfbm.engine.lockstep import step_lanes
from sipfbm.engine.sensing import measure
from sipfbm.engine.lockstep import step_lanes_ext

_jit = _jitcache.njit(nogil=True)

@_jit
def _command(k, z, K, z_eq, tau_limit, steps, noise, filtered, alpha, dt, delay, torque_noise,
             alive, y_prev, v, queue, y, tau, peak_tau):
    """Measurement, command and actuator of every lane at sample ``k``: the torques into ``tau`` (N, 2)."""
    kn = k if noise.shape[0] > 1 else 0
    kt = k if torque_noise.shape[0] > 1 else 0
    for l in range(z.shape[0]):
        if not alive[l]:
            tau[l, 0] = 0.0
            tau[l, 1] = 0.0
            continue
        measure(z[l], steps[l], noise[kn, l], filtered[l], alpha[l], dt, k == 0, y_prev[l], v[l], y)
        m = delay[l] + 1
        for r in range(2):
            s = 0.0
            for j in range(8):
                s -= K[r, j] * (y[j] - z_eq[j])
            u = min(max(s, -tau_limit[r]), tau_limit[r])
            peak_tau[l] = max(peak_tau[l], abs(u))
            queue[l, k % m, r] = u
            d = queue[l, (k - delay[l]) % m, r] if k >= delay[l] else 0.0  # u_{k - delay}
            tau[l, r] = d + torque_noise[kt, l, r]


@_jit
def _record(k, z, out, status, p, branch, fall_limit, singularity_limit, band, alive, code, done,
            peak_tilt, last_out, peak_tau, peak_before, beta):
    """After the step of sample ``k``: stop codes, samples done, peaks, last sample outside the band."""
    for l in range(z.shape[0]):
        if not alive[l]:
            continue
        if status[l] != STATUS_OK:
            code[l] = status[l]
            done[l] = k
            peak_tau[l] = peak_before[l]  # the failed step's command does not count (as sweep_linear)
            alive[l] = False
            continue
        for i in range(8):
            z[l, i] = out[l, i]
        tilt = max(abs(z[l, 1]), abs(z[l, 2]))
        peak_tilt[l] = max(peak_tilt[l], tilt)
        if tilt > band:
            last_out[l] = k + 1
        done[l] = k + 1
        ev = check_events(z[l], p, branch, fall_limit, singularity_limit, beta)
        if ev != STATUS_OK:
            code[l] = ev
            alive[l] = False


@_jit
def _step_pushed(z, tau, force, arm, p, branch, dt, out, status, work):
    """One RK4 step of every lane under the knock forces ``force`` (N, 3)."""
    dynamics_rows(z, tau, force, arm, p, branch, dt, 1, out, status, work)


def run_lanes(z0, p, branch, dt, n, K, z_eq, tau_limit, *, steps, noise, filtered, alpha, delay,
              torque_noise, force, force_rows, arm, fall_limit, singularity_limit, band, x=None):
    """Run ``N`` sampled LQR loops on the plant ``p`` side by side; their records.

    Parameters
    ----------
    z0 : numpy.ndarray, shape (N, 8)
        Initial states (:mod:`sipfbm.core.state`), rad, rad/s.
    p : numpy.ndarray, shape (18,)
        The plant, ``Parameters.as_array()``.
    branch : {1, -1}
        Assembly branch.
    dt : float
        Sample period and RK4 step, s.
    n : int
        Samples per run.
    K, z_eq, tau_limit : numpy.ndarray
        Gain (2, 8), set point (8,), clip of the command (2,), N m.
    steps : numpy.ndarray, shape (N, 4)
        Encoder steps, rad (0: exact).
    noise : numpy.ndarray, shape (n, N, 4) or (1, N, 4)
        Angle noise per sample (one row: the same every sample), rad.
    filtered : numpy.ndarray of bool, shape (N,)
        Filtered-difference rate estimates (else the true rates).
    alpha : numpy.ndarray, shape (N,)
        Gains of that filter.
    delay : numpy.ndarray of int64, shape (N,)
        Actuation delays, samples, in ``[0, MAX_DELAY]``.
    torque_noise : numpy.ndarray, shape (n, N, 2) or (1, N, 2)
        Added to the torque commanded to the plant, N m.
    force : numpy.ndarray, shape (F, N, 3)
        Knock forces of the pushed samples, N.
    force_rows : numpy.ndarray of int64, shape (n,)
        The row of ``force`` of each sample (-1: no knock in it).
    arm : float
        Where the knocks act along the pendulum, m.
    fall_limit, singularity_limit, band : float
        Tilt limit (rad), singularity limit, tilt band of ``last_out`` (rad).
    x : numpy.ndarray, shape (16,), optional
        The plant's model extensions, ``numpy.array(Parameters.extensions())``; None (Table 1's
        model) runs Table 1's kernels.

    Returns
    -------
    dict of numpy.ndarray, each shape (N,)
        ``code``, ``done``, ``peak_tilt`` (rad), ``peak_tau`` (largest commanded ``|u_i|``, N m), ``last_out``.
    """
    N = z0.shape[0]
    z = np.ascontiguousarray(z0, dtype=float).copy()
    out = np.empty_like(z)
    status = np.zeros(N, dtype=np.int64)
    tau = np.zeros((N, 2))
    queue = np.zeros((N, int(delay.max()) + 1, 2))
    rec = {"code": np.zeros(N, dtype=np.int64), "done": np.zeros(N, dtype=np.int64),
           "peak_tilt": np.maximum(np.abs(z[:, 1]), np.abs(z[:, 2])), "peak_tau": np.zeros(N)}
    rec["last_out"] = np.where(rec["peak_tilt"] > band, 0, -1).astype(np.int64)
    alive = np.ones(N, dtype=np.bool_)
    y_prev, v, y = np.zeros((N, 4)), np.zeros((N, 4)), np.empty(8)
    peak_before = np.zeros(N)
    beta = np.empty(2)
    if x is None:
        _loop(n, z, out, status, tau, K, z_eq, tau_limit, steps, noise, filtered, alpha, dt, delay,
              torque_noise, alive, y_prev, v, queue, y, force, force_rows, arm, p, branch, fall_limit,
              singularity_limit, band, rec["code"], rec["done"], rec["peak_tilt"], rec["last_out"],
              rec["peak_tau"], peak_before, beta, new_work())
        return rec
    lanes = (z, out, status, tau, alive, peak_before, beta)
    sense = (steps, noise, filtered, alpha, delay, torque_noise, y_prev, v, queue, y)
    plant = (p, np.ascontiguousarray(x, dtype=float), branch, arm, force, force_rows)
    law = (K, z_eq, tau_limit, dt, fall_limit, singularity_limit, band)
    _loop_ext(n, lanes, sense, plant, law,
              (rec["code"], rec["done"], rec["peak_tilt"], rec["last_out"], rec["peak_tau"]))
    return rec


@_jit
def _loop(n, z, out, status, tau, K, z_eq, tau_limit, steps, noise, filtered, alpha, dt, delay,
          torque_noise, alive, y_prev, v, queue, y, force, force_rows, arm, p, branch, fall_limit,
          singularity_limit, band, code, done, peak_tilt, last_out, peak_tau, peak_before, beta, work):
    """The samples of :func:`run_lanes` on Table 1's model, compiled whole (the GIL is released for the whole chunk)."""
    for k in range(n):
        peak_before[:] = peak_tau
        _command(k, z, K, z_eq, tau_limit, steps, noise, filtered, alpha, dt, delay, torque_noise,
                 alive, y_prev, v, queue, y, tau, peak_tau)
        if force_rows[k] >= 0:
            _step_pushed(z, tau, force[force_rows[k]], arm, p, branch, dt, out, status, work)
        else:
            step_lanes(z, tau, p, branch, dt, 1, out, status)
        _record(k, z, out, status, p, branch, fall_limit, singularity_limit, band, alive, code, done,
                peak_tilt, last_out, peak_tau, peak_before, beta)
        if not alive.any():
            break


@_jit
def _loop_ext(n, lanes, sense, plant, law, rec):
    """The samples of :func:`run_lanes` on a plant with model extensions, compiled whole.

    Parameters
    ----------
    n : int
        Samples.
    lanes : tuple
        ``(z, out, status, tau, alive, peak_before, beta)``: :func:`run_lanes`'s work arrays.
    sense : tuple
        ``(steps, noise, filtered, alpha, delay, torque_noise, y_prev, v, queue, y)``: the sensors' and the
        actuator's arrays, as :func:`_command` takes them.
    plant : tuple
        ``(p, x, branch, arm, force, force_rows)``: parameters (18,), extensions (16,), branch, where the
        knocks act (m), their forces (F, N, 3) and the row of each sample (-1: none).
    law : tuple
        ``(K, z_eq, tau_limit, dt, fall_limit, singularity_limit, band)``.
    rec : tuple of numpy.ndarray
        ``(code, done, peak_tilt, last_out, peak_tau)``, each (N,).
    """
    z, out, status, tau, alive, peak_before, beta = lanes
    steps, noise, filtered, alpha, delay, torque_noise, y_prev, v, queue, y = sense
    p, x, branch, arm, force, force_rows = plant
    K, z_eq, tau_limit, dt, fall_limit, singularity_limit, band = law
    code, done, peak_tilt, last_out, peak_tau = rec
    N = z.shape[0]
    applied = np.zeros((N, 2))  # the drives start at rest
    none = np.zeros((N, 3))
    for k in range(n):
        peak_before[:] = peak_tau
        _command(k, z, K, z_eq, tau_limit, steps, noise, filtered, alpha, dt, delay, torque_noise,
                 alive, y_prev, v, queue, y, tau, peak_tau)
        push = force[force_rows[k]] if force_rows[k] >= 0 else none
        step_lanes_ext(z, tau, applied, push, arm, (p, x, branch), dt, out, status)
        _record(k, z, out, status, p, branch, fall_limit, singularity_limit, band, alive, code, done,
                peak_tilt, last_out, peak_tau, peak_before, beta)
        if not alive.any():
            break
