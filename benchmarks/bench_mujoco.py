"""MuJoCo (the exported MJCF) beside sipfbm's own model, in one process; prints a table.

Medians of repeated runs. The closed loop is the paper's: printed gains, tau = -K (z - z_eq)
held for 1 ms (1 kHz), 10 s from z0 = [0, 5 deg, -5 deg, pi/2, 0, 0, 0, 0]; its angle error
is the largest difference of the six angles [q1, beta1, phi, theta, q2, beta2] from sipfbm's
solve_ivp reference (``simulate(..., method="reference")``, DOP853, rtol 1e-10).

Run: .venv/bin/python benchmarks/bench_mujoco.py
"""

from __future__ import annotations

import math
import statistics
import time
import timeit

import numpy as np


def _median_per_call(stmt, number: int, repeat: int = 7) -> float:
    return statistics.median(timeit.repeat(stmt, number=number, repeat=repeat)) / number


def _median_wall(fn, repeat: int) -> tuple[float, object]:
    samples, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples), out


def main() -> None:
    import mujoco

    import sipfbm
    from sipfbm.core import state as S
    from sipfbm.control import LQRController
    from sipfbm.export.mjcf import mjcf
    from sipfbm.sim.simulation import simulate

    model = sipfbm.SIPFBM()
    K = np.asarray(sipfbm.PAPER_K)
    z_eq = np.asarray(S.PAPER_EQUILIBRIUM)
    z0 = np.array([0, math.radians(5), -math.radians(5), math.pi / 2, 0, 0, 0, 0])
    T, dt_ctrl = 10.0, 1e-3
    n = int(round(T / dt_ctrl))
    rows: list[tuple[str, str]] = []

    def build(dt):
        m = mujoco.MjModel.from_xml_string(mjcf(timestep=dt))
        d = mujoco.MjData(m)
        qadr = np.array([m.joint(nm).qposadr[0] for nm in S.RHO_NAMES])
        vadr = np.array([m.joint(nm).dofadr[0] for nm in S.RHO_NAMES])
        return m, d, qadr, vadr

    # --- single calls -------------------------------------------------------
    m, d, qadr, vadr = build(1e-3)
    rr = model.full_coordinates(z0)
    d.qpos[qadr], d.qvel[vadr] = rr[:6], rr[6:]
    mujoco.mj_forward(m, d)
    t_fwd = _median_per_call(lambda: mujoco.mj_forward(m, d), 20000)
    rows.append(("MuJoCo mj_forward, one call from Python", f"{t_fwd * 1e6:.2f} us"))

    def steps():
        d.qpos[qadr], d.qvel[vadr] = rr[:6], rr[6:]
        for _ in range(1000):
            mujoco.mj_step(m, d)

    t_step = _median_per_call(steps, 5) / 1000
    rows.append(("MuJoCo mj_step (RK4, dt 1 ms), one call from Python", f"{t_step * 1e6:.2f} us"))

    tau = np.array([0.01, -0.02])
    model.forward_dynamics(z0, tau)  # load the compiled kernels
    t_fd = _median_per_call(lambda: model.forward_dynamics(z0, tau), 20000)
    rows.append(("sipfbm model.forward_dynamics, one call from Python", f"{t_fd * 1e6:.2f} us"))
    rows.append(("  as a fraction of mj_forward (goal <= 0.35)", f"{t_fd / t_fwd:.2f} x"))
    out = np.empty(8)
    t_out = _median_per_call(lambda: model.forward_dynamics(z0, tau, out), 20000)
    rows.append(("  the same with out= (no allocation)", f"{t_out * 1e6:.2f} us ({t_out / t_fwd:.2f} x)"))

    # --- the paper's closed loop, 10 s -------------------------------------
    ctrl = LQRController(K)
    ref = simulate(model, ctrl, z0, T, dt_ctrl, method="reference")
    assert ref.status == "completed"
    rho_ref = model.full_coordinates(ref.z)[:, :6]

    def mujoco_loop(dt):
        m, d, qadr, vadr = build(dt)
        zq, zv = qadr[list(S.RHO_OF_Q)], vadr[list(S.RHO_OF_Q)]
        act = np.array([m.actuator(nm).id for nm in ("tau1", "tau2")])
        every = int(round(dt_ctrl / dt))

        def run():
            mujoco.mj_resetData(m, d)
            d.qpos[qadr], d.qvel[vadr] = rr[:6], rr[6:]
            rho = np.empty((n + 1, 6))
            for i in range(n):
                rho[i] = d.qpos[qadr]
                d.ctrl[act] = -K @ (np.r_[d.qpos[zq], d.qvel[zv]] - z_eq)
                mujoco.mj_step(m, d, every)
            rho[n] = d.qpos[qadr]
            return rho

        return run

    for dt, reps in ((1e-3, 9), (1e-4, 3)):
        wall, rho = _median_wall(mujoco_loop(dt), reps)
        err = float(np.abs(np.angle(np.exp(1j * (rho - rho_ref)))).max())
        label = "RK4 dt 1 ms" if dt == 1e-3 else "RK4 dt 0.1 ms (10 steps per sample)"
        rows.append((f"MuJoCo 10 s closed loop, 1 kHz control, {label}", f"{wall * 1e3:.1f} ms"))
        rows.append(("  its max angle error vs sipfbm's solve_ivp reference", f"{err:.1e} rad"))

    simulate(model, ctrl, z0, T, dt_ctrl)
    wall, fast = _median_wall(lambda: simulate(model, ctrl, z0, T, dt_ctrl), 15)
    err = float(np.abs(np.angle(np.exp(1j * (model.full_coordinates(fast.z)[:, :6] - rho_ref)))).max())
    rows.append(("sipfbm 10 s closed loop, simulate() fast path (RK4 1 ms)", f"{wall * 1e3:.1f} ms"))
    rows.append(("  its max angle error vs the same reference", f"{err:.1e} rad"))
    rows.append(("sipfbm 10 s closed loop, solve_ivp reference path (one run)", f"{ref.meta['wall_time_s']:.2f} s"))

    width = max(len(r[0]) for r in rows)
    import os

    print(f"MuJoCo {mujoco.__version__}, sipfbm {sipfbm.__version__}; medians, one process; "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f} (others' jobs: read the ratios)")
    print(f"{'benchmark':{width}s}  {'value':>12s}")
    print("-" * (width + 14))
    for name, value in rows:
        print(f"{name:{width}s}  {value:>12s}")


if __name__ == "__main__":
    main()
