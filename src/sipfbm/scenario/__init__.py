"""What a run is made of: its scenario (TOML), knocks, sensors and excitation; shared by the simulator and the 1 kHz loop.

The scenario's functions are here too: ``sipfbm.scenario.load("paper-simulation")``, ``run``, ``shipped``.
"""

from sipfbm.scenario.spec import (Controlled, Scenario, ScenarioError, check_tracking, controller_for, estimated,
                                  from_dict, load, run, shipped, shipped_text, with_controller)

__all__ = ["Controlled", "Scenario", "ScenarioError", "check_tracking", "controller_for", "estimated", "from_dict",
           "load", "run", "shipped", "shipped_text", "with_controller"]
