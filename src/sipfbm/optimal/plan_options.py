"""What a planned move must respect and how it is discretized (:class:`PlanOptions`), with the defaults."""

from __future__ import annotations

import math
from dataclasses import dataclass

from sipfbm.core.checks import real
from sipfbm.core.errors import SettingsError

#: IPOPT statuses that count as a solution.
SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: Objectives of :func:`plan_move`.
OBJECTIVES = ("effort", "time")
#: Default limits: torque, N m; tilt, rad; singularity margin (the references' default).
TAU_LIMIT = 1.0
TILT_LIMIT = math.radians(10.0)
MARGIN = 0.2
#: Weight of the effort term in the minimum-time objective, 1/(N^2 m^2).
TIME_EFFORT_WEIGHT = 1e-3


@dataclass(frozen=True)
class PlanOptions:
    """What a plan must respect and how it is discretized.

    Attributes
    ----------
    objective : {"effort", "time"}
    duration : float
        ``T`` of an ``"effort"`` plan, s; the initial guess of a ``"time"`` plan.
    intervals : int
        Shooting intervals ``N``.
    substeps : int
        RK4 steps per interval.
    tau_limit : float
        Largest ``|tau_i|``, N m.
    tilt_limit : float
        Largest ``|phi|``, ``|theta|``, rad.
    margin : float
        Smallest singularity measure (both kinds), in [0, 0.99].
    t_min, t_max : float
        Bounds of ``T`` in a ``"time"`` plan, s.
    """

    objective: str = "effort"
    duration: float = 2.0
    intervals: int = 40
    substeps: int = 4
    tau_limit: float = TAU_LIMIT
    tilt_limit: float = TILT_LIMIT
    margin: float = MARGIN
    t_min: float = 0.2
    t_max: float = 10.0

    def __post_init__(self) -> None:
        def err(name, detail):
            return SettingsError(f"{name} {detail}", (name,))

        if self.objective not in OBJECTIVES:
            raise SettingsError(f"objective must be one of {OBJECTIVES}, got {self.objective!r}", ("objective",))
        real(self.duration, "duration", error=err, unit="s", minimum=1e-3, maximum=600.0)
        real(self.intervals, "intervals", error=err, integer=True, minimum=2, maximum=2000)
        real(self.substeps, "substeps", error=err, integer=True, minimum=1, maximum=100)
        real(self.tau_limit, "tau_limit", error=err, unit="N m", positive=True, maximum=1e3)
        real(self.tilt_limit, "tilt_limit", error=err, unit="rad", positive=True, maximum=math.pi / 2)
        real(self.margin, "margin", error=err, minimum=0.0, maximum=0.99)
        real(self.t_min, "t_min", error=err, unit="s", minimum=1e-3, maximum=600.0)
        real(self.t_max, "t_max", error=err, unit="s", minimum=1e-3, maximum=600.0)
        if self.t_min >= self.t_max:
            raise SettingsError(f"t_min ({self.t_min} s) must be below t_max ({self.t_max} s)", ("t_min", "t_max"))
