"""The offline simulator: simulate, scenarios, sweeps, knocks, sensors, excitation, the workspace map."""
