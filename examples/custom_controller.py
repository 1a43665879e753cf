"""One controller object, in simulation and on the real-time loop.

A controller is any object with ``reset()`` and ``__call__(t, y) -> tau``
(``y``: the measured state, (8,); ``tau``: N m, (2,)). This one is the paper's
LQR whose output is faded in over the first half second (a soft start, so that
a rig is not jerked when the drives come on) and clipped at 0.5 N m. The same
object balances the simulated plant with `sipfbm.simulate` and then the
simulated rig on the 1 kHz loop (a process of its own, in real time).

Run: .venv/bin/python examples/custom_controller.py
"""

from __future__ import annotations

import math

import numpy as np

import sipfbm
from sipfbm.realtime.runner import run_loop
from sipfbm.realtime.sim import RigConfig, SimPlant
from sipfbm.realtime.supervisor import Limits, Supervisor


class SoftStartLQR:
    """``tau = min(t / ramp, 1) * (-K (y - z_e))``, clipped to ``+-limit``.

    Parameters
    ----------
    K : array_like, shape (2, 8)
        State-feedback gain, N m per unit of the state.
    ramp : float
        Fade-in time, s, counted from the first call after ``reset``.
    limit : float
        Torque limit, N m.
    """

    def __init__(self, K, ramp: float = 0.5, limit: float = 0.5) -> None:
        self.lqr = sipfbm.LQRController(K, tau_limit=limit)
        self.ramp = ramp
        self.t0: float | None = None

    def reset(self) -> None:
        self.lqr.reset()
        self.t0 = None

    def __call__(self, t: float, y: np.ndarray) -> np.ndarray:
        if self.t0 is None:
            self.t0 = t
        return min((t - self.t0) / self.ramp, 1.0) * self.lqr(t, y)


def main(duration: float = 2.0) -> dict:
    z0 = np.array([0.0, math.radians(1.0), math.radians(-1.0), math.pi / 2, 0.0, 0.0, 0.0, 0.0])
    controller = SoftStartLQR(sipfbm.PAPER_K)
    model = sipfbm.SIPFBM()
    traj = sipfbm.simulate(model, controller, z0, duration, 1e-3, sensors=sipfbm.Sensors(velocity="filtered"))
    # The rig holds the pendulum at z0 until the loop enables the drives. Patient watchdogs, the
    # loop's and the rig's own alike, because this shared machine can stall for tens of ms.
    limits = Limits(read_timeout=0.2, max_late_periods=200)
    rig = SimPlant(RigConfig(z0=z0.tolist(), watchdog_s=limits.read_timeout))
    result = run_loop(rig, controller, Supervisor(limits, params=sipfbm.Parameters()), duration_s=duration)
    out = {"simulated": dict(status=traj.status, peak_tilt_deg=float(np.degrees(traj.tilt.max())),
                             final_tilt_deg=float(np.degrees(traj.tilt[-1]))),
           "real_time": dict(status=result.stop_reason, peak_tilt_deg=result.max_tilt_deg,
                             final_tilt_deg=result.final_tilt_deg)}
    for name, r in out.items():
        print(f"{name:>9}: {r['status']}, peak tilt {r['peak_tilt_deg']:.2f} deg, final {r['final_tilt_deg']:.2f} deg")
    return out


if __name__ == "__main__":
    main()
