"""Tracking benchmark (issue 11): feedforward + gain schedule against the paper's fixed K regulating to the
moving set point without feedforward, on the same runs.

Two references, each at 1 ms ZOH with ideal sensors and with the paper-experiment's sensor model (4096-count
encoders, 20 Hz filtered-difference velocities, one-sample actuation delay):

* ``circle``: 30 mm radius about the paper's square (127, 127) mm, 4 s a turn, two turns after a 4 s spin-up
  (the shipped ``track-circle``);
* ``figure-eight``: 180 mm x 100 mm about (127, 100) mm, 6 s a figure, two figures after a 6 s spin-up (the
  shipped ``track-figure-eight``).

Prints one row per run: status, RMS and peak tracking error (whole run, and after the spin-up), peak tilt,
peak torque, and the ratio of the baseline's RMS to the run's. Not a timed test: run it by hand,
``.venv/bin/python benchmarks/bench_tracking.py``.
"""

from __future__ import annotations

import dataclasses
import math

from sipfbm import Sensors
from sipfbm.scenario import spec as sc

CONFIGS = {
    "paper K, moving set point (baseline)": dict(feedforward=False, schedule=False, gains="paper"),
    "paper K + feedforward": dict(feedforward=True, schedule=False, gains="paper"),
    "schedule, no feedforward": dict(feedforward=False, schedule=True, gains="lqr"),
    "feedforward + schedule": dict(feedforward=True, schedule=True, gains="lqr"),
}


def _run(base: sc.Scenario, sensors: str, feedforward: bool, schedule: bool, gains: str) -> dict:
    spec = dataclasses.replace(base.reference, feedforward=feedforward, schedule=schedule)
    scen = dataclasses.replace(base, reference=spec, gains=gains)
    if sensors == "ideal":
        scen = dataclasses.replace(scen, sensors=Sensors(), delay=0)
    traj = sc.run(scen)
    s = traj.summary()
    return {"status": traj.status, **s["tracking"], "peak_tilt_deg": s["peak_tilt_deg"],
            "peak_torque_Nm": s["peak_torque_Nm"], "t_end": float(traj.t[-1])}


def main() -> None:
    print(f"{'reference':13s} {'sensors':17s} {'controller':38s} {'status':12s} {'RMS mm':>8s} {'peak mm':>8s} "
          f"{'RMS* mm':>8s} {'peak* mm':>8s} {'tilt deg':>8s} {'tau N m':>8s} {'baseline/RMS':>12s}")
    print("-" * 150)
    for name in ("track-circle", "track-figure-eight"):
        base = sc.load(name)
        for sensors in ("ideal", "paper-experiment"):
            rows = {label: _run(base, sensors, **cfg) for label, cfg in CONFIGS.items()}
            ref_rms = rows["paper K, moving set point (baseline)"]["rms_error_mm"]
            for label, r in rows.items():
                status = r["status"] if r["status"] == "completed" else f"{r['status']}@{r['t_end']:.2f}s"
                print(f"{name[6:]:13s} {sensors:17s} {label:38s} {status:12s} {r['rms_error_mm']:8.3f} "
                      f"{r['peak_error_mm']:8.3f} {r['rms_error_after_mm']:8.3f} {r['peak_error_after_mm']:8.3f} "
                      f"{r['peak_tilt_deg']:8.2f} {r['peak_torque_Nm']:8.3f} {ref_rms / r['rms_error_mm']:12.1f}")
    print("\nRMS*, peak*: after the spin-up. A run that stopped (fell, left the workspace) is scored up to its stop;"
          f"\nthe fall limit is {math.degrees(base.fall_limit):.0f} deg.")


if __name__ == "__main__":
    main()
