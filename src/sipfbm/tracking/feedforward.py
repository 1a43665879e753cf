r"""Feedforward from the model: the state and torques that carry the balanced pendulum along a reference.

To accelerate its base, the pendulum must lean into the acceleration; to keep leaning while the base
turns, curves and slows, its lean must change in time. This module computes, along a base
reference (:mod:`sipfbm.tracking.references`), the reference state ``z_ref(t)`` (joint angles and rates of the
five-bar, lean angles phi, theta and their rates) and the torques ``tau_ff(t)`` that make ``z_ref`` a
solution of the reduced model (13), so that a feedback ``tau = tau_ff - K (y - z_ref)`` only corrects
errors.

How
---
1. **Kinematics.** ``q1, q2`` by inverse kinematics of the reference (the working mode), their rates
   by the base Jacobian (``qd = J_b^{-1} v``), their accelerations by a central difference of the rates
   in time (1e-5 s, exact to about 1e-10).
2. **Quasi-static lean.** At each sample, the lean ``(phi, theta)`` and torques ``tau`` for which the
   reduced model gives the reference's joint accelerations with the lean held still:
   :math:`\ddot q = f(z, \tau)` with ``phid = thetad = 0`` and ``phidd = thetadd = 0`` -- four
   equations in four unknowns, solved by Newton's method on the compiled forward dynamics, all
   samples at once. For a point-mass pendulum and a constant base acceleration ``a`` this is the
   closed form: the pendulum axis along ``(a_x, a_y, g)``.
3. **Inverse dynamics** (``method="inverse-dynamics"``, the default): stable inversion. The lean
   found in 2 is not held still: it changes with the acceleration and with the turning of link 2
   (phi and theta are measured in its frame), and the pendulum must start leaning before the base
   moves. The lean is sought as a whole on the samples: with its rates and accelerations by central
   differences, and the torques that give the joints their reference accelerations, the pendulum's
   two rows of (13) leave a residual; Newton's method on the two-point problem (the linearized
   operator ``I - T D2``, ``T`` the lean's sensitivity to its own acceleration, ``D2`` the second
   difference: well-posed, since the inverted pendulum's symbol ``1 + T omega^2`` never vanishes)
   drives it to zero, until the lean changes by less than ``tol``. The result solves the full reduced
   model along the reference (to the second-order accuracy of the differences), without integrating
   the unstable pendulum forward. (Iterating ``lean <- quasi_static(lean'')`` instead diverges: it
   amplifies the samples' high frequencies by ``(omega / omega_p)^2`` per pass, ``omega_p = 1 / tau``
   with ``tau`` of :func:`pendulum_time_constant`, 0.16 s on the paper's rig.) A reference whose
   iteration does not converge is refused.

The stable inversion is not causal: the pendulum must start to lean before the base moves (the base
of an inverted pendulum is a non-minimum-phase output). The samples therefore begin ``preview`` s
before the reference starts and end ``preview`` s after it ends; a run should start at least that
long before the reference does to get all of the pre-action (the shipped scenarios start 0.5-1 s
early; the circle and figure-eight spin up with zero jerk and need little). Outside the samples the
feedforward holds their first and last values, the pendulum balanced at rest.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.checks import real
from sipfbm.core.errors import SettingsError, SipfbmError
from sipfbm.core.params import Parameters
from sipfbm.tracking.references import (
    DEFAULT_LEAN_LIMIT,
    DEFAULT_MARGIN,
    InfeasibleReferenceError,
    Reference,
    check_reference,
)

__all__ = ["METHODS", "Feedforward", "feedforward", "pendulum_axis", "pendulum_time_constant", "tilt_from_vertical"]

#: The ways :func:`feedforward` computes the lean.
METHODS = ("inverse-dynamics", "quasi-static")
#: Default spacing of the feedforward's samples, s.
DEFAULT_STEP = 5e-3
#: Default preview of :func:`feedforward`, in pendulum time constants (the lean's pre-action decays as
#: ``exp(-8)`` = 3e-4 of its size over it).
PREVIEW_TIME_CONSTANTS = 8.0
_NEWTON_ITER = 30
_NEWTON_TOL = 1e-12
_H_ANGLE = 1e-7
_H_TIME = 1e-5


def pendulum_axis(phi, theta, psi1) -> np.ndarray:
    """Unit vector of the pendulum's long axis in the world frame, ``Rz(psi1) Rx(phi) Ry(theta) e_z``.

    Parameters
    ----------
    phi, theta : array_like
        Pendulum angles, rad (:mod:`sipfbm.core.state`).
    psi1 : array_like
        Absolute angle of link 2, ``q1 + beta1``, rad.

    Returns
    -------
    numpy.ndarray, shape (..., 3)
    """
    phi, theta, psi1 = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (phi, theta, psi1)))
    ux, uy, uz = np.sin(theta), -np.sin(phi) * np.cos(theta), np.cos(phi) * np.cos(theta)
    c, s = np.cos(psi1), np.sin(psi1)
    return np.stack([c * ux - s * uy, s * ux + c * uy, uz], axis=-1)


def tilt_from_vertical(phi, theta) -> np.ndarray:
    """Angle of the pendulum's axis from the vertical, ``acos(cos phi cos theta)``, rad.

    Parameters
    ----------
    phi, theta : array_like
        Pendulum angles, rad.
    """
    return np.arccos(np.clip(np.cos(phi) * np.cos(theta), -1.0, 1.0))


class Feedforward:
    """The reference state and torques along a reference, sampled and interpolated in time.

    Built by :func:`feedforward`; :meth:`at` is what a tracking controller calls.

    Parameters
    ----------
    t : numpy.ndarray, shape (n,)
        Sample times, s, increasing.
    z : numpy.ndarray, shape (n, 8)
        Reference state at each sample (:mod:`sipfbm.core.state`).
    tau : numpy.ndarray, shape (n, 2)
        Feedforward torques, N m.
    base : numpy.ndarray, shape (n, 2)
        The reference's base position, m.
    quasi_static : numpy.ndarray, shape (n, 2)
        Lean ``(phi, theta)`` of step 2 of the module docstring (before the inverse-dynamics iteration), rad.
    reference : Reference
        What was followed.
    params : Parameters
        The rig.
    info : dict
        ``method``, ``iterations``, ``last_change_rad`` (the lean's change in the last iteration),
        ``peak_lean_deg``, ``peak_torque_Nm``.

    Attributes
    ----------
    t, z, tau, base, quasi_static, reference, params, info
        As the parameters.
    """

    def __init__(self, t, z, tau, base, quasi_static, reference: Reference, params: Parameters,
                 info: dict[str, Any]) -> None:
        from scipy.interpolate import CubicSpline

        self.t, self.z, self.tau, self.base, self.quasi_static = t, z, tau, base, quasi_static
        self.reference, self.params, self.info = reference, params, info
        self._spline = CubicSpline(t, np.column_stack([z, tau]), axis=0)
        self._t0, self._t1 = float(t[0]), float(t[-1])

    @property
    def lean(self) -> np.ndarray:
        """Tilt of the pendulum's axis from the vertical at each sample, rad, shape (n,)."""
        return tilt_from_vertical(self.z[:, S.PHI], self.z[:, S.THETA])

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Reference state (8,) and feedforward torque (2,) at time ``t`` (held outside the samples).

        Parameters
        ----------
        t : float
            Time, s.
        """
        v = self._spline(min(max(float(t), self._t0), self._t1))
        return v[: S.N_STATE], v[S.N_STATE:]

    def __repr__(self) -> str:
        return f"Feedforward(reference={self.reference!r}, n={len(self.t)}, method={self.info['method']!r})"


def _joint_reference(reference: Reference, t: np.ndarray, params: Parameters, mode: str, branch: int):
    """q (n, 2), qd (n, 2), qdd (n, 2) of the actuated joints and the base (n, 2) along the reference."""
    from sipfbm.model import kinematics as kin

    def rates(tt):
        s = reference.evaluate(tt)
        q1, q2 = kin.inverse(s.position[:, 0], s.position[:, 1], params, mode=mode)
        Jb = kin.base_jacobian(q1, q2, params, branch=branch)
        return np.column_stack([q1, q2]), np.linalg.solve(Jb, s.velocity[..., None])[..., 0], s

    q, qd, s = rates(t)
    _, qd_plus, _ = rates(t + _H_TIME)
    _, qd_minus, _ = rates(t - _H_TIME)
    return q, qd, (qd_plus - qd_minus) / (2 * _H_TIME), s


def _states(q, qd, lean, lean_rate) -> np.ndarray:
    z = np.zeros((q.shape[0], S.N_STATE))
    z[:, S.Q1], z[:, S.Q2] = q[:, 0], q[:, 1]
    z[:, S.DQ1], z[:, S.DQ2] = qd[:, 0], qd[:, 1]
    z[:, S.PHI], z[:, S.THETA] = lean[:, 0], lean[:, 1]
    z[:, S.DPHI], z[:, S.DTHETA] = lean_rate[:, 0], lean_rate[:, 1]
    return z


def _jacobian(model, z, tau):
    """``f(z, tau)[rates]`` (n, 4) and its Jacobian (n, 4, 4) in (phi, theta, tau1, tau2), all rows at once."""
    f = model.forward_dynamics(z, tau)[:, S.VEL]
    J = np.empty(f.shape + (4,))
    for col, index in enumerate((S.PHI, S.THETA)):
        zp, zm = z.copy(), z.copy()
        zp[:, index] += _H_ANGLE
        zm[:, index] -= _H_ANGLE
        J[..., col] = (model.forward_dynamics(zp, tau) - model.forward_dynamics(zm, tau))[:, S.VEL] / (2 * _H_ANGLE)
    for k in range(S.N_INPUT):
        e = np.zeros(S.N_INPUT)
        e[k] = 1.0
        J[..., 2 + k] = model.forward_dynamics(z, tau + e)[:, S.VEL] - f  # f is affine in tau
    return f, J


def _newton(model, z, target, guess, tau_guess):
    """Solve ``f(z(lean), tau)[rates] = target`` for lean (n, 2) and tau (n, 2), all rows at once."""
    lean, tau = guess.copy(), tau_guess.copy()
    for _ in range(_NEWTON_ITER):
        z[:, S.PHI], z[:, S.THETA] = lean[:, 0], lean[:, 1]
        f, J = _jacobian(model, z, tau)
        delta = -np.linalg.solve(J, (f - target)[..., None])[..., 0]
        lean += delta[:, :2]
        tau += delta[:, 2:]
        if np.max(np.abs(delta[:, :2])) < _NEWTON_TOL:
            break
    z[:, S.PHI], z[:, S.THETA] = lean[:, 0], lean[:, 1]
    return lean, tau


def _torques(model, z, qdd) -> np.ndarray:
    """The torques (n, 2) that give the joints their reference accelerations ``qdd`` (n, 2) at the states ``z``."""
    zero = np.zeros((z.shape[0], S.N_INPUT))
    a = model.forward_dynamics(z, zero)[:, S.VEL]
    cols = [model.forward_dynamics(z, zero + e)[:, S.VEL] - a for e in np.eye(S.N_INPUT)]
    Mb = np.stack(cols, axis=-1)[:, list(S.ACTUATED), :]
    return np.linalg.solve(Mb, (qdd - a[:, list(S.ACTUATED)])[..., None])[..., 0]


def _bvp_step(model, q, qd, qdd, lean, h, D2):
    """One Newton step of the stable inversion: the lean's correction and the torques at the current lean.

    With the torques chosen for the joints' accelerations, the pendulum's rows leave a residual ``e``
    (rad/s^2); the correction solves the linearized two-point problem ``(I - T D2) delta = -T e``,
    ``T`` the sensitivity of the lean to its acceleration (from the Jacobian).
    """
    rate, acc = _derivatives(lean, h, D2)
    z = _states(q, qd, lean, rate)
    tau = _torques(model, z, qdd)
    f, J = _jacobian(model, z, tau)
    e = np.column_stack([f[:, S.PHI] - acc[:, 0], f[:, S.THETA] - acc[:, 1]])
    sensitivity = np.linalg.inv(J)[:, :2, 1:3]
    delta = _correction(-(sensitivity @ e[..., None])[..., 0], sensitivity, D2)
    return delta, tau, rate


def _targets(qdd: np.ndarray, lean_acc: np.ndarray) -> np.ndarray:
    """Accelerations (n, 4) in the order of q: the joints' from the reference, the lean's."""
    out = np.empty((qdd.shape[0], S.N_Q))
    out[:, S.Q1], out[:, S.Q2] = qdd[:, 0], qdd[:, 1]
    out[:, S.PHI], out[:, S.THETA] = lean_acc[:, 0], lean_acc[:, 1]
    return out


def _point_mass_guess(q, acc, params: Parameters, branch: int) -> np.ndarray:
    """Lean (phi, theta) that puts the pendulum's axis along ``(a_x, a_y, g)``: the point-mass answer."""
    from sipfbm.model import kinematics as kin

    beta1, _ = kin.passive_angles(q[:, 0], q[:, 1], params, branch=branch)
    psi1 = q[:, 0] + beta1
    c, s = np.cos(psi1), np.sin(psi1)
    ax, ay = c * acc[:, 0] + s * acc[:, 1], -s * acc[:, 0] + c * acc[:, 1]  # in the frame of link 2
    u = np.column_stack([ax, ay, np.full_like(ax, params.g)])
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    theta = np.arcsin(u[:, 0])
    phi = np.arctan2(-u[:, 1], u[:, 2])
    return np.column_stack([phi, theta])


def pendulum_time_constant(params: Parameters) -> float:
    """``sqrt((Ipx + mp lcp^2) / (mp g lcp))``, s: the time constant of the pendulum's fall about a fixed pivot.

    Parameters
    ----------
    params : Parameters
        The rig.
    """
    return math.sqrt((params.Ipx + params.mp * params.lcp**2) / (params.mp * params.g * params.lcp))


def _grid(reference: Reference, step: float, preview: float) -> np.ndarray:
    t0, t1 = reference.start - preview, max(reference.end + preview, reference.start + step)
    n = max(2, int(math.ceil((t1 - t0) / step)) + 1)
    return np.linspace(t0, t1, n)


def _second_difference(n: int, h: float):
    """The central second difference on ``n`` samples of spacing ``h`` (zero rows at both ends), sparse."""
    import scipy.sparse as sp

    main = np.full(n, -2.0)
    off = np.ones(n - 1)
    D2 = sp.diags([off, main, off], [-1, 0, 1], format="lil") / h**2
    D2[0, :] = 0.0
    D2[n - 1, :] = 0.0
    return D2.tocsr()


def _derivatives(lean: np.ndarray, h: float, D2) -> tuple[np.ndarray, np.ndarray]:
    """Rates (central differences) and accelerations (``D2``) of the lean samples."""
    return np.gradient(lean, h, axis=0, edge_order=2), D2 @ lean


def _correction(residual: np.ndarray, sensitivity: np.ndarray, D2) -> np.ndarray:
    """Solve ``delta - T (D2 delta) = residual`` for the lean correction (the stable inversion step).

    ``T`` (n, 2, 2) is the sensitivity of the pointwise solution to the lean's acceleration: the
    pendulum's ``lean = lean_qs + T lean''`` linearized. The operator ``I - T D2`` is well-posed (its
    symbol ``1 + T omega^2`` never vanishes for the inverted pendulum), where iterating
    ``lean <- lean_qs + T lean''`` would amplify the samples' high frequencies without bound.
    """
    import scipy.sparse as sp
    from scipy.sparse.linalg import spsolve

    n = residual.shape[0]
    T = sp.bsr_matrix((sensitivity, np.arange(n), np.arange(n + 1)), shape=(2 * n, 2 * n))
    M = sp.identity(2 * n, format="csr") - T @ sp.kron(D2, sp.identity(2), format="csr")
    return spsolve(M.tocsc(), residual.reshape(-1)).reshape(n, 2)


def feedforward(reference: Reference, params: Parameters, *, method: str = "inverse-dynamics", mode: str = "++",
                branch: int = 1, step: float = DEFAULT_STEP, margin: float = DEFAULT_MARGIN,
                lean_limit: float = DEFAULT_LEAN_LIMIT, tol: float = 1e-9, max_iterations: int = 40,
                preview: float | None = None) -> Feedforward:
    """The reference state and torques along ``reference`` for the rig ``params`` (see the module docstring).

    Parameters
    ----------
    reference : Reference
        The base path.
    params : Parameters
        The rig.
    method : {"inverse-dynamics", "quasi-static"}
        Whether to iterate step 3 of the module docstring, or stop at the quasi-static lean.
    mode : {"++", "+-", "-+", "--"}
        Working mode of the inverse kinematics.
    branch : {1, -1}
        Assembly branch of the model.
    step : float
        Spacing of the samples, s (interpolated by a cubic spline in between).
    margin : float
        Least singularity measure along the reference (:func:`sipfbm.tracking.references.check_reference`).
    lean_limit : float
        Largest tilt of the pendulum from the vertical, rad: checked on the estimate before, and on the
        model's lean after.
    tol : float
        The iteration stops when the lean changes by less than this, rad.
    max_iterations : int
        More than this many iterations: the reference is too fast, refused.
    preview : float, optional
        How long before the reference starts (and after it ends) the lean may act, s; default
        ``PREVIEW_TIME_CONSTANTS`` pendulum time constants (:func:`pendulum_time_constant`, 1.26 s on the
        paper's rig). Only ``method="inverse-dynamics"`` uses it: the stable inversion of the pendulum is
        not causal (to move off, the base must first let the pendulum fall a little the way it will
        lean, and that fall starts before the move, decaying as ``exp(-|t - start| / tau)``).

    Returns
    -------
    Feedforward

    Raises
    ------
    InfeasibleReferenceError
        Out of reach, too near a singularity, needing too much lean (``reason="lean"``), or too fast
        for the inverse dynamics to converge (``reason="dynamics"``); the message says where and when.
    SettingsError
        A bad ``method``, ``step``, ``tol`` or ``max_iterations``.
    """
    from sipfbm.model.dynamics import SIPFBM

    if method not in METHODS:
        raise SettingsError(f"method must be one of {', '.join(METHODS)}, got {method!r}", ("method",))
    step = real(step, "step", error=SettingsError, unit="s", positive=True, maximum=1.0)
    tol = real(tol, "tol", error=SettingsError, unit="rad", positive=True)
    max_iterations = real(max_iterations, "max_iterations", error=SettingsError, integer=True, minimum=1)
    check_reference(reference, params, margin=margin, lean_limit=lean_limit, mode=mode, branch=branch,
                    step=min(step, 1e-3))
    model = SIPFBM(params, branch=branch)
    if preview is None:
        preview = PREVIEW_TIME_CONSTANTS * pendulum_time_constant(params) if method == "inverse-dynamics" else 0.0
    preview = real(preview, "preview", error=SettingsError, unit="s", minimum=0.0, maximum=60.0)
    t = _grid(reference, step, preview)
    q, qd, qdd, s = _joint_reference(reference, t, params, mode, branch)
    lean = _point_mass_guess(q, s.acceleration, params, branch)
    h = float(t[1] - t[0])
    D2 = _second_difference(len(t), h)
    zero = np.zeros_like(lean)
    try:
        lean, tau = _newton(model, _states(q, qd, lean, zero), _targets(qdd, zero), lean,
                            np.zeros((len(t), S.N_INPUT)))
    except (np.linalg.LinAlgError, SipfbmError):
        _refuse_dynamics(reference, t, s.position, 0, math.inf)
    quasi_static, rate = lean.copy(), zero
    iterations, change = 0, 0.0
    while method != "quasi-static":
        try:
            delta, tau, rate = _bvp_step(model, q, qd, qdd, lean, h, D2)
        except (np.linalg.LinAlgError, SipfbmError):  # the iterate left the region where the model makes sense
            _refuse_dynamics(reference, t, s.position, iterations, math.inf)
        change = float(np.max(np.abs(delta)))
        iterations += 1
        if iterations > max_iterations or not np.isfinite(change) or change > 0.5:
            _refuse_dynamics(reference, t, s.position, iterations, change)
        lean = lean + delta
        if change < tol:
            break
    if method != "quasi-static":
        rate, _ = _derivatives(lean, h, D2)
        tau = _torques(model, _states(q, qd, lean, rate), qdd)
    z = _states(q, qd, lean, rate)
    ff = Feedforward(t, z, tau, s.position, quasi_static, reference, params,
                     {"method": method, "iterations": iterations, "last_change_rad": change if iterations else 0.0,
                      "peak_torque_Nm": float(np.abs(tau).max())})
    _check_lean(ff, lean_limit)
    ff.info["peak_lean_deg"] = float(np.degrees(ff.lean.max()))
    return ff


def _refuse_dynamics(reference, t, base, iterations, change) -> None:
    raise InfeasibleReferenceError(
        f"reference {reference!r} is too fast for the pendulum: the inverse dynamics did not converge in "
        f"{iterations} iterations (the lean still changed by {change:.3g} rad); slow it down",
        "dynamics", float(t[0]), (float(base[0, 0]), float(base[0, 1])))


def _check_lean(ff: Feedforward, lean_limit: float) -> None:
    lean = ff.lean
    if np.any(lean > lean_limit):
        i = int(np.argmax(lean > lean_limit))
        x, y = ff.base[i]
        raise InfeasibleReferenceError(
            f"reference {ff.reference!r} needs a lean of {math.degrees(lean[i]):.2f} deg at t = {ff.t[i]:.3f} s, "
            f"base ({1e3 * x:.1f}, {1e3 * y:.1f}) mm, beyond the limit {math.degrees(lean_limit):.1f} deg",
            "lean", float(ff.t[i]), (float(x), float(y)))
