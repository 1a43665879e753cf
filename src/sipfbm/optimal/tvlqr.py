"""Time-varying LQR along a plan: a controller of the usual protocol (``reset()``, ``__call__(t, y)``).

The plan's torques are sampled at the controller's period ``dt`` (zero-order
hold); the nominal states at the samples are the plan's nodes, each carried
forward over its interval by RK4 steps of ``dt`` of the CasADi model. Along
them, the linearization of the sampled model ``z_{j+1} = F(z_j, tau_j)``
(CasADi's AD of the RK4 step) gives ``A_j, B_j``, and the discrete
time-varying Riccati recursion, backwards from the infinite-horizon solution at
the goal,

.. math::

    K_j = (G + B_j^T P_{j+1} B_j)^{-1} B_j^T P_{j+1} A_j, \\qquad
    P_j = Q + A_j^T P_{j+1} (A_j - B_j K_j),

gives the gains of ``tau = tau_j - K_j (y - z_j)``. After the plan's end the
controller holds the goal with the stationary gain (discrete LQR at the goal).
The weights default to the paper's ``Q``, ``G``.
"""

from __future__ import annotations

import math

import numpy as np

from sipfbm.core import state as S
from sipfbm.control.controllers import BaseController
from sipfbm.core.checks import real_array
from sipfbm.control.lqr import PAPER_G, PAPER_Q
from sipfbm.core.errors import SettingsError
from sipfbm.optimal.deps import require_casadi
from sipfbm.model.casadi_form import model_for, parameters_of, rk4_step


