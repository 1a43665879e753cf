"""Point-to-point base moves by trajectory optimization (multiple shooting, IPOPT).

The base goes from rest, upright, at ``start`` to rest, upright, at ``goal``
(both in the base plane, m; working mode "++" on the model's branch). The
decision variables are the states at ``N + 1`` nodes and a torque held over each
of the ``N`` intervals (zero-order hold); each interval is ``substeps`` RK4 steps
of the CasADi model (:mod:`sipfbm.model.casadi_form`), whose end must meet the next
node. Constraints at every node: ``|tau_i| <= tau_limit``, ``|phi|, |theta| <=
tilt_limit``, and the singularity measures ``sin beta1``, ``sin beta2``
(serial) and ``branch sin(psi2 - psi1)`` (parallel) at least ``margin``.

Objectives:

* ``"effort"`` (fixed duration ``T``): :math:`\\int_0^T |\\tau|^2 dt`, N^2 m^2 s;
* ``"time"``: the duration ``T`` (free in ``[t_min, t_max]``) plus a small
  effort term (``1e-3`` times the above) that makes the torques unique.

A request IPOPT cannot meet ends in :class:`PlanError` with IPOPT's status.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sipfbm.model import kinematics as kin
from sipfbm.core import state as S
from sipfbm.core.errors import SettingsError, SingularityError, SipfbmError
from sipfbm.core.params import Parameters
from sipfbm.model.casadi_form import parameter_vector
from sipfbm.optimal.plan_options import (
    MARGIN,
    OBJECTIVES,
    SOLVED,
    TAU_LIMIT,
    TILT_LIMIT,
    TIME_EFFORT_WEIGHT,
    PlanOptions,
)

__all__ = ["MARGIN", "OBJECTIVES", "SOLVED", "TAU_LIMIT", "TILT_LIMIT", "TIME_EFFORT_WEIGHT", "Plan", "PlanError",
           "PlanOptions", "plan_move"]

class PlanError(SipfbmError):
    """IPOPT found no plan (infeasible limits, too short a time); ``status`` is IPOPT's return status.

    Parameters
    ----------
    message : str
        One line naming the request and IPOPT's status.
    status : str
        IPOPT's ``return_status``.
    """

    def __init__(self, message: str, status: str) -> None:
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class Plan:
    """A planned move: states at the nodes and the torque held over each interval.

    Attributes
    ----------
    t : numpy.ndarray, shape (N + 1,)
        Node times, s (``t[0] = 0``, ``t[-1] = T``).
    z : numpy.ndarray, shape (N + 1, 8)
        States at the nodes, :mod:`sipfbm.core.state`.
    tau : numpy.ndarray, shape (N, 2)
        Torque on ``[t[k], t[k+1])``, N m.
    status : str
        IPOPT's return status.
    objective : str
        ``"effort"`` or ``"time"``.
    cost : float
        Objective value at the solution.
    start, goal : tuple of float
        Base positions, m.
    options : PlanOptions
    branch : int
        Assembly branch of the model.
    params : numpy.ndarray, shape (18,) or (34,)
        The rig's parameters as the CasADi model takes them (:func:`sipfbm.model.casadi_form.parameter_vector`:
        Table 1's 18, then the friction and rotor terms for a rig that has them).
    iterations : int
        IPOPT iterations.
    wall_time_s : float
        Wall time of the solve (with the NLP's construction), s.
    """

    t: np.ndarray
    z: np.ndarray
    tau: np.ndarray
    status: str
    objective: str
    cost: float
    start: tuple[float, float]
    goal: tuple[float, float]
    options: PlanOptions
    branch: int
    params: np.ndarray
    iterations: int = 0
    wall_time_s: float = float("nan")

    @property
    def duration(self) -> float:
        """``T``, s."""
        return float(self.t[-1])

    @property
    def success(self) -> bool:
        """Whether IPOPT's status is one of :data:`SOLVED`."""
        return self.status in SOLVED

    def torque_at(self, t: float) -> np.ndarray:
        """The planned torque at time ``t`` (zero-order hold; zero before 0 and after ``T``), N m, (2,).

        Parameters
        ----------
        t : float
            Time, s.
        """
        if t < 0 or t >= self.t[-1]:
            return np.zeros(S.N_INPUT)
        k = min(int(np.searchsorted(self.t, t, side="right")) - 1, len(self.tau) - 1)
        return self.tau[k].copy()

    def save(self, path: str | Path) -> Path:
        """Write the plan as ``.npz`` (a temporary file renamed into place).

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
        """
        from sipfbm.optimal import planio

        return planio.save(self, Path(path))

    @classmethod
    def load(cls, path: str | Path) -> "Plan":
        """Read a plan written by :meth:`save`.

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Plan

        Raises
        ------
        SettingsError
            The file is not a plan (missing or malformed arrays).
        """
        from sipfbm.optimal import planio

        return planio.load(cls, Path(path))


def _check_point(point, name: str, params: Parameters, margin: float, branch: int) -> tuple[float, float, float]:
    """(q1, q2) of a base position (mode "++") on ``branch`` with both measures >= margin, else an error."""
    try:
        xb, yb = (float(v) for v in point)
    except (TypeError, ValueError):
        raise SettingsError(f"{name} must be a base position (xb, yb) in m, got {point!r}", (name,)) from None
    if not (math.isfinite(xb) and math.isfinite(yb)):
        raise SettingsError(f"{name} must be finite, got ({xb}, {yb}) m", (name,))
    q1, q2 = kin.inverse(xb, yb, params, mode="++")
    b = kin.branch_of(q1, q2, xb, yb, params)
    if b != branch:
        raise SingularityError(f"{name} ({1e3 * xb:.1f}, {1e3 * yb:.1f}) mm is on assembly branch {b:+d} in mode ++, "
                               f"not on the model's {branch:+d}")
    m = kin.singularity_measure(q1, q2, params, branch)
    if min(m.serial, m.parallel) < margin:
        kind = "serial" if m.serial < m.parallel else "parallel"
        raise SingularityError(f"{name} ({1e3 * xb:.1f}, {1e3 * yb:.1f}) mm is within the singularity margin: "
                               f"{kind} measure {min(m.serial, m.parallel):.3f} < {margin:g}")
    return float(q1), float(q2), float(min(m.serial, m.parallel))


def _initial_guess(start, goal, params: Parameters, n: int, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """States along a minimum-jerk straight line of the base (mode "++"), upright; zero torques."""
    s = np.linspace(0.0, 1.0, n + 1)
    shape = 10 * s**3 - 15 * s**4 + 6 * s**5
    xb = start[0] + (goal[0] - start[0]) * shape
    yb = start[1] + (goal[1] - start[1]) * shape
    q1, q2 = kin.inverse(xb, yb, params, mode="++")
    z = np.zeros((n + 1, S.N_STATE))
    z[:, S.Q1], z[:, S.Q2] = np.unwrap(q1), np.unwrap(q2)
    h = duration / n
    z[:, S.DQ1] = np.gradient(z[:, S.Q1], h)
    z[:, S.DQ2] = np.gradient(z[:, S.Q2], h)
    return z, np.zeros((n, S.N_INPUT))


def plan_move(start, goal, params: Parameters | None = None, options: PlanOptions | None = None, *,
              branch: int = 1, ipopt_options: dict | None = None) -> Plan:
    """Plan a rest-to-rest move of the balanced pendulum's base from ``start`` to ``goal``.

    Parameters
    ----------
    start, goal : sequence of 2 floats
        Base positions (xb, yb), m; working mode "++" on ``branch``, both
        singularity measures at least ``options.margin``.
    params : Parameters, optional
        Default Table 1.
    options : PlanOptions, optional
        Objective, duration, discretization and limits (defaults: effort, 2 s,
        40 intervals of 4 RK4 steps, 1 N m, 10 deg, margin 0.2).
    branch : {1, -1}
        Assembly branch of the model.
    ipopt_options : dict, optional
        Extra IPOPT options (e.g. ``{"max_iter": 200}``).

    Returns
    -------
    Plan
        Its ``status`` is one of :data:`SOLVED`.

    Raises
    ------
    UnreachableError, SingularityError
        ``start`` or ``goal`` out of reach, on the other branch, or within the margin.
    SettingsError
        A bad option.
    PlanError
        IPOPT found no feasible plan; the message gives its status.
    OptionalDependencyError
        CasADi is not installed.
    """
    from sipfbm.optimal._transcription import solve

    params = params or Parameters()
    p = parameter_vector(params)  # a rig the CasADi model does not describe is refused, not planned as Table 1
    options = options or PlanOptions()
    q_start = _check_point(start, "start", params, options.margin, branch)
    q_goal = _check_point(goal, "goal", params, options.margin, branch)
    z0 = S.upright_state(q_start[0], q_start[1])
    zN = S.upright_state(q_goal[0], q_goal[1])
    guess = _initial_guess(tuple(map(float, start)), tuple(map(float, goal)), params, options.intervals,
                           options.duration)
    t0 = time.perf_counter()
    sol = solve(z0, zN, guess, p, options, branch, ipopt_options or {})
    wall = time.perf_counter() - t0
    what = (f"plan from ({1e3 * float(start[0]):.1f}, {1e3 * float(start[1]):.1f}) mm to "
            f"({1e3 * float(goal[0]):.1f}, {1e3 * float(goal[1]):.1f}) mm")
    if sol["status"] not in SOLVED:
        raise PlanError(f"no {what} within the limits (tau <= {options.tau_limit:g} N m, tilt <= "
                        f"{math.degrees(options.tilt_limit):.3g} deg, margin {options.margin:g}): IPOPT status "
                        f"{sol['status']}", sol["status"])
    t = np.linspace(0.0, sol["T"], options.intervals + 1)
    return Plan(t, sol["z"], sol["tau"], sol["status"], options.objective, sol["cost"],
                (float(start[0]), float(start[1])), (float(goal[0]), float(goal[1])), options, branch,
                p, sol["iterations"], wall)
