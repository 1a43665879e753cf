"""Nonlinear closed-loop simulation of the reduced model (13) (Sec. 4.3).

Two kinds of control:

* continuous (``dt=None``, the paper's simulation): the controller is evaluated
  inside the ODE right-hand side. For an :class:`~sipfbm.control.LQRController`
  the whole run is compiled (``method="fast"``, the default:
  :mod:`sipfbm.engine.continuous`, Dormand-Prince 5(4) with dense output, events
  located within the step); any other controller, or ``method="solve_ivp"``
  (``"reference"``), is integrated by SciPy's ``solve_ivp`` (DOP853), the reference;
* sampled with zero-order hold at period ``dt`` (the experiment's 1 ms): the
  controller sees a measurement (:class:`~sipfbm.scenario.sensors.Sensors`) at each
  sample, its torque is held (optionally one sample late) while the plant
  advances. The plant is advanced either by the fast compiled path
  (``method="fast"``: classic RK4 with ``substeps`` steps per sample) or by
  the reference path (``method="reference"``: ``solve_ivp``, DOP853, tight
  tolerances, restarted at each sample).

The passive angles are recovered from (q1, q2) on the model's assembly branch
at every evaluation, so the loop closes exactly; :attr:`Trajectory.closure`
reports the residual anyway.
"""

from __future__ import annotations

import math
import numbers
import time
import warnings
from dataclasses import asdict
from typing import Sequence

import numpy as np

from sipfbm.core.checks import is_real
from sipfbm.core import state as S
from sipfbm.control.controllers import LQRController, check_torque
from sipfbm.scenario.disturbances import Knock, as_knocks, force_schedule, knock_arm
from sipfbm.model.dynamics import SIPFBM, check_start
from sipfbm.core.errors import SettingsError, StateError
from sipfbm.scenario.sensors import Sensors
from sipfbm.core.stops import FALL_LIMIT, MIN_FALL_LIMIT, SINGULARITY_LIMIT, StopCode
from sipfbm.sim.trajectory import Trajectory

#: Longest run, in samples (sampled control) or output points (continuous): about
#: 2 GB of results; longer runs should be split.
MAX_SAMPLES = 10_000_000
#: Most RK4 steps per sample.
MAX_SUBSTEPS = 1000
#: Budget of right-hand-side evaluations per simulated second for solve_ivp: a
#: loop so stiff that it needs more (e.g. absurdly high gains) is stopped with
#: status "stiff" rather than left to crawl.
MAX_EVALS_PER_SECOND = 200_000


#: Length of the chunks a continuous run is integrated in by solve_ivp, s.
_CHUNK = 0.1
#: The plant integrators :func:`simulate` accepts; "solve_ivp" is another name of "reference".
METHODS = ("fast", "reference", "solve_ivp")


def _event_message(code: int, t: float, fall_limit: float, singularity_limit: float) -> str:
    return StopCode(code).message(t, fall_limit=fall_limit, singularity_limit=singularity_limit,
                                  evals_per_second=MAX_EVALS_PER_SECOND)


def check_samples(t_final: float, step: float) -> None:
    """Refuse a run too long to hold in memory: more than :data:`MAX_SAMPLES` samples.

    Parameters
    ----------
    t_final, step : float
        Duration and sampling (or output) period of the run, s, both positive.

    Raises
    ------
    SettingsError
        If ``t_final / step`` exceeds :data:`MAX_SAMPLES`.
    """
    samples = t_final / step
    if samples > MAX_SAMPLES:
        raise SettingsError(f"a run of {t_final:g} s at {step:g} s is {samples:.3g} samples; "
                         f"at most {MAX_SAMPLES:.0e} (split the run)", ("t_final", "dt"))


def _setting(ok: bool, name: str, what: str, value) -> None:
    if not ok:
        text = repr(value)
        raise SettingsError(f"{name} must be {what}, got {text if len(text) <= 80 else text[:77] + '...'}", (name,))


def _is_int(x) -> bool:
    return isinstance(x, numbers.Integral) and not isinstance(x, bool)


