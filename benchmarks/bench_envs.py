"""Environment steps per second of sipfbm/Balance-v0 at a 1 ms control period, with MuJoCo's mj_step as
the outside baseline, in one process; prints a table.

Rows: one environment (``gymnasium.make``, with its wrappers); ``gymnasium.make_vec(...,
vectorization_mode="sync")`` with 1024 copies; the native vector env (:class:`sipfbm.envs.BalanceVectorEnv`)
with 1024 copies on one numba thread, with the nominal rig and with domain randomization (a rig per copy
drawn at every reset), and on all threads; ``mujoco.mj_step`` on ``sipfbm.export.mjcf.mjcf()`` (1 ms).
Control period = physics step = 1 ms (one RK4 step per environment step), ideal sensors, random actions
in [-0.1, 0.1] (episodes that end are reset, and those steps count).

"On one core": every row but the all-threads one runs with the process pinned to one CPU
(``os.sched_setaffinity``) and numba on one thread. Each rate is given twice: by wall time
(``time.perf_counter``) and by the CPU time of the process (``time.process_time``, which excludes the
time the pinned process waited for its core while other processes ran: on a loaded machine it is the
rate of the core's own work). Each is the best of a few repeats. The load average before and after is
printed, and which of the two rates meets issue 13's goal (native >= 2 M steps/s on one core and
>= 100 x the sync vector env).

Run: .venv/bin/python benchmarks/bench_envs.py [--cpu N] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

N_VEC = 1024
KW = {"control_dt": 1e-3, "physics_dt": 1e-3}
GOAL_RATE, GOAL_RATIO = 2.0e6, 100.0


def _best(fn, repeat: int) -> tuple[float, float]:
    """Best wall and best CPU time of ``fn()`` over ``repeat`` runs, s."""
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return min(wall), min(cpu)


def single(steps: int, repeat: int) -> tuple[float, float]:
    """Wall and CPU steps/s of one wrapped environment."""
    import gymnasium as gym

    env = gym.make("sipfbm/Balance-v0", **KW)
    actions = np.random.default_rng(0).uniform(-0.1, 0.1, (steps, 2)).astype(np.float32)
    env.reset(seed=0)

    def go():
        for a in actions:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()

    return tuple(steps / t for t in _best(go, repeat))


def vector(mode: str, steps: int, repeat: int, **kwargs) -> tuple[float, float]:
    """Wall and CPU environment steps/s of a vector env of N_VEC copies ("sync" or "vector_entry_point")."""
    import gymnasium as gym

    vec = gym.make_vec("sipfbm/Balance-v0", num_envs=N_VEC, vectorization_mode=mode, **KW, **kwargs)
    actions = np.random.default_rng(0).uniform(-0.1, 0.1, (steps, N_VEC, 2)).astype(np.float32)
    vec.reset(seed=0)
    vec.step(actions[0])

    def go():
        for a in actions:
            vec.step(a)

    return tuple(N_VEC * steps / t for t in _best(go, repeat))


def mujoco_steps(steps: int, repeat: int) -> tuple[float, float]:
    """Wall and CPU mj_step calls/s on the exported rig at 1 ms."""
    import mujoco

    from sipfbm.export.mjcf import mjcf

    m = mujoco.MjModel.from_xml_string(mjcf(timestep=1e-3))
    d = mujoco.MjData(m)

    def go():
        mujoco.mj_resetData(m, d)
        for _ in range(steps):
            mujoco.mj_step(m, d)

    return tuple(steps / t for t in _best(go, repeat))


def _pin(cpu: int | None) -> tuple[set[int], int | None]:
    """Pin this process to one CPU (``cpu`` or the last allowed one); the previous set and the CPU (None: cannot)."""
    allowed = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else set()
    if not allowed:
        return allowed, None
    target = max(allowed) if cpu is None else cpu
    os.sched_setaffinity(0, {target})
    return allowed, target


def measure(cpu: int | None, repeat: int) -> tuple[list[tuple[str, tuple[float, float]]], int | None]:
    """The table's rows (name, (wall rate, CPU rate)) and the CPU the single-core rows were pinned to."""
    import numba

    import sipfbm
    import sipfbm.envs  # noqa: F401  (registers the ids)

    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    allowed, pinned = _pin(cpu)
    p = sipfbm.Parameters()
    ranges = {"mp": (0.8 * p.mp, 1.2 * p.mp), "lcp": (0.9 * p.lcp, 1.1 * p.lcp), "I2": (0.8 * p.I2, 1.2 * p.I2)}
    rows = [("one env (gymnasium.make)", single(20_000, repeat)),
            (f"make_vec sync, {N_VEC} copies", vector("sync", 30, repeat)),
            (f"native vector env, {N_VEC} copies, 1 thread", vector("vector_entry_point", 2000, repeat)),
            ("  the same, a randomized rig per copy", vector("vector_entry_point", 2000, repeat, randomize=ranges)),
            ("MuJoCo mj_step on the exported MJCF (1 ms)", mujoco_steps(20_000, repeat))]
    if allowed:
        os.sched_setaffinity(0, allowed)
    numba.set_num_threads(threads)
    rows.insert(4, (f"native vector env, {N_VEC} copies, {threads} threads, unpinned",
                    vector("vector_entry_point", 2000, repeat)))
    return rows, pinned


def _verdict(rows) -> list[str]:
    """Which of the wall and CPU rates meets the goal, one line each."""
    sync, native = rows[1][1], rows[2][1]
    out = []
    for k, what in enumerate(("wall time", "CPU time")):
        rate, ratio = native[k], native[k] / sync[k]
        ok = rate >= GOAL_RATE and ratio >= GOAL_RATIO
        out.append(f"goal (>= {GOAL_RATE / 1e6:g} M steps/s on one core and >= {GOAL_RATIO:g} x sync) by {what}: "
                   f"{rate / 1e6:.2f} M steps/s, {ratio:.0f} x sync: {'met' if ok else 'NOT met'}")
    return out


def main() -> None:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cpu", type=int, default=None, help="CPU to pin the one-core rows to (default: the last)")
    ap.add_argument("--repeat", type=int, default=3, help="repeats of each measure (the best is kept)")
    args = ap.parse_args()
    load0 = os.getloadavg()
    rows, pinned = measure(args.cpu, args.repeat)
    load1 = os.getloadavg()
    print(f"Balance-v0 at a 1 ms control period (1 RK4 step of 1 ms per env step); {os.cpu_count()} CPUs; "
          f"load average (1, 5, 15 min) {' '.join(f'{x:.2f}' for x in load0)} before, "
          f"{' '.join(f'{x:.2f}' for x in load1)} after")
    print("one-core rows: " + (f"pinned to CPU {pinned} (os.sched_setaffinity), numba on 1 thread" if pinned is not None
                               else "NOT pinned (no os.sched_setaffinity here), numba on 1 thread"))
    sync = rows[1][1]
    print(f"{'':56s} {'steps/s (wall)':>15s} {'x sync':>7s} {'steps/s (CPU)':>15s} {'x sync':>7s}")
    for name, (wall, cpu) in rows:
        print(f"{name:56s} {wall:15,.0f} {wall / sync[0]:7.1f} {cpu:15,.0f} {cpu / sync[1]:7.1f}")
    for line in _verdict(rows):
        print(line)


if __name__ == "__main__":
    main()
