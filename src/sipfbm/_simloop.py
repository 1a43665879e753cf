"""Compiled pieces of the sampled-data simulator (numba): the fast LQR loop."""

from __future__ import annotations

import numpy as np

from . import _jitcache
from ._events import check_events
from ._kernels import STATUS_OK, dynamics_core
from ._sensing import measure

_jit = _jitcache.njit(nogil=True, error_model="numpy")


@_jit
def run_linear(z0, p, branch, dt, nsub, K, z_eq, tau_limit, delay, steps, noise, filtered, alpha,
               force, arm, fall_limit, singularity_limit, Z, TAU, Y):
    """Sampled LQR loop with zero-order hold, entirely compiled.

    Each sample k: measure y_k, tau = clip(-K (y_k - z_eq)), optionally delayed
    by one sample, held while the plant advances ``nsub`` RK4 steps of
    ``dt / nsub`` under the force ``force[k]`` at the pendulum point ``arm``.
    The run has ``n = force.shape[0]`` samples. States are in the order of
    :mod:`sipfbm.state` (rad, rad/s).

    Parameters
    ----------
    z0 : numpy.ndarray, shape (8,)
        Initial state.
    p : numpy.ndarray, shape (18,)
        Parameters, :meth:`sipfbm.Parameters.as_array` (SI units).
    branch : {1, -1}
        Assembly branch of the five-bar.
    dt : float
        Sampling period of the controller, s.
    nsub : int
        RK4 steps of the plant per sample, >= 1.
    K : numpy.ndarray, shape (2, 8)
        State-feedback gain, N m per unit of the state.
    z_eq : numpy.ndarray, shape (8,)
        Operating point of the feedback.
    tau_limit : numpy.ndarray, shape (2,)
        Torque saturation of each joint, N m (``inf`` for none).
    delay : bool
        Apply each torque one sample late (the first sample applies zero).
    steps : numpy.ndarray, shape (4,)
        Encoder quantization step of each angle, rad (0: exact); see
        :func:`sipfbm._sensing.measure`.
    noise : numpy.ndarray, shape (n, 4)
        Angle noise of each sample, rad.
    filtered : bool
        Estimate the rates by a filtered difference (else measure them exactly).
    alpha : float
        Gain of that filter, :func:`sipfbm.sensors.filter_gain`.
    force : numpy.ndarray, shape (n, 3)
        Force on the pendulum in Sigma_0 during each sample, N.
    arm : float
        Where it acts: distance along the pendulum's axis from its base, m.
    fall_limit : float
        The run stops (``StopCode.FELL``) when ``|phi|`` or ``|theta|`` exceeds this, rad.
    singularity_limit : float
        The run stops (``StopCode.NEAR_SINGULAR``) when ``|sin(psi2 - psi1)|`` falls below this.
    Z : numpy.ndarray, shape (n + 1, 8)
        Output: the state at each sample time, ``Z[0] = z0``.
    TAU : numpy.ndarray, shape (n, 2)
        Output: the torque applied during each sample, N m.
    Y : numpy.ndarray, shape (n, 8)
        Output: the measurement at each sample.

    Returns
    -------
    done : int
        Samples done; rows ``Z[:done + 1]``, ``TAU[:done]``, ``Y[:done]`` (at
        least) are filled.
    code : int
        A :class:`sipfbm.stops.StopCode` value: ``OK`` when all ``n`` samples
        ran, else the event or the kernel status that stopped the run.
    """
    n = force.shape[0]
    z = z0.copy()
    y = np.empty(8)
    y_prev = np.empty(4)
    v = np.empty(4)
    u = np.empty(2)
    tau_prev = np.zeros(2)
    zrow = np.empty((1, 8))
    trow = np.empty((1, 2))
    frow = np.empty((1, 3))
    orow = np.empty((1, 8))
    st = np.zeros(1, dtype=np.int64)
    beta = np.empty(2)
    for i in range(8):
        Z[0, i] = z[i]
    for k in range(n):
        measure(z, steps, noise[k], filtered, alpha, dt, k == 0, y_prev, v, y)
        for i in range(8):
            Y[k, i] = y[i]
        for r in range(2):
            s = 0.0
            for j in range(8):
                s -= K[r, j] * (y[j] - z_eq[j])
            u[r] = min(max(s, -tau_limit[r]), tau_limit[r])
        for r in range(2):
            if delay:
                trow[0, r] = tau_prev[r]
                tau_prev[r] = u[r]
            else:
                trow[0, r] = u[r]
            TAU[k, r] = trow[0, r]
        for i in range(8):
            zrow[0, i] = z[i]
        for i in range(3):
            frow[0, i] = force[k, i]
        dynamics_core(zrow, trow, frow, arm, p, branch, dt / nsub, nsub, orow, st)
        if st[0] != STATUS_OK:
            return k, st[0]
        for i in range(8):
            z[i] = orow[0, i]
            Z[k + 1, i] = z[i]
        code = check_events(z, p, branch, fall_limit, singularity_limit, beta)
        if code != STATUS_OK:
            return k + 1, code
    return n, STATUS_OK