def check_settings(t_final, dt, *, substeps=1, delay=0, method="fast", fall_limit=FALL_LIMIT,
                   singularity_limit=SINGULARITY_LIMIT, rtol=1e-10, atol=1e-12, output_dt=1e-3,
                   sensors=None) -> None:
    """Refuse settings :func:`simulate` cannot run; the arguments are :func:`simulate`'s.

    Parameters
    ----------
    t_final, dt, substeps, delay, method, fall_limit, singularity_limit, rtol, atol, output_dt, sensors : see simulate
        As for :func:`simulate`.

    Raises
    ------
    SettingsError
        Naming the setting at fault in ``exc.settings``.
    """
    _setting(is_real(t_final) and t_final > 0, "t_final", "a positive number of seconds", t_final)
    _setting(dt is None or (is_real(dt) and 0 < dt <= t_final), "dt",
             "None (continuous) or a sampling period in (0, t_final] s", dt)
    _setting(_is_int(substeps) and 1 <= substeps <= MAX_SUBSTEPS, "substeps", f"an integer in [1, {MAX_SUBSTEPS}]",
             substeps)
    _setting(_is_int(delay) and delay in (0, 1), "delay", "0 or 1 samples", delay)
    _setting(isinstance(method, str) and method in METHODS, "method", "'fast', 'reference' or 'solve_ivp'", method)
    _setting(is_real(fall_limit) and MIN_FALL_LIMIT <= fall_limit <= math.pi, "fall_limit",
             f"a tilt in [{MIN_FALL_LIMIT:g}, pi] rad", fall_limit)
    _setting(is_real(singularity_limit) and 0 <= singularity_limit < 1, "singularity_limit",
             "a number in [0, 1) (a limit on |sin(psi2 - psi1)|)", singularity_limit)
    _setting(is_real(rtol) and 1e-14 <= rtol < 1, "rtol", "a relative tolerance in [1e-14, 1)", rtol)
    _setting(is_real(atol) and 0 < atol < 1, "atol", "an absolute tolerance in (0, 1)", atol)
    _setting(is_real(output_dt) and output_dt > 0, "output_dt", "a positive number of seconds", output_dt)
    _setting(sensors is None or isinstance(sensors, Sensors), "sensors", "a sipfbm.Sensors or None", sensors)
    check_samples(float(t_final), float(output_dt if dt is None else dt))
    if dt is None and ((sensors is not None and not sensors.ideal) or delay):
        raise SettingsError("continuous control (dt=None) takes no sensor model or delay; give a sampling period",
                            ("dt", "sensors" if sensors is not None and not sensors.ideal else "delay"))


