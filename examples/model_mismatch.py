"""Do the paper's printed gains survive a rig that is not Table 1?

The printed gains are reproduced by the paper's model with about 25 % more
five-bar inertia than Table 1 gives (docs/gains.md). This example balances
plants whose five-bar links (masses and inertias of links 1-4) and pendulum
mass are scaled, all with the same printed gains, in the paper's experiment
scenario (1 ms ZOH, 4096-count encoders, filtered velocities, one-sample delay,
knocks between 6 and 10 s), and prints one row per plant.

Run: .venv/bin/python examples/model_mismatch.py
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

import sipfbm
from sipfbm.scenario import spec as sc

LINK_FIELDS = ("m1", "m2", "m3", "m4", "I1", "I2", "I3", "I4")


def scaled(params: sipfbm.Parameters, links: float, pendulum: float) -> sipfbm.Parameters:
    """``params`` with links 1-4 (mass and inertia) scaled by ``links``, the pendulum mass by ``pendulum``."""
    changes = {name: getattr(params, name) * links for name in LINK_FIELDS}
    return params.replace(**changes, mp=params.mp * pendulum)


def main(link_scales=(0.5, 1.0, 1.25, 2.0), pendulum_scales=(0.8, 1.0, 1.2)) -> list[dict]:
    experiment = sc.load("paper-experiment")
    controller = sipfbm.LQRController(sipfbm.PAPER_K)
    rows = []
    print(f"{'links x':>7}  {'mp x':>5}  {'status':>11}  {'peak tilt':>9}  {'peak |tau|':>10}  {'final tilt':>10}")
    for links in link_scales:
        for pendulum in pendulum_scales:
            model = sipfbm.SIPFBM(scaled(experiment.params, links, pendulum))
            traj = sipfbm.simulate(model, controller, experiment.z0, experiment.t_final, experiment.dt,
                                   sensors=experiment.sensors, delay=experiment.delay, knocks=experiment.knocks)
            tilt = np.degrees(traj.tilt)
            row = dict(links=links, pendulum=pendulum, status=traj.status, peak_tilt_deg=float(tilt.max()),
                       peak_torque=float(np.abs(traj.tau).max()), final_tilt_deg=float(tilt[-1]))
            rows.append(row)
            print(f"{links:7.2f}  {pendulum:5.2f}  {traj.status:>11}  {row['peak_tilt_deg']:7.2f}deg  "
                  f"{row['peak_torque']:7.3f}N m  {row['final_tilt_deg']:8.3f}deg")
    return rows


if __name__ == "__main__":
    main()
