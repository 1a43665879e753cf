"""Benchmark of the model core; prints a table (medians of repeated runs, one process).

Run: .venv/bin/python benchmarks/bench_model.py
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _median_per_call(stmt, number, repeat=7):
    times = timeit.repeat(stmt, number=number, repeat=repeat)
    return statistics.median(times) / number


def _wall(cmd, env=None, repeat=5):
    samples = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, capture_output=True, env=env)
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples), min(samples), max(samples)


def _mj_forward():
    """Median time of one MuJoCo mj_forward call on the exported rig, s (None without MuJoCo)."""
    try:
        import mujoco
    except ImportError:
        return None
    from sipfbm.export.mjcf import mjcf

    m = mujoco.MjModel.from_xml_string(mjcf(timestep=1e-3))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return _median_per_call(lambda: mujoco.mj_forward(m, d), 20000)


def _ratio(t, base):
    return "" if base is None else f" ({t / base:.2f} x)"


def _continuous_rows(model, ctrl):
    """The paper's simulation (5 s, continuous LQR): the compiled path against solve_ivp."""
    import sipfbm
    from sipfbm.scenario import spec as scenario
    from sipfbm.sim.simulation import simulate

    sc = scenario.load("paper-simulation")
    m = sipfbm.SIPFBM(sc.params)
    simulate(m, ctrl, sc.z0, sc.t_final, None)
    t_fast = _median_per_call(lambda: simulate(m, ctrl, sc.z0, sc.t_final, None), 1, repeat=15)
    fast = simulate(m, ctrl, sc.z0, sc.t_final, None)
    ref = simulate(m, ctrl, sc.z0, sc.t_final, None, method="solve_ivp")
    err = float(np.abs(fast.z[:, :4] - ref.z[:, :4]).max())
    return [("paper simulation, 5 s continuous LQR, compiled DOPRI5", f"{t_fast * 1e3:.1f} ms", "<= 25 ms"),
            ("  its error against solve_ivp (DOP853, rtol 1e-10)", f"{err:.1e} rad", "<= 1e-9 rad"),
            ("  the solve_ivp path, same run", f"{ref.meta['wall_time_s'] * 1e3:.0f} ms", "")]