def simulate(model: SIPFBM, controller, z0, t_final: float, dt: float | None = 1e-3, *,
             sensors: Sensors | None = None, delay: int = 0, knocks: Sequence[Knock] = (),
             fall_limit: float = FALL_LIMIT, singularity_limit: float = SINGULARITY_LIMIT,
             method: str = "fast", substeps: int = 1, rtol: float = 1e-10, atol: float = 1e-12,
             output_dt: float = 1e-3) -> Trajectory:
    """Simulate the closed loop from ``z0`` for ``t_final`` seconds.

    Parameters
    ----------
    model : SIPFBM
    controller : callable ``controller(t, y) -> tau`` (see :mod:`sipfbm.control.controllers`)
    z0 : array_like, shape (8,)
        Initial state.
    t_final : float
        Duration, s.
    dt : float or None
        Sampling period of the controller, s (zero-order hold); None for
        continuous control (the paper's simulation).
    sensors : Sensors, optional
        Measurement model for sampled control; default: the true state.
    delay : {0, 1}
        Actuation delay in samples (sampled control).
    knocks : sequence of Knock
        Force pulses on the pendulum.
    fall_limit : float
        The run stops when ``|phi|`` or ``|theta|`` exceeds this, rad.
    singularity_limit : float
        The run stops when ``|sin(psi2 - psi1)|`` drops below this.
    method : {"fast", "reference", "solve_ivp"}
        Plant integrator. Sampled control: compiled RK4, or ``solve_ivp``
        restarted at each sample ("reference", also called "solve_ivp").
        Continuous control: "fast" compiles the whole run for an
        :class:`~sipfbm.control.LQRController` (adaptive Dormand-Prince 5(4)
        at ``rtol``/``atol``, within 1e-9 rad of the reference on the paper's
        simulation) and uses ``solve_ivp`` for any other controller;
        "reference"/"solve_ivp" always use ``solve_ivp`` (DOP853).
    substeps : int
        RK4 steps per sample (fast path).
    rtol, atol : float
        Tolerances of the adaptive integrators (``solve_ivp`` and the compiled continuous path).
    output_dt : float
        Output spacing of continuous runs, s.

    Returns
    -------
    Trajectory
        Up to the end, or up to the event that stopped the run (its
        ``status``, ``message`` and ``t_event`` say which and when).
    """
    if not isinstance(model, SIPFBM):
        raise SettingsError(f"model must be a sipfbm.SIPFBM, got {type(model).__name__}", ("model",))
    if not callable(controller):
        raise SettingsError(f"controller must be callable as controller(t, y), got {controller!r}", ("controller",))
    check_settings(t_final, dt, substeps=substeps, delay=delay, method=method, fall_limit=fall_limit,
                   singularity_limit=singularity_limit, rtol=rtol, atol=atol, output_dt=output_dt, sensors=sensors)
    z0 = check_start(model, z0)
    if model.params.extended:  # friction, rotor inertia, actuator lag: sipfbm.engine.simulate_ext
        from sipfbm.engine.simulate_ext import check_extended

        check_extended(model, dt, method, _is_linear(controller))
    t_final, output_dt = float(t_final), float(output_dt)  # NumPy scalars are welcome; from here on, floats
    dt = None if dt is None else float(dt)
    fall_limit, singularity_limit, rtol, atol = float(fall_limit), float(singularity_limit), float(rtol), float(atol)
    sensors = sensors or Sensors()
    knocks = as_knocks(knocks)
    arm = knock_arm(knocks, model.params.lcp)
    if hasattr(controller, "reset"):
        controller.reset()
    wall0 = time.perf_counter()
    start = _start_event(model, z0, fall_limit, singularity_limit)
    if start is not None:
        traj = start
    elif dt is None and method == "fast" and _is_linear(controller):
        traj = _continuous_compiled(model, controller, z0, t_final, knocks, arm, fall_limit, singularity_limit,
                                    rtol, atol, output_dt)
    elif dt is None:
        traj = _continuous(model, controller, z0, t_final, knocks, arm, fall_limit, singularity_limit,
                           rtol, atol, output_dt)
    else:
        traj = _sampled(model, controller, z0, t_final, dt, sensors, delay, knocks, arm, fall_limit,
                        singularity_limit, method, substeps, rtol, atol)
    traj.meta.update({
        "wall_time_s": time.perf_counter() - wall0,
        "dt": dt, "method": _method_used(dt, method, controller), "substeps": substeps, "delay": delay,
        "controller": repr(controller), "sensors": asdict(sensors),
        "knocks": [dict(k.to_dict(), arm=arm) for k in knocks],
        "fall_limit_deg": math.degrees(fall_limit),
    })
    return traj


def _is_linear(controller) -> bool:
    """An LQRController whose call is LQRController's: the compiled paths may evaluate it themselves."""
    return (isinstance(controller, LQRController) and type(controller).__call__ is LQRController.__call__
            and type(controller).law is LQRController.law)


def _method_used(dt, method, controller) -> str:
    if dt is not None:
        return "reference" if method == "solve_ivp" else method
    return "dopri5" if method == "fast" and _is_linear(controller) else "solve_ivp"


def _start_event(model, z0, fall_limit, singularity_limit) -> Trajectory | None:
    """A start already past the fall limit (or too near a singularity) ends the run at t = 0, in both paths."""
    from sipfbm.engine.events import check_events

    code = int(check_events(z0, model.parameter_array, model.branch, fall_limit, singularity_limit, np.empty(2)))
    if not code:
        return None
    stop = StopCode(code)
    Z = z0[None, :].copy()
    return _trajectory(model, np.zeros(1), Z, np.zeros((1, 2)), Z.copy(), stop.word,
                       _event_message(stop, 0.0, fall_limit, singularity_limit), 0.0)


