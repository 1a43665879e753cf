"""The simulator's paths for a rig with model extensions (friction, rotor inertia, actuator lag).

:func:`sipfbm.sim.simulation.simulate` comes here only when ``model.params.extended``; Table 1's
model never does, so its runs are exactly what they were. What is simulated:

======================  =======================================  ===================================
path                    friction, rotor inertia                  actuator lag ``T_act``
======================  =======================================  ===================================
sampled, ``fast``       yes (RK4, :mod:`sipfbm.engine.simloop`)  yes, exact over each held sample
sampled, ``reference``  yes (``solve_ivp`` DOP853)               yes, exact (closed form in the rhs)
continuous, LQR, fast   yes (:mod:`sipfbm.engine.continuous`)    yes, two more integrator states
continuous, other       refused                                  refused
======================  =======================================  ===================================

The logged torque (``Trajectory.tau``) is the command, what a rig's log holds; with a lag
the applied torque trails it.
"""

from __future__ import annotations

import numpy as np

from sipfbm.core.errors import SettingsError
from sipfbm.core.stops import StopCode


def check_extended(model, dt, method: str, linear: bool) -> None:
    """Refuse an extended rig on a path that does not simulate its extensions, naming the field.

    Parameters
    ----------
    model : SIPFBM
        The model (``model.params.extended`` is True).
    dt : float or None
        Sampling period, s (None: continuous control).
    method : str
        The simulator's method.
    linear : bool
        Whether the controller is a plain LQRController.

    Raises
    ------
    SettingsError
        Continuous control of an extended rig by another controller than an LQRController, or with
        ``method`` other than "fast".
    """
    if dt is not None:
        return
    if not (linear and method == "fast"):
        raise SettingsError(
            f"continuous control (dt=None) of a rig with model extensions "
            f"({', '.join(model.params.extensions_set())}) needs an LQRController and method='fast'; "
            "give a sampling period dt for other controllers", ("dt", "method"))


def sampled(model, controller, z0, dt, n, delay, steps, noise, filtered, alpha, force, arm, fall_limit,
            singularity_limit, method, substeps, rtol, atol, Z, TAU, Y, linear) -> tuple[int, int]:
    """The sampled run of an extended rig into ``Z``, ``TAU``, ``Y``: ``(done, code)`` as ``simloop.run_linear``.

    Parameters
    ----------
    model, controller, z0, dt, n, delay, steps, noise, filtered, alpha, force, arm, fall_limit, \
singularity_limit, method, substeps, rtol, atol, Z, TAU, Y :
        As in :func:`sipfbm.sim.simulation._sampled_python`.
    linear : bool
        A plain LQRController (the whole loop is compiled).

    Returns
    -------
    (int, int)
        Samples done and a :class:`~sipfbm.core.stops.StopCode` value.
    """
    from sipfbm.engine import simloop as _simloop

    p, x = model.parameter_array, np.array(model.params.extensions())
    if method == "fast" and linear:
        A = np.zeros((n + 1, 2))
        done, code = _simloop.run_linear_ext(z0, p, x, model.branch, dt, substeps, controller.K,
                                             controller.z_eq, controller.tau_limit, delay, steps, noise,
                                             filtered, alpha, force, arm, fall_limit, singularity_limit, Z,
                                             TAU, Y, A)
        return int(done), int(code)
    return _loop(model, controller, z0, dt, n, delay, steps, noise, filtered, alpha, force, arm, fall_limit,
                 singularity_limit, method, substeps, rtol, atol, Z, TAU, Y, x)


def _loop(model, controller, z0, dt, n, delay, steps, noise, filtered, alpha, force, arm, fall_limit,
          singularity_limit, method, substeps, rtol, atol, Z, TAU, Y, x):
    from sipfbm.engine import simloop as _simloop
    from sipfbm.engine.events import check_events
    from sipfbm.engine.sensing import measure
    from sipfbm.control.controllers import check_torque

    z, znew = z0.copy(), np.empty(8)
    y, y_prev, v = np.empty(8), np.empty(4), np.empty(4)
    a, tau_prev = np.zeros(2), np.zeros(2)
    Z[0] = z
    for i in range(n):
        measure(z, steps, noise[i], filtered, alpha, dt, i == 0, y_prev, v, y)
        Y[i] = y
        u = check_torque(controller(i * dt, y.copy()), i * dt, controller)
        tau, tau_prev = (tau_prev, u) if delay else (u, tau_prev)
        TAU[i] = tau
        u_held = np.ascontiguousarray(tau, dtype=float)
        if method == "fast":
            st = _simloop.advance_ext(z, u_held, a, np.ascontiguousarray(force[i]), arm, model.parameter_array, x,
                                      model.branch, dt, substeps, znew)
        else:
            st = _advance_reference(model, x, z, u_held, a, force[i], arm, dt, rtol, atol, znew)
        if st:
            return i, int(st)
        z = znew.copy()
        Z[i + 1] = z
        code = check_events(z, model.parameter_array, model.branch, fall_limit, singularity_limit, np.empty(2))
        if code:
            return i + 1, int(code)
    return n, 0


def _advance_reference(model, x, z, u, a, force, arm, dt, rtol, atol, out) -> int:
    """One held sample by ``solve_ivp`` (DOP853), the applied torque in closed form; updates ``a``; a status."""
    from scipy.integrate import solve_ivp

    from sipfbm.engine import simloop as _simloop

    T = float(x[14])
    f = np.ascontiguousarray(force, dtype=float)
    zdot, ai, status = np.empty(8), np.empty(2), [0]

    def rhs(s, zz):
        for r in range(2):
            ai[r] = _simloop.lag(u[r], a[r], s, T)
        st = _simloop.forward_ext(np.ascontiguousarray(zz), ai, f, arm, model.parameter_array, x, model.branch, zdot)
        if st:
            status[0] = st
            return np.zeros(8)
        return zdot.copy()

    sol = solve_ivp(rhs, (0.0, dt), z, method="DOP853", rtol=rtol, atol=atol)
    if status[0]:
        return int(status[0])
    if not sol.success or not np.all(np.isfinite(sol.y[:, -1])):
        return int(StopCode.NONFINITE)
    out[:] = sol.y[:, -1]
    for r in range(2):
        a[r] = _simloop.lag(u[r], a[r], dt, T)
    return 0


def continuous_lqr(model, controller, z0, edges, forces, arm, t_grid, fall_limit, singularity_limit, rtol,
                   atol, budget, T, Z, TAU):
    """:func:`sipfbm.engine.continuous.run_lqr_ext` for the model's extensions; ``(rows, code, nevals)``.

    Parameters
    ----------
    model, controller, z0, edges, forces, arm, t_grid, fall_limit, singularity_limit, rtol, atol, budget, \
T, Z, TAU :
        As :func:`sipfbm.engine.continuous.run_lqr` takes them (``budget`` is ``max_evals``).

    Returns
    -------
    (int, int, int)
    """
    from sipfbm.engine import continuous as _continuous

    return _continuous.run_lqr_ext(z0, model.parameter_array, model.branch, controller.K, controller.z_eq,
                                   controller.tau_limit, edges, forces, arm, t_grid, fall_limit,
                                   singularity_limit, rtol, atol, budget, T, Z, TAU,
                                   np.array(model.params.extensions()))
