"""Control: LQR design (:mod:`.lqr`), the controller objects the simulator and the loop call
(:mod:`.controllers`), the named designs of scenarios and commands (:mod:`.design`), and the gain
schedule over the workspace with the tracking controllers (:mod:`.schedule`)."""

from __future__ import annotations

from sipfbm.control.controllers import (
    BaseController,
    Controller,
    LQRController,
    ZeroController,
    check_measurement,
    check_torque,
)
from sipfbm.control.design import GAINS, design_controller
from sipfbm.control.lqr import PAPER_G, PAPER_K, PAPER_Q, LQRDesign, dlqr, gain_comparison, lqr, zoh
from sipfbm.control.schedule import (
    GainSchedule,
    MovingSetPoint,
    ScheduledLQRController,
    ScheduleError,
    TrackingController,
    design_schedule,
)

__all__ = [
    "BaseController", "Controller", "GAINS", "LQRController", "LQRDesign", "PAPER_G", "PAPER_K", "PAPER_Q", "ZeroController",
    "check_measurement", "check_torque", "design_controller", "dlqr", "gain_comparison", "lqr", "zoh",
    "GainSchedule", "MovingSetPoint", "ScheduleError", "ScheduledLQRController", "TrackingController",
    "design_schedule",
]
from sipfbm.control.policy import MLPPolicy, PolicyController, save_mlp; __all__ += ["MLPPolicy", "PolicyController", "save_mlp"]  # noqa: E402,E702,I001