# ------------------------------------------------------------------ sampled
def _sampled(model, controller, z0, t_final, dt, sensors, delay, knocks, arm, fall_limit,
             singularity_limit, method, substeps, rtol, atol) -> Trajectory:
    n = int(round(t_final / dt))
    t = np.arange(n + 1) * dt
    force = force_schedule(knocks, t[:-1], dt)
    noise = sensors.noise(n)
    steps = sensors.steps
    filtered = sensors.velocity == "filtered"
    alpha = sensors.alpha(dt)
    Z = np.full((n + 1, 8), np.nan)
    TAU = np.full((n + 1, 2), np.nan)
    Y = np.full((n + 1, 8), np.nan)
    p = model.parameter_array
    linear = _is_linear(controller)
    if method == "solve_ivp":
        method = "reference"
    if model.params.extended:
        from sipfbm.engine.simulate_ext import sampled

        done, code = sampled(model, controller, z0, dt, n, delay, steps, noise, filtered, alpha, force, arm,
                             fall_limit, singularity_limit, method, substeps, rtol, atol, Z, TAU, Y, linear)
    elif method == "fast" and linear:
        from sipfbm.engine import simloop as _simloop

        done, code = _simloop.run_linear(z0, p, model.branch, dt, substeps, controller.K, controller.z_eq,
                                         controller.tau_limit, delay, steps, noise, filtered, alpha, force,
                                         arm, fall_limit, singularity_limit, Z, TAU, Y)
        done, code = int(done), int(code)
    else:
        done, code = _sampled_python(model, controller, z0, dt, n, delay, steps, noise, filtered, alpha,
                                     force, arm, fall_limit, singularity_limit, method, substeps, rtol, atol,
                                     Z, TAU, Y)
    return _assemble(model, t, Z, TAU, Y, done, code, dt, fall_limit, singularity_limit)


def _advance_reference(model, z, tau, force, arm, t0, t1, rtol, atol):
    from scipy.integrate import solve_ivp

    from sipfbm.engine import kernels as k

    trow = tau.reshape(1, 2)
    frow = force.reshape(1, 3)
    out = np.empty((1, 8))
    st = np.zeros(1, dtype=np.int64)
    work = k.new_work()
    budget = [max(1000, int(MAX_EVALS_PER_SECOND * (t1 - t0)))]

    def rhs(_t, zz):
        budget[0] -= 1
        if budget[0] < 0:
            raise _Stop(int(StopCode.STIFF))
        k.dynamics_rows(zz.reshape(1, 8), trow, frow, arm, model.parameter_array, model.branch, 0.0, 0, out, st, work)
        if st[0]:
            raise _Stop(int(st[0]))
        return out[0].copy()

    sol = solve_ivp(rhs, (t0, t1), z, method="DOP853", rtol=rtol, atol=atol)
    if not sol.success:
        raise _Stop(StopCode.NONFINITE)
    return sol.y[:, -1]


class _Stop(Exception):
    def __init__(self, code: int) -> None:
        self.code = code


def _sampled_python(model, controller, z0, dt, n, delay, steps, noise, filtered, alpha, force, arm,
                    fall_limit, singularity_limit, method, substeps, rtol, atol, Z, TAU, Y):
    from sipfbm.engine.events import check_events
    from sipfbm.engine.sensing import measure

    from sipfbm.engine import kernels as k

    z = z0.copy()
    y = np.empty(8)
    y_prev = np.empty(4)
    v = np.empty(4)
    tau_prev = np.zeros(2)
    out = np.empty((1, 8))
    st = np.zeros(1, dtype=np.int64)
    work = k.new_work()
    Z[0] = z
    for i in range(n):
        measure(z, steps, noise[i], filtered, alpha, dt, i == 0, y_prev, v, y)
        Y[i] = y
        u = check_torque(controller(i * dt, y.copy()), i * dt, controller)
        if delay:
            tau, tau_prev = tau_prev, u
        else:
            tau = u
        TAU[i] = tau
        if method == "fast":
            k.dynamics_rows(z.reshape(1, 8), np.ascontiguousarray(tau, dtype=float).reshape(1, 2),
                            force[i].reshape(1, 3), arm, model.parameter_array, model.branch, dt / substeps, substeps, out, st, work)
            if st[0]:
                return i, int(st[0])
            z = out[0].copy()
        else:
            try:
                z = _advance_reference(model, z, np.asarray(tau, float), force[i], arm, i * dt, (i + 1) * dt,
                                       rtol, atol)
            except _Stop as stop:
                return i, stop.code
        Z[i + 1] = z
        code = check_events(z, model.parameter_array, model.branch, fall_limit, singularity_limit, np.empty(2))
        if code:
            return i + 1, int(code)
    return n, 0


