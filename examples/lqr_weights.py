"""How do the LQR weights trade tilt against torque?

Designs a discrete LQR (the ZOH model at 1 ms) for a range of weights on the
pendulum angles, keeping the paper's other weights, and runs each in the
paper's experiment scenario (encoders, filtered velocities, one-sample delay,
knocks between 6 and 10 s). Prints one row per design: the closed loop's
slowest pole (the discrete pole nearest the unit circle), the peak tilt and the
peak torque, so that the trade-off can be read off.

Run: .venv/bin/python examples/lqr_weights.py
"""

from __future__ import annotations

import numpy as np

import sipfbm
from sipfbm.scenario import spec as sc
from sipfbm.core import state as S


def main(tilt_weights=(0.6, 6.0, 60.0, 600.0)) -> list[dict]:
    experiment = sc.load("paper-experiment")
    model = sipfbm.SIPFBM(experiment.params)
    A, B = model.linearize()
    rows = []
    print(f"{'Q phi, theta':>12}  {'slowest pole':>12}  {'status':>9}  {'peak tilt':>9}  {'peak |tau|':>10}")
    for w in tilt_weights:
        Q = sipfbm.PAPER_Q.copy()
        Q[S.PHI, S.PHI] = Q[S.THETA, S.THETA] = w
        design = sipfbm.dlqr(A, B, experiment.dt, Q=Q)
        slowest = float(np.max(np.abs(design.poles)))  # discrete poles: the one nearest the unit circle
        traj = sipfbm.simulate(model, sipfbm.LQRController(design.K), experiment.z0, experiment.t_final,
                               experiment.dt, sensors=experiment.sensors, delay=experiment.delay,
                               knocks=experiment.knocks)
        row = dict(weight=w, slowest_pole=slowest, status=traj.status,
                   peak_tilt_deg=float(np.degrees(traj.tilt.max())), peak_torque=float(np.abs(traj.tau).max()))
        rows.append(row)
        print(f"{w:12g}  {slowest:12.6f}  {traj.status:>9}  {row['peak_tilt_deg']:7.2f}deg  "
              f"{row['peak_torque']:7.3f}N m")
    return rows


if __name__ == "__main__":
    main()
