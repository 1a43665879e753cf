"""sipfbm: a spherical inverted pendulum on a planar five-bar mechanism.

Modelling, linearization and LQR control of the system of I. Soto and R. Campa,
"Modelling and Control of a Spherical Inverted Pendulum on a Five-Bar Mechanism",
Int J Adv Robot Syst 12 (2015), doi:10.5772/60027.

Importing this package imports neither SymPy, nor numba, nor matplotlib.

Where things live (each room imports only rooms listed above it):

* the plant: ``state``, ``params``, ``kinematics``, ``dynamics`` (with the
  compiled ``_kernels`` from the generated ``_generated``), ``linearization``;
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

from .errors import (
    KinematicsError,
    ParameterError,
    SingularityError,
    SettingsError,
    SipfbmError,
    StateError,
    UnreachableError,
)
from .params import Parameters
from . import feedforward, kinematics, references, state
from .control import (PAPER_G, PAPER_K, PAPER_Q, Controller, GainSchedule, LQRController, LQRDesign,
                      ScheduledLQRController, TrackingController, ZeroController, design_controller,
                      design_schedule, dlqr, lqr)
from .disturbances import Knock
from .dynamics import SIPFBM
from .sensors import Sensors
from .simulation import simulate
from .stops import StopCode
from .trajectory import Trajectory
from .linearization import linearize, paper_closed_form
from .state import PAPER_EQUILIBRIUM, STATE_NAMES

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