def _assemble(model, t, Z, TAU, Y, done, code, dt, fall_limit, singularity_limit) -> Trajectory:
    rows = done + 1
    t, Z = t[:rows], Z[:rows]
    TAU = TAU[:rows].copy()
    Y = Y[:rows].copy()
    if rows >= 2:
        TAU[-1] = TAU[-2]  # the last torque held to the end
        Y[-1] = Y[-2]
    else:
        TAU[-1] = 0.0
    status, message, t_event = "completed", f"completed {t[-1]:.4f} s", None
    if code:
        status = StopCode(code).word
        t_event = float(t[-1]) if StopCode(code).is_event else float(t[-1] + (dt or 0.0))
        message = _event_message(code, t_event, fall_limit, singularity_limit)
    return _trajectory(model, t, Z, TAU, Y, status, message, t_event)


def _trajectory(model, t, Z, TAU, Y, status, message, t_event) -> Trajectory:
    # beta, base, energy and closure are computed from z on first use (Trajectory's notes).
    return Trajectory(t=np.asarray(t, float), z=np.ascontiguousarray(Z), tau=TAU, model=model, status=status,
                      message=message, t_event=t_event, y=Y)


# --------------------------------------------------------------- continuous
def _breaks(t_grid: np.ndarray, knocks: Sequence[Knock], chunk: float | None = _CHUNK) -> list[float]:
    """The ends of the pieces a continuous run is integrated in: chunks of ``chunk`` s (None: none) and every
    knock edge.

    An edge within round-off of an output time is moved onto it, so that each output time lies
    in exactly one piece ``(a, b]`` (a knock edge 1e-13 s past an output time had put that time
    outside both of its neighbours' spans).
    """
    t_final = float(t_grid[-1])
    raw = [*(np.arange(0.0, t_final, chunk)[1:].tolist() if chunk else []),
           *[b for kn in knocks for b in (kn.t, kn.t + kn.duration) if 0 < b < t_final]]
    snapped = {0.0, t_final}
    tol = 1e-9 * (t_grid[1] - t_grid[0])
    for b in raw:
        i = int(np.clip(np.searchsorted(t_grid, b), 1, len(t_grid) - 1))
        near = min((t_grid[i - 1], t_grid[i]), key=lambda g: abs(g - b))
        snapped.add(float(near) if abs(near - b) <= tol else b)
    return sorted(snapped)