def main() -> None:
    import sipfbm

    load0 = os.getloadavg()[0]

    rows = []
    model = sipfbm.SIPFBM(sipfbm.Parameters())
    rng = np.random.default_rng(0)
    z = sipfbm.PAPER_EQUILIBRIUM.copy()
    z[1], z[2] = 0.05, -0.05
    tau = np.array([0.01, -0.02])
    model.forward_dynamics(z, tau)  # load the compiled kernels

    t_mj = _mj_forward()
    t_single = _median_per_call(lambda: model.forward_dynamics(z, tau), 20000)
    out1 = np.empty(8)
    t_out = _median_per_call(lambda: model.forward_dynamics(z, tau, out1), 20000)
    if t_mj is not None:
        rows.append(("MuJoCo mj_forward, one call from Python (baseline)", f"{t_mj * 1e6:.2f} us", ""))
    rows.append(("forward_dynamics, single call from Python", f"{t_single * 1e6:.2f} us" + _ratio(t_single, t_mj),
                 "<= 0.35 x mj_forward"))
    rows.append(("  the same with out=", f"{t_out * 1e6:.2f} us" + _ratio(t_out, t_mj), ""))

    from sipfbm.engine import kernels as _kernels

    out = np.empty((1, 8))
    status = np.zeros(1, dtype=np.int64)
    p = model.params.as_array()
    z1, tau1 = z.reshape(1, 8), tau.reshape(1, 2)
    t_kernel = _median_per_call(lambda: _kernels.forward_dynamics_batch(z1, tau1, p, 1, out, status), 20000)
    rows.append(("  the batch kernel called with one row (before the fast path)", f"{t_kernel * 1e6:.2f} us", ""))

    N = 10_000
    zs = np.tile(z, (N, 1))
    zs[:, :4] += rng.uniform(-0.2, 0.2, (N, 4))
    zs[:, 4:] = rng.uniform(-1, 1, (N, 4))
    taus = rng.uniform(-0.3, 0.3, (N, 2))
    model.forward_dynamics(zs, taus)
    t_batch = _median_per_call(lambda: model.forward_dynamics(zs, taus), 20) / N
    rows.append((f"forward_dynamics, batch of {N:,}, per state", f"{t_batch * 1e6:.3f} us", "<= 0.5 us"))

    # One RK4 step of 1 ms for every state (4 evaluations each): row by row, and in lockstep lanes.
    from sipfbm.engine import lockstep as _lockstep

    outs, st = np.empty_like(zs), np.zeros(N, dtype=np.int64)
    f0, work = np.zeros((N, 3)), _kernels.new_work()
    _lockstep.step_lanes(zs, taus, p, 1, 1e-3, 1, outs, st)
    t_rows = _median_per_call(lambda: _kernels.dynamics_rows(zs, taus, f0, 0.0, p, 1, 1e-3, 1, outs, st, work),
                              5) / (4 * N)
    t_lanes = _median_per_call(lambda: _lockstep.step_lanes(zs, taus, p, 1, 1e-3, 1, outs, st), 5) / (4 * N)
    rows.append((f"RK4 stage, {N:,} states, dynamics_rows (one thread)", f"{t_rows * 1e9:.0f} ns", ""))
    rows.append((f"RK4 stage, {N:,} states, lockstep lanes (all threads)", f"{t_lanes * 1e9:.0f} ns", "<= 40 ns"))

    sipfbm_cmd = [str(ROOT / ".venv" / "bin" / "sipfbm")]
    if not Path(sipfbm_cmd[0]).exists():
        sipfbm_cmd = [sys.executable, "-m", "sipfbm.cli"]
    med, lo, hi = _wall(sipfbm_cmd + ["gains"])
    rows.append(("`sipfbm gains`, cold process wall time", f"{med:.2f} s (min {lo:.2f}, max {hi:.2f})", "<= 2 s"))

    # First run on a machine: numba compiles the kernels (cache in a fresh directory).
    cache = tempfile.mkdtemp(prefix="sipfbm-numba-")
    env = {**os.environ, "NUMBA_CACHE_DIR": cache}
    code = ("import time, numpy as np, sipfbm; m = sipfbm.SIPFBM(); t = time.perf_counter(); "
            "m.forward_dynamics(sipfbm.PAPER_EQUILIBRIUM, np.zeros(2)); print(time.perf_counter() - t)")
    first = float(subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True,
                                 text=True).stdout)
    cached = float(subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True,
                                  text=True).stdout)
    shutil.rmtree(cache, ignore_errors=True)
    rows.append(("first forward_dynamics call, uncached (JIT compile)", f"{first:.1f} s", "once per machine"))
    rows.append(("first forward_dynamics call, from the disk cache", f"{cached:.2f} s", ""))

    # Closed loop: 10 s at 1 kHz ZOH with the paper's gains from the paper's initial tilt.
    import math

    from sipfbm.control import LQRController
    from sipfbm.sim.simulation import simulate
    from sipfbm.sim.sweep import random_tilts, sweep

    ctrl = LQRController(sipfbm.PAPER_K)
    z0 = np.array([0, math.radians(5), -math.radians(5), math.pi / 2, 0, 0, 0, 0])
    simulate(model, ctrl, z0, 10.0, 1e-3)
    t_sim = _median_per_call(lambda: simulate(model, ctrl, z0, 10.0, 1e-3), 1, repeat=15)
    t_sim_all = _median_per_call(lambda: simulate(model, ctrl, z0, 10.0, 1e-3).closure, 1, repeat=15)
    ref = simulate(model, ctrl, z0, 10.0, 1e-3, method="reference")
    fast = simulate(model, ctrl, z0, 10.0, 1e-3)
    err = float(np.abs(fast.z[:, :4] - ref.z[:, :4]).max())
    rows.append(("10 s closed loop, 1 kHz ZOH, fast path (simulate())", f"{t_sim * 1e3:.1f} ms", "<= 20 ms"))
    rows.append(("  the same, with beta, base, energy, closure computed", f"{t_sim_all * 1e3:.1f} ms", ""))
    rows.append(("  its error against solve_ivp (DOP853, rtol 1e-10)", f"{err:.1e} rad", "<= 1e-8 rad"))
    t_ref = ref.meta["wall_time_s"]
    rows.append(("  the solve_ivp reference path, same run", f"{t_ref:.2f} s", ""))
    rows.extend(_continuous_rows(model, ctrl))
    z0s = random_tilts(1000, math.radians(5.0), seed=0)
    sweep(model, ctrl, z0s[:4], 10.0, 1e-3)
    result = sweep(model, ctrl, z0s, 10.0, 1e-3)
    rows.append((f"1,000 ten-second runs, random tilts <= 5 deg, {result.workers} threads",
                 f"{result.wall_time_s:.2f} s", "<= 1.5 s"))

    width = max(len(r[0]) for r in rows)
    print(f"machine: {os.cpu_count()} CPUs, load average {load0:.2f} at the start, "
          f"{os.getloadavg()[0]:.2f} at the end (others' jobs: read the ratios)")
    print(f"{'benchmark':{width}s}  {'median':>28s}  target")
    print("-" * (width + 48))
    for name, value, target in rows:
        print(f"{name:{width}s}  {value:>28s}  {target}")


if __name__ == "__main__":
    main()