def _nominal(plan, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Nominal states (J + 1, 8) and torques (J, 2) at the samples j dt, j < J = ceil(T / dt)."""
    step = rk4_step(model_for(plan.params, plan.branch), 1)
    J = int(math.ceil(plan.duration / dt - 1e-9))
    t = np.arange(J) * dt
    tau = np.array([plan.torque_at(tj) for tj in t])
    node = np.minimum(np.searchsorted(plan.t, t, side="right") - 1, len(plan.tau) - 1)
    z = np.empty((J + 1, S.N_STATE))
    z[0] = plan.z[0]
    for j in range(J):
        x = plan.z[node[j]] if j == 0 or node[j] != node[j - 1] else z[j]
        z[j] = x  # re-anchored on the plan's node at the first sample of each interval
        z[j + 1] = np.array(step(x, tau[j], plan.params, dt)).ravel()
    z[J] = plan.z[-1]
    return z, tau


def _riccati_gains(A: np.ndarray, B: np.ndarray, Q, G, P_end) -> np.ndarray:
    """K_j (J, 2, 8) of the backward recursion from ``P_end``."""
    P = P_end
    K = np.empty((A.shape[0], S.N_INPUT, S.N_STATE))
    for j in range(A.shape[0] - 1, -1, -1):
        a, b = A[j], B[j]
        PB = P @ b
        K[j] = np.linalg.solve(G + b.T @ PB, PB.T @ a)
        P = Q + a.T @ P @ (a - b @ K[j])
        P = 0.5 * (P + P.T)
    return K


class TVLQRController(BaseController):
    """Time-varying LQR along a :class:`~sipfbm.optimal.plan.Plan`, then LQR at its goal.

    Parameters
    ----------
    plan : Plan
    dt : float
        Controller period, s (the simulator's ``dt``; default 1 ms).
    Q : array_like, shape (8, 8), optional
        State weight; default :data:`sipfbm.control.lqr.PAPER_Q`.
    G : array_like, shape (2, 2), optional
        Input weight; default :data:`sipfbm.control.lqr.PAPER_G`.
    tau_limit : float, optional
        Clip of ``|tau_i|``, N m; default the plan's torque limit.
    t0 : float
        When the plan starts, s (the controller holds the start before).

    Attributes
    ----------
    z_nominal : numpy.ndarray, shape (J + 1, 8)
    tau_nominal : numpy.ndarray, shape (J, 2)
    K : numpy.ndarray, shape (J, 2, 8)
        Gains at the samples.
    K_goal, K_start : numpy.ndarray, shape (2, 8)
        Stationary gains at the goal and the start.
    """

    def __init__(self, plan, dt: float = 1e-3, Q=None, G=None, tau_limit: float | None = None,
                 t0: float = 0.0) -> None:
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and 0 < dt <= 0.1):
            raise SettingsError(f"dt must be a period in (0, 0.1] s, got {dt!r}", ("dt",))
        if not (isinstance(t0, (int, float)) and math.isfinite(t0) and t0 >= 0):
            raise SettingsError(f"t0 must be a time >= 0 s, got {t0!r}", ("t0",))
        self.plan, self.dt, self.t0 = plan, float(dt), float(t0)
        self.Q = PAPER_Q.copy() if Q is None else real_array(Q, "Q", (S.N_STATE, S.N_STATE))
        self.G = PAPER_G.copy() if G is None else real_array(G, "G", (S.N_INPUT, S.N_INPUT))
        limit = plan.options.tau_limit if tau_limit is None else tau_limit
        self.tau_limit = float(real_array(limit, "tau_limit", ()))
        self.z_nominal, self.tau_nominal = _nominal(plan, self.dt)
        A, B = self._sampled_jacobians()
        P_goal, self.K_goal = self._stationary(plan.z[-1])
        _, self.K_start = self._stationary(plan.z[0])
        self.K = _riccati_gains(A, B, self.Q, self.G, P_goal)

    def _sampled_jacobians(self) -> tuple[np.ndarray, np.ndarray]:
        ca = require_casadi("TVLQR")
        step = rk4_step(model_for(self.plan.params, self.plan.branch), 1)
        z, u = ca.SX.sym("z", S.N_STATE), ca.SX.sym("u", S.N_INPUT)
        x = step(z, u, self.plan.params, self.dt)
        jac = ca.Function("AB", [z, u], [ca.jacobian(x, z), ca.jacobian(x, u)])
        J = len(self.tau_nominal)
        A, B = jac.map(J)(self.z_nominal[:J].T, self.tau_nominal.T)
        A = np.array(A).reshape((S.N_STATE, J, S.N_STATE)).transpose(1, 0, 2)  # [A_0, A_1, ...] side by side
        B = np.array(B).reshape((S.N_STATE, J, S.N_INPUT)).transpose(1, 0, 2)
        return A, B

    def _stationary(self, z_eq) -> tuple[np.ndarray, np.ndarray]:
        from sipfbm.model.casadi_form import linearize
        from sipfbm.control.lqr import dlqr

        params = parameters_of(self.plan.params)
        design = dlqr(*linearize(z_eq, np.zeros(S.N_INPUT), params, self.plan.branch), self.dt, self.Q, self.G,
                      z_eq=z_eq)
        return design.P, design.K

    def law(self, t: float, y: np.ndarray) -> np.ndarray:
        """Torques ``tau_j - K_j (y - z_j)`` at the sample of ``t`` (unclipped), N m, (2,).

        Parameters
        ----------
        t : float
            Time, s.
        y : numpy.ndarray, shape (8,)
            Measured state (checked by the base's ``__call__``).
        """
        j = int(math.floor((t - self.t0) / self.dt + 1e-6))
        if j < 0:
            tau = -self.K_start @ (y - self.plan.z[0])
        elif j >= len(self.tau_nominal):
            tau = -self.K_goal @ (y - self.plan.z[-1])
        else:
            tau = self.tau_nominal[j] - self.K[j] @ (y - self.z_nominal[j])
        return tau

    def __repr__(self) -> str:
        return (f"TVLQRController(plan {self.plan.duration:.3g} s, {len(self.tau_nominal)} samples of "
                f"{self.dt:g} s, tau_limit={self.tau_limit:g})")