def _continuous(model, controller, z0, t_final, knocks, arm, fall_limit, singularity_limit, rtol, atol,
                output_dt) -> Trajectory:
    from scipy.integrate import solve_ivp

    from sipfbm.engine.events import check_events

    from sipfbm.engine import kernels as k

    p, branch = model.parameter_array, model.branch
    out = np.empty((1, 8))
    st = np.zeros(1, dtype=np.int64)
    work = k.new_work()
    # Integrate in chunks (and at every knock edge), so that a run stopped by a
    # failure inside solve_ivp keeps all but its last chunk.
    t_grid = np.linspace(0.0, t_final, max(1, int(round(t_final / output_dt))) + 1)  # at least [0, t_final]
    breaks = _breaks(t_grid, knocks)

    budget = [max(1000, int(MAX_EVALS_PER_SECOND * t_final))]

    def make_rhs(F):
        frow = F.reshape(1, 3)

        def rhs(t, z):
            budget[0] -= 1
            if budget[0] < 0:
                raise _Stop(int(StopCode.STIFF))
            if not np.all(np.isfinite(z)):  # the solver tried a blown-up state: the plant's fault, not the controller's
                raise _Stop(StopCode.NONFINITE)
            tau = check_torque(controller(t, z.copy()), t, controller)
            k.dynamics_rows(z.reshape(1, 8), tau.reshape(1, 2), frow, arm, p, branch, 0.0, 0, out, st, work)
            if st[0]:
                raise _Stop(int(st[0]))
            return out[0].copy()

        return rhs

    def fell(t, z):
        return fall_limit - max(abs(z[S.PHI]), abs(z[S.THETA]))

    fell.terminal = True

    def near_singular(t, z):
        code = check_events(z, p, branch, np.inf, singularity_limit, np.empty(2))
        return -1.0 if code == StopCode.NEAR_SINGULAR else 1.0

    near_singular.terminal = True

    ts, zs = [np.array([0.0])], [z0[None, :]]
    z, code, t_event = z0.copy(), 0, None
    for a, b in zip(breaks[:-1], breaks[1:]):
        F = force_schedule(knocks, np.array([a]))[0]
        inside = t_grid[(t_grid > a) & (t_grid <= b)]
        # The piece must end with its end point b, to continue from; a piece between two output
        # times (a short knock) has no grid point of its own, and b is evaluated but not output.
        t_eval = inside if inside.size and inside[-1] == b else np.append(inside, b)
        try:
            with np.errstate(all="ignore"), warnings.catch_warnings():  # a blow-up ends in a status, not warnings
                warnings.simplefilter("ignore", RuntimeWarning)
                sol = solve_ivp(make_rhs(F), (a, b), z, method="DOP853", rtol=rtol, atol=atol, t_eval=t_eval,
                                events=(fell, near_singular))
        except _Stop as stop:
            code = stop.code
            break
        t_out = np.asarray(sol.t, dtype=float)  # SciPy leaves these as [] when no t_eval point was reached
        y_out = np.asarray(sol.y, dtype=float).reshape(S.N_STATE, -1)
        on_grid = np.isin(t_out, inside)
        ts.append(t_out[on_grid])
        zs.append(y_out.T[on_grid])
        if sol.status == 1:
            fired = 0 if sol.t_events[0].size else 1
            t_event = float(sol.t_events[fired][0])
            ts.append(np.array([t_event]))
            zs.append(sol.y_events[fired][:1])
            code = StopCode.FELL if fired == 0 else StopCode.NEAR_SINGULAR
            break
        if not sol.success:
            code = StopCode.NONFINITE
            break
        z = sol.y[:, -1]
    t = np.concatenate(ts)
    Z = np.vstack(zs)
    TAU = np.array([controller(ti, zi.copy()) for ti, zi in zip(t, Z)], dtype=float).reshape(-1, 2)
    status, message = "completed", f"completed {t[-1]:.4f} s"
    if code:
        status = StopCode(code).word
        t_event = float(t[-1]) if t_event is None else t_event
        message = _event_message(code, t_event, fall_limit, singularity_limit)
    return _trajectory(model, t, Z, TAU, Z.copy(), status, message, t_event)


def _continuous_compiled(model, controller, z0, t_final, knocks, arm, fall_limit, singularity_limit, rtol, atol,
                         output_dt) -> Trajectory:
    """The continuous run of an LQRController, compiled (:func:`sipfbm.engine.continuous.run_lqr`)."""
    from sipfbm.engine import continuous as _continuous

    t_grid = np.linspace(0.0, t_final, max(1, int(round(t_final / output_dt))) + 1)
    edges = np.array(_breaks(t_grid, knocks, chunk=None))
    forces = force_schedule(knocks, edges[:-1])
    n = t_grid.size + 1
    T, Z, TAU = np.empty(n), np.empty((n, S.N_STATE)), np.empty((n, S.N_INPUT))
    budget = max(1000, int(MAX_EVALS_PER_SECOND * t_final))
    if model.params.extended:
        from sipfbm.engine.simulate_ext import continuous_lqr

        rows, code, _ = continuous_lqr(model, controller, z0, edges, forces, arm, t_grid, fall_limit,
                                       singularity_limit, rtol, atol, budget, T, Z, TAU)
    else:
        rows, code, _ = _continuous.run_lqr(z0, model.parameter_array, model.branch, controller.K, controller.z_eq,
                                            controller.tau_limit, edges, forces, arm, t_grid, fall_limit,
                                            singularity_limit, rtol, atol, budget, T, Z, TAU)
    rows, code = int(rows), int(code)
    t, Z, TAU = T[:rows].copy(), Z[:rows].copy(), TAU[:rows].copy()
    status, message, t_event = "completed", f"completed {t[-1]:.4f} s", None
    if code:
        status = StopCode(code).word
        t_event = float(t[-1])
        message = _event_message(code, t_event, fall_limit, singularity_limit)
    return _trajectory(model, t, Z, TAU, Z.copy(), status, message, t_event)
