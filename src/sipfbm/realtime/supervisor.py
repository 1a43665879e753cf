"""The safety supervisor: every command is checked here before it is sent.

Checks, in order, on each cycle's measurement ``y`` and the controller's torque:

1. the torque is finite (else: trip);
2. the tilt ``|phi|``, ``|theta|`` is within ``tilt_limit`` (else: trip);
3. the five-bar can be assembled at (q1, q2) and is at least
   ``singularity_limit`` from a parallel singularity (else: trip) -- 2 and 3
   are the compiled checks the simulator uses for its events;
4. on a tracking run (a supervisor given the run's ``reference``), the base
   (from the measured q1, q2) is within ``tracking_limit`` of where the
   reference is at that time (else: trip);
5. the torque is clipped to +-``tau_limit`` (counted, not a trip).

Checks 2 and 3 hold on a tracking run as on any other: the reference changes
where the base should be, never what the rig may do.

The watchdog (a plant that stops answering, or a cycle overrun by more than
``max_late_periods``) is fed by the loop runner through :meth:`Supervisor.trip`.
Once tripped, the supervisor stays tripped: every later command is zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from typing import Any

from sipfbm.core.checks import is_real
from sipfbm.core import state as S
from sipfbm.core.errors import SettingsError
from sipfbm.core.params import Parameters
from sipfbm.tracking.references import Reference, Tabulated
from sipfbm.core.stops import StopCode


#: Default largest distance of the base from its reference on a tracking run, m. Measured (docs/realtime.md,
#: "Tracking on the loop"): with feedforward and the schedule, the shipped references' peak errors are
#: 1.0 - 1.5 mm offline (the paper-experiment's encoders, filter and delay) and up to 4.5 mm on the simulated
#: rig on a loaded 2-core VM (2 % packet loss, two thirds of the deadlines missed); regulating to the moving
#: set point with the paper's K, without feedforward, peaks at 22 - 91 mm. 10 mm is twice the worst healthy
#: peak and a third of the 30 mm circle's radius.
DEFAULT_TRACKING_LIMIT = 10e-3


@dataclass(frozen=True)
class Limits:
    """Limits of the supervisor.

    Attributes
    ----------
    tau_limit : float
        Largest torque sent to either joint, N m. The default 1 N m is a
        software limit about twice the peak torque of the paper's simulation;
        the paper gives no gear ratio for its motors, so set it for your rig.
    tilt_limit : float
        Largest ``|phi|`` or ``|theta|``, rad (default 20 deg): past it the pendulum is
        lost and the drives are disabled.
    singularity_limit : float
        Smallest ``|sin(psi2 - psi1)|`` allowed (the parallel singularity).
    read_timeout : float
        The watchdog: longest time without a reading, s (default 20 ms). A
        plant whose process or socket is gone is detected at once (the next
        read fails); this bounds the silent case.
    max_late_periods : int
        The watchdog: a cycle that starts, or ends, more than this many periods
        late trips (default 20). Both defaults allow for the stalls of a shared,
        non-real-time machine (8 ms tripped two runs in three on the project's
        VM); they are short against the pendulum's time constant (0.14 s).
        Tighten them on PREEMPT_RT.
    tracking_limit : float
        On a tracking run, the largest distance of the base from the
        reference, m (default :data:`DEFAULT_TRACKING_LIMIT`, 10 mm); ignored
        by a supervisor without a reference.
    """

    tau_limit: float = 1.0
    tilt_limit: float = math.radians(20.0)
    singularity_limit: float = 0.05
    read_timeout: float = 20e-3
    max_late_periods: int = 20
    tracking_limit: float = DEFAULT_TRACKING_LIMIT

    def __post_init__(self) -> None:
        for name in ("tau_limit", "tilt_limit", "singularity_limit", "read_timeout", "tracking_limit"):
            v = getattr(self, name)
            if not (is_real(v) and v > 0):
                raise SettingsError(f"limit {name!r} must be a positive number, got {v!r}", (name,))
        if not (isinstance(self.max_late_periods, int) and not isinstance(self.max_late_periods, bool)
                and self.max_late_periods >= 1):
            raise SettingsError(f"limit 'max_late_periods' must be a positive integer, got "
                                f"{self.max_late_periods!r}", ("max_late_periods",))


@dataclass
class Verdict:
    """The supervisor's decision for one cycle.

    Attributes
    ----------
    tau : numpy.ndarray, shape (2,)
        The torque to send, N m (zero when tripped).
    tripped : bool
        The supervisor has tripped (now or earlier).
    reason : str
        Why it tripped (empty if not).
    clipped : bool
        The controller's torque was clipped to the limit this cycle.
    """

    tau: np.ndarray
    tripped: bool
    reason: str = ""
    clipped: bool = False


@dataclass
class Supervisor:
    """Checks each command before it is sent; see the module docstring.

    Attributes
    ----------
    limits : Limits
        What it checks against.
    params : Parameters
        The rig's parameters (for the five-bar's assembly and singularity check);
        keyword-only and required: a real rig's physics never defaults to Table 1.
    branch : int
        The five-bar's assembly branch, +1 or -1.
    reference : Reference or Tabulated, optional
        Keyword-only: a tracking run's base path (:mod:`sipfbm.tracking.references`; tabulated every 1 ms
        for the cycle's lookup). With it, a base farther than ``limits.tracking_limit`` from the
        reference trips, and :meth:`reference_at` says where the base should be.
    tripped : bool
        Once True, every later command is zero.
    reason : str
        The first trip's reason.
    clipped_count : int
        Cycles whose torque was clipped to ``limits.tau_limit``.
    """

    limits: Limits = field(default_factory=Limits)
    params: Parameters = field(kw_only=True)
    branch: int = 1
    tripped: bool = False
    reason: str = ""
    clipped_count: int = 0
    reference: Any = field(default=None, kw_only=True)

    def __post_init__(self) -> None:
        from sipfbm.engine.events import check_events

        if not isinstance(self.params, Parameters):  # on the hardware path a missing rig is an error, not Table 1
            raise SettingsError(f"the supervisor needs the rig's Parameters, got {type(self.params).__name__}",
                                ("params",))
        if not isinstance(self.limits, Limits):
            raise SettingsError(f"limits must be a Limits, got {type(self.limits).__name__}", ("limits",))

        self._events = check_events  # compiled: the same checks as the simulator's events
        self._p = self.params.as_array()
        self._beta = np.empty(2)
        if isinstance(self.reference, Reference):
            self.reference = Tabulated(self.reference)
        if self.reference is not None and not isinstance(self.reference, Tabulated):
            raise SettingsError(f"reference must be a sipfbm Reference, got {type(self.reference).__name__}",
                                ("reference",))
        self._tracked = [0, 0.0, 0.0]  # cycles checked against the reference, sum of squared errors (m^2), peak (m)

    def tracking_summary(self) -> dict[str, Any] | None:
        """The base's distance from the reference over the cycles checked (None without a reference).

        Returns
        -------
        dict or None
            ``rms_error_mm``, ``peak_error_mm`` (None before any cycle), ``checked_cycles`` and
            ``limit_mm``: the measured base (quantized readings) against the reference at each reading's
            time, the tripping cycle included.
        """
        if self.reference is None:
            return None
        n, sq, peak = self._tracked
        return {"rms_error_mm": 1e3 * math.sqrt(sq / n) if n else None, "peak_error_mm": 1e3 * peak if n else None,
                "checked_cycles": n, "limit_mm": 1e3 * self.limits.tracking_limit}

    def reference_at(self, t: float) -> tuple[float, float]:
        """Where the reference puts the base at ``t``, m; NaN without a reference.

        Parameters
        ----------
        t : float
            Time, s (the measurement's).
        """
        return (math.nan, math.nan) if self.reference is None else self.reference.at(t)

    def _off_reference(self, t: float, y) -> str:
        """Why the base is too far from the reference (empty if it is not); needs ``_beta`` of this ``y``."""
        xr, yr = self.reference.at(t)
        L, q1 = self.params.L, float(y[S.Q1])
        psi1 = q1 + float(self._beta[0])
        xb, yb = L * (math.cos(q1) + math.cos(psi1)), L * (math.sin(q1) + math.sin(psi1))
        error = math.hypot(xb - xr, yb - yr)
        tracked = self._tracked
        tracked[0] += 1
        tracked[1] += error * error
        tracked[2] = max(tracked[2], error)  # NaN propagates into the sum, and trips below
        if error <= self.limits.tracking_limit:  # False for NaN: a reference that cannot be read trips too
            return ""
        return (f"base {1e3 * error:.1f} mm from the reference, past the limit "
                f"{1e3 * self.limits.tracking_limit:g} mm at t = {t:.3f} s (base ({1e3 * xb:.1f}, {1e3 * yb:.1f}) mm, "
                f"reference ({1e3 * xr:.1f}, {1e3 * yr:.1f}) mm)")

    def _reason(self, code: int, y, t: float) -> str:
        if code == StopCode.FELL:
            tilt = max(abs(y[S.PHI]), abs(y[S.THETA]))
            return (f"tilt {math.degrees(tilt):.2f} deg past the limit "
                    f"{math.degrees(self.limits.tilt_limit):.1f} deg at t = {t:.3f} s")
        if code == StopCode.NEAR_SINGULAR:
            return (f"five-bar within {self.limits.singularity_limit:g} of a parallel singularity "
                    f"at q1 = {y[S.Q1]:.4f}, q2 = {y[S.Q2]:.4f} rad, t = {t:.3f} s")
        return f"five-bar out of its workspace at q1 = {y[S.Q1]:.4f}, q2 = {y[S.Q2]:.4f} rad, t = {t:.3f} s"

    def trip(self, reason: str) -> None:
        """Trip (first reason wins): from now on every command is zero.

        Parameters
        ----------
        reason : str
            Why, for the run's stop reason.
        """
        if not self.tripped:
            self.tripped = True
            self.reason = reason

    def check(self, t: float, y: np.ndarray, tau) -> Verdict:
        """The command to send for this cycle.

        Parameters
        ----------
        t : float
            Time of the measurement, s.
        y : numpy.ndarray, shape (8,)
            The measured state, see :mod:`sipfbm.core.state`.
        tau : array_like, shape (2,)
            The controller's torque, N m (anything else trips).

        Returns
        -------
        Verdict
        """
        zero = np.zeros(S.N_INPUT)
        if self.tripped:
            return Verdict(zero, True, self.reason)
        try:
            tau = np.asarray(tau, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            tau = np.full(1, np.nan)
        if tau.shape != (S.N_INPUT,) or not np.all(np.isfinite(tau)):
            self.trip(f"controller returned an invalid torque {tau.tolist()} at t = {t:.3f} s")
            return Verdict(zero, True, self.reason)
        code = self._events(np.ascontiguousarray(y, dtype=float), self._p, self.branch, self.limits.tilt_limit,
                            self.limits.singularity_limit, self._beta)
        if code:
            self.trip(self._reason(code, y, t))
            return Verdict(zero, True, self.reason)
        off = "" if self.reference is None else self._off_reference(t, y)
        if off:
            self.trip(off)
            return Verdict(zero, True, self.reason)
        lim = self.limits.tau_limit
        clipped = bool(np.any(np.abs(tau) > lim))
        if clipped:
            self.clipped_count += 1
        return Verdict(np.clip(tau, -lim, lim), False, "", clipped)
