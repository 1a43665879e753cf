"""Compiled pieces of the sampled-data simulator (numba): the fast LQR loop."""

from __future__ import annotations

import numba
import numpy as np

from ._events import check_events
from ._kernels import STATUS_OK, dynamics_core, new_work
from ._sensing import measure

_jit = numba.njit(cache=True, nogil=True)


@_jit
def run_linear(z0, p, branch, dt, nsub, K, z_eq, tau_limit, delay, steps, noise, filtered, alpha,
               force, arm, fall_limit, singularity_limit, Z, TAU, Y):
    """Sampled LQR loop with zero-order hold, entirely compiled.

    Each sample k: measure y_k, tau = clip(-K (y_k - z_eq)), optionally delayed
    by one sample, held while the plant advances ``nsub`` RK4 steps of
    ``dt / nsub`` under the force ``force[k]`` at the pendulum point ``arm``.
    Fills Z (n+1, 8), TAU (n, 2), Y (n, 8). Returns (samples done, code).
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
    M, R, Jb, Jz, Mbar, Lc, bw, rho, rhod, c, g, a, rhs, yw, qdd, zc, zs, kk, acc = new_work()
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
        dynamics_core(zrow, trow, frow, arm, p, branch, dt / nsub, nsub, orow, st,
                      M, R, Jb, Jz, Mbar, Lc, bw, rho, rhod, c, g, a, rhs, yw, qdd, zc, zs, kk, acc)
        if st[0] != STATUS_OK:
            return k, st[0]
        for i in range(8):
            z[i] = orow[0, i]
            Z[k + 1, i] = z[i]
        code = check_events(z, p, branch, fall_limit, singularity_limit, beta)
        if code != STATUS_OK:
            return k + 1, code
    return n, STATUS_OK
