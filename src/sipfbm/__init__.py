"""sipfbm: a spherical inverted pendulum on a planar five-bar mechanism.

Modelling, linearization and LQR control of the system of I. Soto and R. Campa,
"Modelling and Control of a Spherical Inverted Pendulum on a Five-Bar Mechanism",
Int J Adv Robot Syst 12 (2015), doi:10.5772/60027.

Importing this package imports neither SymPy, nor numba, nor matplotlib.

Where things live (each room imports only rooms listed above it):

* the plant: ``state``, ``params``, ``kinematics``, ``dynamics`` (with the
  compiled ``kernels`` from the generated ``numeric_generated``), ``linearization``;
  ``stops`` (why a run stops), ``disturbances`` (knocks), ``sensors``;
* control: ``control/`` (``lqr`` design, ``controllers`` the runtime objects,
  ``design`` the named choices);
* the offline simulator: ``simulation``, ``sweep``, ``scenario``;
* tracking: ``references`` (base paths), ``feedforward`` (the model's lean and torques along them),
  ``control/schedule`` (gain schedule, tracking controllers), ``tracking`` (a scenario's
  ``[reference]``), ``workspace`` (the map);
* the runtime: ``realtime/`` (plants, loop, supervisor, logs), which never
  imports the simulator;
* analysis: ``trajectory``, ``readers``, ``plots``; ``export/``; ``cli``.
"""

from __future__ import annotations

from sipfbm.core.errors import (
    KinematicsError,
    ParameterError,
    SingularityError,
    SettingsError,
    SipfbmError,
    StateError,
    UnreachableError,
)
from sipfbm.core.params import Parameters
from sipfbm.tracking import feedforward, references
from sipfbm.model import kinematics
from sipfbm.core import state
from sipfbm.control import (
    PAPER_G,
    PAPER_K,
    PAPER_Q,
    Controller,
    GainSchedule,
    LQRController,
    LQRDesign,
    ScheduledLQRController,
    TrackingController,
    ZeroController,
    design_controller,
    design_schedule,
    dlqr,
    lqr,
)
from sipfbm.scenario.disturbances import Knock
from sipfbm.model.dynamics import SIPFBM
from sipfbm.scenario.sensors import Sensors
from sipfbm.sim.simulation import simulate
from sipfbm.core.stops import StopCode
from sipfbm.sim.trajectory import Trajectory
from sipfbm.model.linearization import linearize, paper_closed_form
from sipfbm.core.state import PAPER_EQUILIBRIUM, STATE_NAMES

__all__ = [
    "Controller",
    "Knock",
    "LQRController",
    "Sensors",
    "Trajectory",
    "ZeroController",
    "simulate",
    "GainSchedule",
    "ScheduledLQRController",
    "TrackingController",
    "design_schedule",
    "feedforward",
    "references",
    "StopCode",
    "design_controller",
    "LQRDesign",
    "PAPER_EQUILIBRIUM",
    "PAPER_G",
    "PAPER_K",
    "PAPER_Q",
    "SIPFBM",
    "STATE_NAMES",
    "dlqr",
    "kinematics",
    "linearize",
    "lqr",
    "paper_closed_form",
    "state",
    "KinematicsError",
    "ParameterError",
    "Parameters",
    "SettingsError",
    "SingularityError",
    "SipfbmError",
    "StateError",
    "UnreachableError",
]
__version__ = "0.1.0"
