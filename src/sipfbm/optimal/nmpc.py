"""Nonlinear model predictive control of the SIP+FBM: a controller of the usual protocol.

Every ``period`` s the controller solves, from the measured state ``y``, the
multiple-shooting problem over ``horizon`` intervals of ``period`` s (``substeps``
RK4 steps each, the CasADi model)

.. math::

    \\min \\sum_{k=0}^{N-1} \\left( \\tilde z_k^T Q \\tilde z_k + \\tau_k^T G \\tau_k \\right)
    + \\tilde z_N^T P \\tilde z_N, \\qquad \\tilde z = z - z_{ref},

subject to the shooting equations, ``|tau_i| <= tau_limit``, ``|phi|, |theta| <=
tilt_limit`` and the singularity measures ``sin beta1, sin beta2, branch
sin(psi2 - psi1) >= margin`` at nodes 1..N. ``Q``, ``G`` are the paper's weights
per sample, ``P`` the discrete LQR's Riccati solution at ``z_ref`` for the
period (so the tail is the LQR's cost-to-go). The first torque is held for the
period (the 1 kHz loop calls the controller every sample; it re-solves only at
the period's start).

Two variants:

* ``"rti"``: the real-time iteration, one Gauss-Newton SQP step per period
  from the shifted previous solution (:mod:`sipfbm.optimal._rti`, a condensed QP
  solved by qpOASES);
* ``"full"``: IPOPT to convergence, warm-started from the shifted previous
  primal and dual solution.

Every solve is timed with the controller's ``clock`` (injectable, for tests).
A solve that takes longer than ``deadline`` (default: the period) or fails is
not used: the controller applies the LQR torque ``-K (y - z_ref)`` (clipped)
for that period instead and counts it (:meth:`NMPCController.summary`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from sipfbm.core import state as S
from sipfbm.core.checks import real
from sipfbm.control.controllers import BaseController
from sipfbm.control.lqr import PAPER_G, PAPER_Q
from sipfbm.core.errors import SettingsError
from sipfbm.core.params import Parameters
from sipfbm.optimal.deps import call_solver
from sipfbm.model.casadi_form import linearize, model_for, parameter_vector, rk4_step

#: NMPC variants.
VARIANTS = ("rti", "full")


#: A slack above this (in the constraint's units: rad, or a singularity measure) counts as a relaxation.
SOFTENED_TOL = 1e-6


@dataclass(frozen=True)
class NMPCOptions:
    """Horizon, period and limits of :class:`NMPCController`.

    Attributes
    ----------
    variant : {"rti", "full"}
    horizon : int
        Shooting intervals ``N``.
    period : float
        Interval and update period, s.
    substeps : int
        RK4 steps per interval.
    tau_limit : float
        Largest ``|tau_i|``, N m.
    tilt_limit : float
        Largest predicted ``|phi|``, ``|theta|``, rad.
    margin : float
        Smallest predicted singularity measure (both kinds).
    deadline : float or None
        Longest usable solve, s; default the period.
    compile : bool
        RTI: compile the linearization to C once (cached on disk; about 20 s
        the first time), else run it on CasADi's virtual machine (10 x slower).
    soft_penalty : float or None
        RTI: the tilt and singularity-margin constraints are soft, one slack per node at this cost
        per unit (an exact penalty: the hard solution whenever one exists), so a noisy or quantized
        state never makes the QP infeasible; None: hard constraints (a QP that has no solution is
        a failed solve, the LQR torque used).
    """

    variant: str = "rti"
    horizon: int = 30
    period: float = 0.01
    substeps: int = 1
    tau_limit: float = 1.0
    tilt_limit: float = math.radians(25.0)
    margin: float = 0.2
    deadline: float | None = None
    compile: bool = True
    soft_penalty: float | None = 1e4

    def __post_init__(self) -> None:
        def err(name, detail):
            return SettingsError(f"{name} {detail}", (name,))

        if self.variant not in VARIANTS:
            raise SettingsError(f"variant must be one of {VARIANTS}, got {self.variant!r}", ("variant",))
        real(self.horizon, "horizon", error=err, integer=True, minimum=2, maximum=500)
        real(self.period, "period", error=err, unit="s", positive=True, maximum=0.5)
        real(self.substeps, "substeps", error=err, integer=True, minimum=1, maximum=50)
        real(self.tau_limit, "tau_limit", error=err, unit="N m", positive=True, maximum=1e3)
        real(self.tilt_limit, "tilt_limit", error=err, unit="rad", positive=True, maximum=math.pi / 2)
        real(self.margin, "margin", error=err, minimum=0.0, maximum=0.99)
        if self.deadline is not None:
            real(self.deadline, "deadline", error=err, unit="s", positive=True, maximum=10.0)
        if self.soft_penalty is not None:
            real(self.soft_penalty, "soft_penalty", error=err, positive=True, maximum=1e9)


@dataclass
class SolveStats:
    """Solve times and outcomes of an NMPC run.

    Attributes
    ----------
    times : list of float
        Every solve's duration on the controller's clock, s.
    late : int
        Solves longer than the deadline (the LQR torque was used).
    failed : int
        Solves that failed (QP or IPOPT status; the LQR torque was used).
    softened : int
        RTI solves whose soft constraints were relaxed (a slack above :data:`SOFTENED_TOL`): the
        predicted states could not all be kept within the tilt and margin limits.
    """

    times: list
    late: int = 0
    failed: int = 0
    softened: int = 0

    def summary(self) -> dict:
        """Counts and p50 / p99 / worst solve times, ms (None without solves)."""
        t = 1e3 * np.asarray(self.times, dtype=float)
        pick = (lambda f: float(f(t))) if t.size else (lambda f: None)
        return {"solves": int(t.size), "p50_ms": pick(lambda a: np.percentile(a, 50)),
                "p99_ms": pick(lambda a: np.percentile(a, 99)), "worst_ms": pick(np.max),
                "mean_ms": pick(np.mean), "late": self.late, "failed": self.failed, "softened": self.softened,
                "fallbacks": self.late + self.failed}


class NMPCController(BaseController):
    """Constrained NMPC (RTI or IPOPT) with an LQR fallback when a solve is late or fails.

    Parameters
    ----------
    params : Parameters, optional
        The model's rig (default Table 1).
    options : NMPCOptions, optional
    z_ref : array_like, shape (8,), optional
        Set point (an upright equilibrium); default the paper's.
    branch : {1, -1}
    clock : callable, optional
        ``clock() -> s``, the clock solves are timed with (default
        :func:`time.perf_counter`); tests pass a fake one.

    Attributes
    ----------
    stats : SolveStats
    K : numpy.ndarray, shape (2, 8)
        The fallback's gain (discrete LQR at ``z_ref`` for the period).
    """

    def __init__(self, params: Parameters | None = None, options: NMPCOptions | None = None, z_ref=None,
                 branch: int = 1, clock: Callable[[], float] = time.perf_counter) -> None:
        self.params = params or Parameters()
        self.options = options or NMPCOptions()
        self.branch = branch
        self.clock = clock
        self.z_ref = S.PAPER_EQUILIBRIUM.copy() if z_ref is None else np.array(z_ref, dtype=float)
        if self.z_ref.shape != (S.N_STATE,) or not np.all(np.isfinite(self.z_ref)):
            raise SettingsError(f"z_ref must be a finite (8,) state, got {z_ref!r}", ("z_ref",))
        self._p = parameter_vector(self.params)  # a rig the CasADi model does not describe is refused
        self.Q, self.G = PAPER_Q.copy(), PAPER_G.copy()
        self.P, self.K = self._terminal()
        opts = self.options
        self._step = rk4_step(model_for(self._p, branch), opts.substeps)
        self._solver = self._make_solver()
        self.reset()

    def _terminal(self) -> tuple[np.ndarray, np.ndarray]:
        import scipy.linalg

        from sipfbm.control.lqr import zoh

        A, B = zoh(*linearize(self.z_ref, np.zeros(S.N_INPUT), self.params, self.branch), self.options.period)
        P = scipy.linalg.solve_discrete_are(A, B, self.Q, self.G)
        return P, np.linalg.solve(self.G + B.T @ P @ B, B.T @ P @ A)

    def _make_solver(self):
        o = self.options
        if o.variant == "rti":
            from sipfbm.optimal._rti import RTIStep

            return RTIStep(o.horizon, o.period, o.substeps, self.branch, self._p, o.compile,
                           soft=o.soft_penalty is not None)
        from sipfbm.optimal._mpcnlp import FullNMPC

        return FullNMPC(o, self.branch, self._p, self.Q, self.G, self.P)

    @property
    def control_period(self) -> float:
        """How often the controller re-solves, s (``options.period``): the 1 kHz loop hosts it beside the cycle."""
        return float(self.options.period)

    @property
    def deadline(self) -> float:
        """Longest usable solve, s."""
        return self.options.period if self.options.deadline is None else float(self.options.deadline)

    def reset(self) -> None:
        """Forget the warm start, the held torque and the statistics."""
        self.stats = SolveStats(times=[])
        self._xbar = None
        self._ubar = None
        self._next = -math.inf
        self._held = np.zeros(S.N_INPUT)
        if self.options.variant == "full":
            self._solver.reset()

    def lqr_torque(self, y: np.ndarray) -> np.ndarray:
        """The fallback ``-K (y - z_ref)``, clipped to the torque limit, N m, (2,).

        Parameters
        ----------
        y : numpy.ndarray, shape (8,)
        """
        lim = self.options.tau_limit
        return np.clip(-self.K @ (y - self.z_ref), -lim, lim)

    def _rollout(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Initial guess: the clipped LQR's prediction from y."""
        n, h = self.options.horizon, self.options.period
        x = np.empty((n + 1, S.N_STATE))
        u = np.empty((n, S.N_INPUT))
        x[0] = y
        for k in range(n):
            u[k] = self.lqr_torque(x[k])
            x[k + 1] = np.array(self._step(x[k], u[k], self._p, h)).ravel()
        return x, u

    def _shift(self) -> None:
        """The previous solution moved one interval on, the LQR's step appended."""
        x, u = self._xbar, self._ubar
        u_last = self.lqr_torque(x[-1])
        x_last = np.array(self._step(x[-1], u_last, self._p, self.options.period)).ravel()
        self._xbar = np.vstack([x[1:], x_last])
        self._ubar = np.vstack([u[1:], u_last])

    def _solve(self, y: np.ndarray) -> np.ndarray | None:
        """One solve from y (the variant's), updating the warm start; the first torque, or None on failure."""
        if self._xbar is None or not np.all(np.isfinite(self._xbar)):
            self._xbar, self._ubar = self._rollout(y)
        else:
            self._shift()
        if self.options.variant == "rti":
            return self._rti(y)
        result = self._solver.solve(y, self.z_ref, self._xbar, self._ubar)
        if result is None:
            return None
        self._xbar, self._ubar = result
        return self._ubar[0].copy()

    def _rti(self, y: np.ndarray) -> np.ndarray | None:
        from sipfbm.optimal._rti import condense, qp_matrices, soften

        o = self.options
        Fk, A, B, m, C = self._solver.linearize(self._xbar, self._ubar)
        if not all(np.all(np.isfinite(a)) for a in (Fk, A, B, m, C)):
            # the guess left the model's domain (a five-bar that cannot assemble): a noisy rate can send the
            # rollout there. Start again from the measured state held still, which assembles.
            self._xbar, self._ubar = np.tile(y, (o.horizon + 1, 1)), np.zeros((o.horizon, S.N_INPUT))
            self._xbar[:, S.VEL] = 0.0
            self._xbar[0] = y
            Fk, A, B, m, C = self._solver.linearize(self._xbar, self._ubar)
            if not all(np.all(np.isfinite(a)) for a in (Fk, A, B, m, C)):
                return None
        c, Su = condense(y - self._xbar[0], Fk, A, B, self._xbar)
        qp = qp_matrices(c, Su, self._xbar, self._ubar, self.z_ref, self.Q, self.G, self.P, m, C,
                         (o.tau_limit, o.tilt_limit, o.margin))
        n = o.horizon
        if o.soft_penalty is not None:
            qp = soften(qp, n, o.soft_penalty)
        sol = call_solver(self._solver.qp, **qp)
        if not self._solver.qp.stats().get("success", False):
            return None
        x = np.array(sol["x"]).ravel()
        if not np.all(np.isfinite(x)):
            return None
        du = x[: S.N_INPUT * n]
        if o.soft_penalty is not None and x[S.N_INPUT * n:].max() > SOFTENED_TOL:
            self.stats.softened += 1
        self._ubar = self._ubar + du.reshape((n, S.N_INPUT))
        dx = c + Su @ du
        self._xbar = np.vstack([y, self._xbar[1:] + dx])
        return np.clip(self._ubar[0], -o.tau_limit, o.tau_limit)

    def law(self, t: float, y: np.ndarray) -> np.ndarray:
        """The held torque of the current period, re-solved at each period's start, N m, (2,).

        Parameters
        ----------
        t : float
            Time, s.
        y : numpy.ndarray, shape (8,)
            Measured state (checked by the base's ``__call__``).
        """
        if t < self._next - 1e-9:
            return self._held.copy()
        period = self.options.period
        self._next = (math.floor(t / period + 1e-9) + 1) * period
        start = self.clock()
        tau = self._solve(y)
        elapsed = self.clock() - start
        self.stats.times.append(elapsed)
        if tau is None:
            self.stats.failed += 1
            self._xbar = None  # restart from the LQR's prediction next time
            tau = self.lqr_torque(y)
        elif elapsed > self.deadline:
            self.stats.late += 1
            tau = self.lqr_torque(y)
        self._held = tau
        return tau.copy()

    def summary(self) -> dict:
        """Solve-time statistics (ms) and fallback counts, with the options.

        Returns
        -------
        dict
        """
        o = self.options
        return {"variant": o.variant, "horizon": o.horizon, "period_s": o.period, "deadline_s": self.deadline,
                **self.stats.summary()}

    def __repr__(self) -> str:
        o = self.options
        return (f"NMPCController({o.variant}, N={o.horizon}, period={o.period:g} s, tau_limit={o.tau_limit:g}, "
                f"margin={o.margin:g})")


def benchmark_factory(params: Parameters, dt: float) -> NMPCController:
    """An RTI NMPC for ``sipfbm benchmark`` (``--controller sipfbm.optimal.nmpc:benchmark_factory``).

    Parameters
    ----------
    params : Parameters
        The rig the controller is designed for.
    dt : float
        The loop's sample period, s; the NMPC's period is the multiple of it nearest 10 ms.

    Returns
    -------
    NMPCController
        RTI, N = 30, 1 N m, margin 0.2, wall-clock lateness (fallbacks counted in :meth:`~NMPCController.summary`).
    """
    period = dt * max(1, round(0.01 / dt))
    return NMPCController(params, NMPCOptions(period=period))
